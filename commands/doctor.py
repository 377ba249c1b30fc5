"""`physics-bridge doctor`: what this installation can do, and what is missing or damaged.

Engine versions against the bounds the figures were measured with, offscreen rendering (each
MuJoCo GL backend tried with a tiny render in its own process, since MuJoCo fixes its GL
backend at import), a display for the interactive viewers, the optional extras, and the
bundled data: policies, profiles, pybullet_data's robots and, for an installed copy, every file
the installer's RECORD lists. Exit 1 when something needed is missing or damaged.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

from physics_bridge import __version__
from physics_bridge.errors import PhysicsBridgeError
from physics_bridge.installation import (DISTRIBUTION, installation, installed_version,
                                         record_problems)

OK, INFO, WARN, FAIL = "ok", "info", "warn", "fail"

# MuJoCo's offscreen GL backends, and the Debian packages that provide them
GL_BACKENDS = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}
_RENDER_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string(
    '<mujoco><worldbody><light pos="0 0 1"/><geom size=".1"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 16, 16)
r.update_scene(d)
print(int(r.render().max()))
r.close()
"""


@dataclass(frozen=True)
class Check:
    """One line of the report: the area, what was checked, the outcome and what was seen."""

    area: str
    name: str
    status: str
    detail: str


def _requirements():
    """(base requirements, {extra: requirements}) from the installed metadata, or None."""
    dist = installation().distribution
    if dist is None:
        return None
    from packaging.requirements import Requirement

    base, extras = [], {e: [] for e in dist.metadata.get_all("Provides-Extra") or ()}
    for text in dist.requires or ():
        req = Requirement(text)
        marker = str(req.marker or "")
        owner = next((e for e in extras if re.search(rf"extra == ['\"]{e}['\"]", marker)), None)
        (extras[owner] if owner else base).append(req)
    return base, extras


def _unmet(req) -> str | None:
    """Why an installed requirement is not satisfied, or None when it is."""
    have = installed_version(req.name)
    if have is None:
        return f"{req.name} missing"
    if req.specifier and not req.specifier.contains(have, prereleases=True):
        return f"{req.name} {have} outside {req.specifier}"
    return None


def check_package() -> list[Check]:
    inst = installation()
    where = {"installed": f"installed in {inst.root}" + (f" from {inst.origin}"
                                                         if inst.origin else ""),
             "editable": f"editable install of {inst.root}",
             "source": f"source tree {inst.root}, not the installed copy"}[inst.kind]
    if inst.version and inst.version != __version__:
        return [Check("package", DISTRIBUTION, FAIL, f"code {__version__} but metadata "
                      f"{inst.version} ({where}): reinstall it")]
    return [Check("package", DISTRIBUTION, OK, f"{__version__}, {where}")]


def check_engines() -> list[Check]:
    from physics_bridge.backends import available_backends, known_backends

    reqs = _requirements()
    bounds = {r.name.lower(): r for r in reqs[0]} if reqs else {}
    usable = available_backends()
    out = []
    for backend, pip_name in known_backends().items():
        have = installed_version(pip_name)
        req = bounds.get(pip_name.lower())
        if have is None or backend not in usable:
            out.append(Check("engines", backend, FAIL, f"{pip_name} not importable: "
                             f"pip install '{req or pip_name}'"))
        elif req is not None and _unmet(req):
            out.append(Check("engines", backend, WARN, f"{pip_name} {have} outside {req.specifier}"
                             ": the README's figures were measured inside these bounds"))
        else:
            out.append(Check("engines", backend, OK, f"{pip_name} {have}"
                             + (f" (requires {req.specifier})" if req else "")))
    return out


def _probe_mujoco_gl(gl: str) -> Check:
    # MuJoCo derives PYOPENGL_PLATFORM from MUJOCO_GL; an inherited one would contradict it
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"} | {"MUJOCO_GL": gl}
    try:
        run = subprocess.run([sys.executable, "-c", _RENDER_PROBE], env=env, text=True,
                             capture_output=True, timeout=120)
    except subprocess.TimeoutExpired:
        return Check("rendering", f"mujoco {gl}", WARN, "no frame within 120 s")
    if run.returncode == 0:
        return Check("rendering", f"mujoco {gl}", OK, "rendered a 16x16 frame")
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    return Check("rendering", f"mujoco {gl}", WARN, f"{lines[-1] if lines else 'failed'} "
                 f"(apt-get install {GL_BACKENDS[gl]})")


def check_rendering() -> list[Check]:
    out = [_probe_mujoco_gl(gl) for gl in GL_BACKENDS]
    chosen = os.environ.get("MUJOCO_GL", "glfw (a display)")
    working = [c.name.split()[1] for c in out if c.status == OK]
    if not working:
        out.append(Check("rendering", "mujoco offscreen", WARN, "no offscreen GL works: "
                         "MuJoCo render() and the demo's pictures fail; PyBullet still renders"))
    else:
        out.append(Check("rendering", "mujoco offscreen", OK, f"MUJOCO_GL={chosen} in this "
                         f"process; working: {', '.join(working)}"))
    try:
        import pybullet as p

        cid = p.connect(p.DIRECT)
        try:
            p.getCameraImage(8, 8, renderer=p.ER_TINY_RENDERER, physicsClientId=cid)
        finally:
            p.disconnect(cid)
        out.append(Check("rendering", "pybullet tiny", OK, "rendered an 8x8 frame (CPU)"))
    except Exception as exc:  # pybullet raises its own error type
        out.append(Check("rendering", "pybullet tiny", WARN, f"{type(exc).__name__}: {exc}"))
    return out


def check_display() -> list[Check]:
    display = os.environ.get("DISPLAY", "")
    xvfb = shutil.which("xvfb-run")
    if display:
        try:
            import glfw

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # glfw warns instead of raising on a dead display
                opened = glfw.init()
            if opened:
                glfw.terminate()
                return [Check("viewer", "display", OK, f"DISPLAY={display} opens")]
        except ImportError:
            pass
        return [Check("viewer", "display", WARN, f"DISPLAY={display} does not open")]
    if xvfb:
        return [Check("viewer", "display", INFO, f"no display; for the interactive viewers run "
                      f"them under a virtual one: xvfb-run -a physics-bridge ... ({xvfb})")]
    return [Check("viewer", "display", INFO, "no display and no Xvfb: the interactive viewers "
                  "cannot open (apt-get install xvfb); offscreen rendering is unaffected")]


def check_extras() -> list[Check]:
    reqs = _requirements()
    if reqs is None:
        return [Check("extras", "-", INFO, f"{DISTRIBUTION} is not installed, so its extras "
                      "are unknown: pip install -e '.[rl,dev]'")]
    out = []
    for extra, extra_reqs in reqs[1].items():
        unmet = [u for u in map(_unmet, extra_reqs) if u]
        if unmet:
            out.append(Check("extras", extra, INFO, f"not installed ({'; '.join(unmet)}): "
                             f"pip install '{DISTRIBUTION}[{extra}]'"))
        else:
            out.append(Check("extras", extra, OK, ", ".join(
                f"{r.name} {installed_version(r.name)}" for r in extra_reqs)))
    return out


def check_data() -> list[Check]:
    from physics_bridge.robots import ROBOTS
    from training.bundle import bundled_policies, bundled_policy
    from urdf_tools.profiles import bundled_profiles, load_profile

    out = []
    for kind, names, load in (("policy", bundled_policies(), bundled_policy),
                              ("profile", bundled_profiles(), load_profile)):
        if not names:
            out.append(Check("data", kind, FAIL, f"no bundled {kind} found: "
                             f"{installation().fix(Path('.'))}"))
        for name in names:
            try:
                load(name)
                out.append(Check("data", f"{kind} {name}", OK, "present, files match"
                                 if kind == "policy" else "present, parses"))
            except PhysicsBridgeError as exc:
                out.append(Check("data", f"{kind} {name}", FAIL, str(exc)))
    for name, spec in ROBOTS.items():
        path = spec.shipped_path  # as pybullet_data ships it; `.path` may build a repaired copy
        out.append(Check("data", f"robot {name}", OK if path.is_file() else FAIL,
                         str(path) if path.is_file() else f"{path} missing: reinstall "
                         "pybullet (pip install --force-reinstall pybullet)"))
    inst = installation()
    if inst.kind == "installed":
        problems = record_problems()
        for path, what in problems:
            out.append(Check("data", "installed file", FAIL, f"{path} {what}: {inst.fix(path)}"))
        if not problems:
            out.append(Check("data", "installed files", OK, "every file in RECORD is present "
                             "and matches its hash"))
    return out


CHECKS = (check_package, check_engines, check_rendering, check_display, check_extras,
          check_data)


def run_checks() -> list[Check]:
    return [c for check in CHECKS for c in check()]


def _run(args) -> int:
    checks = run_checks()
    if args.json:
        print(json.dumps([asdict(c) for c in checks], indent=2))
    else:
        width = max(len(f"{c.area} {c.name}") for c in checks)
        for c in checks:
            print(f"{c.status:<4}  {f'{c.area} {c.name}':<{width}}  {c.detail}")
        failed = sum(c.status == FAIL for c in checks)
        print(f"{'all needed parts work' if not failed else f'{failed} problem(s)'}; "
              f"{sum(c.status == WARN for c in checks)} warning(s)")
    return 1 if any(c.status == FAIL for c in checks) else 0


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser("doctor", help="what this installation can do: engines, "
                                   "rendering, display, extras, bundled data",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the checks as JSON")
    parser.set_defaults(func=_run)

"""The README's table of every arm tested: each arm of tests/corpus.py through urdf-fix (no
flags), both engines, `check`, the scripted controller (30 seeds per engine) and Reach parity,
with the time each stage took. Prints the markdown table; --json writes every number.

    PYTHONPATH=. python bench/arm_corpus.py [--arms ur5,z1] [--seeds 30] [--json out.json]

Set PHYSICS_BRIDGE_CACHE to an empty folder to time the first run on a machine (mesh
conversion and spec derivation included); later runs reuse the cache.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import numpy as np  # noqa: E402

import physics_bridge as pb  # noqa: E402
from commands.check import run_check  # noqa: E402
from envs.registration import make  # noqa: E402
from envs.scripted import run as scripted  # noqa: E402
from physics_bridge.robots import robot_spec  # noqa: E402
from tests.corpus import ARMS, BY_NAME  # noqa: E402
from urdf_tools.cli import main as urdf_fix  # noqa: E402


def quiet(fn, *args, **kwargs):
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*args, **kwargs)


def parity(robot, steps: int = 50) -> float:
    env = make("Reach", backend="mujoco", robot=robot)
    actions = np.random.default_rng(7).uniform(-1, 1, (steps,) + env.action_space.shape)
    env.close()
    runs = []
    for backend in ("mujoco", "pybullet"):
        env = make("Reach", backend=backend, robot=robot)
        obs = [env.reset(seed=3)[0]]
        for a in actions:
            o, _, terminated, truncated, _ = env.step(a)
            obs.append(o)
            if terminated or truncated:
                break
        env.close()
        runs.append(np.array(obs))
    n = min(len(r) for r in runs)
    return float(np.sqrt(np.mean((runs[0][:n] - runs[1][:n]) ** 2)))


def measure(arm, seeds: int, workdir: Path) -> dict:
    row = {"arm": arm.name, "source": arm.source}
    t = time.perf_counter()
    rc = quiet(urdf_fix, [str(arm.path), "-o", str(workdir / arm.name), "--json"])
    row["urdf_fix_s"], row["urdf_fix_rc"] = time.perf_counter() - t, rc
    report = json.loads((workdir / arm.name / "report.json").read_text())
    row["fixed"] = sorted({c["code"] for c in report["changes"]})
    row["packages"] = {n: w["rule"] for n, w in report["packages"].items()}
    urdf = workdir / arm.name / report["outputs"]["urdf"]
    robot = arm.name if arm.bundled else str(urdf)
    t = time.perf_counter()
    spec = robot_spec(robot)
    row["spec_s"] = time.perf_counter() - t
    row["arm_joints"], row["gripper"] = len(spec.arm_joints), len(spec.gripper_joints)
    t = time.perf_counter()
    for backend in pb.available_backends():
        pb.make_engine(backend, spec.path).close()
    row["load_s"] = time.perf_counter() - t
    t = time.perf_counter()
    check = run_check(robot)
    row["check_s"] = time.perf_counter() - t
    row.update(check_ok=check["ok"], passed=check["all_passed"],
               explained=[e["text"] for e in check["explanations"] if e["explains"]],
               implicit=check["implicit_joint_dynamics"].get("pybullet", False),
               **{k: check["measured"][k] for k in ("pd_rms_rad", "pd_max_rad",
                                                    "fall_rms_rad")})
    for backend in pb.available_backends():
        t = time.perf_counter()
        row[f"scripted_{backend}"] = scripted("Reach", backend, seeds, robot=robot)
        row[f"scripted_{backend}_s"] = time.perf_counter() - t
    t = time.perf_counter()
    row["parity_rms"] = parity(robot)
    row["parity_s"] = time.perf_counter() - t
    return row


def table(rows: list[dict]) -> str:
    head = ("| arm (source) | urdf-fix: exit, findings fixed | check: PD RMS / max, fall RMS "
            "[rad] | scripted Reach MuJoCo / PyBullet | Reach obs RMS | seconds: fix / spec / "
            "load / check / scripted / parity |")
    out = [head, "|---|---|---|---|---|---|"]
    for r in rows:
        fixed = ", ".join(r["fixed"]) or "none"
        verdict = "pass" if r["passed"] else ("explained" if r["check_ok"] else "FAIL")
        if r["implicit"]:
            verdict += ", implicit damping"
        out.append(
            f"| {r['arm']} ({r['source']}) | {r['urdf_fix_rc']}: {fixed} | {verdict}: "
            f"{r['pd_rms_rad']:.1e} / {r['pd_max_rad']:.1e}, {r['fall_rms_rad']:.1e} | "
            f"{r['scripted_mujoco']:.0%} / {r['scripted_pybullet']:.0%} | "
            f"{r['parity_rms']:.1e} | {r['urdf_fix_s']:.1f} / {r['spec_s']:.1f} / "
            f"{r['load_s']:.1f} / {r['check_s']:.1f} / "
            f"{r['scripted_mujoco_s'] + r['scripted_pybullet_s']:.1f} / {r['parity_s']:.1f} |")
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--arms", default=",".join(a.name for a in ARMS))
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--json")
    opts = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in opts.arms.split(","):
            arm = BY_NAME[name]
            if arm.missing():
                print(f"skipped {name}: {arm.missing()}", file=sys.stderr)
                continue
            rows.append(measure(arm, opts.seeds, Path(tmp)))
            print(f"{name}: done", file=sys.stderr, flush=True)
    print(table(rows))
    if opts.json:
        Path(opts.json).write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()

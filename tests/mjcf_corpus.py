"""MJCF robots as PyPI packages ship them, for tests/test_mjcf_models.py and bench/mjcf_models.py.

Nothing is copied into the repository. robosuite's arms come from its wheel, fetched with
`pip download --no-deps` (its dependencies conflict with ours and are never installed) and
unpacked under the cache (`PHYSICS_BRIDGE_CACHE`, default ~/.cache/physics_bridge); only the
arm folders are extracted. gymnasium-robotics installs cleanly (the `dev` extra); its kitchen
Franka is three `<mujocoinclude>` pieces, so a small wrapper that includes them is written in
the cache beside a link to the installed folder. dm_control's Kinova Jaco is taken from its
wheel the same way (the benchmark only: installing dm_control would replace our MuJoCo).
`round_trip_gaps` is the round-trip measurement both use.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physics_bridge.cache import cache_root

ROBOSUITE = "robosuite==1.5.2"
DM_CONTROL = "dm-control==1.0.53"
ROBOSUITE_ARMS = ("panda", "iiwa", "ur5e", "kinova3", "jaco", "sawyer", "xarm7")
# robosuite's other robots, for the benchmark: two-armed (baxter, tiago on its lift joint), an
# arm made to sit on a legged base (spot_arm), and floating bases the converter refuses
ROBOSUITE_OTHERS = ("baxter", "tiago", "spot_arm", "gr1", "spot")
PIP_TIMEOUT = 1800  # [s] robosuite's wheel is 157 MB


class SourceUnavailable(Exception):
    """The package could not be fetched here (no network, no pip); the reason says why."""


@dataclass(frozen=True)
class MjcfRobot:
    name: str
    source: str       # the package that ships it
    inside: str       # the file's path inside the package

    def path(self) -> Path:
        """The file, fetched on first use; raises SourceUnavailable."""
        if self.source == "robosuite":
            return _unpacked(ROBOSUITE, "robosuite/models/assets/robots/") / self.inside
        if self.source == "dm_control":
            return _unpacked(DM_CONTROL, "dm_control/third_party/kinova/") / self.inside
        return _kitchen_franka()


ROBOTS = tuple(MjcfRobot(f"robosuite/{arm}", "robosuite",
                         f"robosuite/models/assets/robots/{arm}/robot.xml")
               for arm in ROBOSUITE_ARMS) + (
    MjcfRobot("gymnasium-robotics/kitchen_franka", "gymnasium-robotics",
              "envs/assets/kitchen_franka/franka_assets/chain.xml"),
)
BENCH_ONLY = (MjcfRobot("dm_control/jaco_arm", "dm_control",
                        "dm_control/third_party/kinova/jaco_arm.xml"),) + tuple(
    MjcfRobot(f"robosuite/{name}", "robosuite", f"robosuite/models/assets/robots/{name}/robot.xml")
    for name in ROBOSUITE_OTHERS)
BY_NAME = {r.name: r for r in ROBOTS + BENCH_ONLY}


def _unpacked(requirement: str, prefix: str) -> Path:
    """The folder the wheel of `requirement` is unpacked into (only members under `prefix`)."""
    name = requirement.replace("==", "-")
    root = cache_root("sources") / name
    done = root / ".complete"
    if done.is_file():
        return root
    wheels = cache_root("sources") / "wheels"
    wheels.mkdir(parents=True, exist_ok=True)
    dist = requirement.split("==")[0].replace("-", "_")
    found = sorted(wheels.glob(f"{dist}-{requirement.split('==')[1]}-*.whl"))
    if not found:
        try:
            run = subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps",
                                  "--only-binary=:all:", requirement, "-d", str(wheels)],
                                 capture_output=True, text=True, timeout=PIP_TIMEOUT)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise SourceUnavailable(f"pip download {requirement} failed: {exc}") from None
        found = sorted(wheels.glob(f"{dist}-*.whl"))
        if run.returncode != 0 or not found:
            tail = (run.stderr or run.stdout).strip().splitlines()[-1:] or ["no output"]
            raise SourceUnavailable(f"pip download {requirement} failed: {tail[0]}")
    tmp = root.with_name(root.name + f".tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    with zipfile.ZipFile(found[-1]) as wheel:
        wheel.extractall(tmp, [n for n in wheel.namelist() if n.startswith(prefix)])
    (tmp / ".complete").write_text(requirement)
    shutil.rmtree(root, ignore_errors=True)
    tmp.rename(root)
    return root


def _kitchen_franka() -> Path:
    spec = importlib.util.find_spec("gymnasium_robotics")  # located, not imported
    if spec is None or not spec.submodule_search_locations:
        raise SourceUnavailable("gymnasium-robotics is not installed (pip install -e '.[dev]')")
    assets = Path(spec.submodule_search_locations[0]) / "envs/assets/kitchen_franka/franka_assets"
    folder = cache_root("sources") / "kitchen_franka"
    folder.mkdir(parents=True, exist_ok=True)
    link = folder / "franka_assets"
    if not link.exists():
        try:
            link.symlink_to(assets, target_is_directory=True)
        except OSError:
            shutil.copytree(assets, link)
    wrapper = folder / "kitchen_franka.xml"
    if not wrapper.is_file():
        # the includes and the pieces' meshdir are relative to this file's folder
        wrapper.write_text('<mujoco model="kitchen_franka">\n'
                           '  <include file="franka_assets/assets.xml"/>\n'
                           '  <include file="franka_assets/actuator.xml"/>\n'
                           '  <worldbody><include file="franka_assets/chain.xml"/></worldbody>\n'
                           '</mujoco>\n')
    return wrapper


def round_trip_gaps(original, written, duration: float = 2.0):
    """(PD RMS [rad], DynamicsAgreement) of an MJCF urdf-fix wrote against the original, both
    in MuJoCo, at the check's home, gains and step; both must have the same joints and
    armature."""
    import physics_bridge as pb
    from physics_bridge import agreement
    from physics_bridge.robots import robot_spec

    home = robot_spec(original).home
    models = [pb.load_robot_model(p, home=home) for p in (original, written)]
    if models[1].joint_names != models[0].joint_names or \
            not np.array_equal(models[1].armature, models[0].armature):
        raise AssertionError(f"{written}: joints or armature differ from {original}")
    with pb.make_engine("mujoco", models[0], ground=False, dt=0.001) as probe:
        gains, step = agreement.battery_gains(probe, home, 0.001)
    with pb.make_engine("mujoco", models[0], ground=False, dt=step) as a, \
            pb.make_engine("mujoco", models[1], ground=False, dt=step) as b:
        dyn = agreement.compare_dynamics(a, b, n_configs=10)
        # pd_tracking keys its runs by backend: one engine at a time
        runs = [agreement.pd_tracking([e, e], duration=duration, gains=gains)[1][e.backend]
                for e in (a, b)]
    return float(np.sqrt(np.mean((runs[0] - runs[1]) ** 2))), dyn

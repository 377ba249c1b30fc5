"""The robot registry: one entry per arm, one name per arm, everything the project knows of it,
and the RobotSpec of any other arm, derived from its model file (`robot_spec`).

Each bundled entry names a model file that an installed package ships (nothing is copied into
this repository), a non-singular home pose, the end-effector link, and what the Gymnasium tasks
need: the arm joints, the gripper joints and their travel, PD gains and the goal region.
Gains are per joint in the model's joint order; the tasks run them with gravity compensation.
A field left empty in an entry is derived from the model like any arm's (`physics_bridge.derive`
and `physics_bridge.gains`). Derived specs are cached by the file's content.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .cache import cache_root, content_key
from .errors import InvalidArgument, ModelLoadError

__all__ = ["RobotSpec", "ROBOTS", "bundled_robot", "resolve_robot", "robot_spec",
           "OVERRIDABLE"]

log = logging.getLogger(__name__)

TASK_DT = 0.002  # [s] the physics step the tasks run at, and their gains are derived for
# the Panda's and iiwa's goal box [m], in front of the base; other arms get their own
DEFAULT_GOAL = ((0.45, 0.0, 0.30), (0.15, 0.25, 0.15))
_DERIVATION = "v12"  # bump when a derivation rule changes, so cached specs are not reused


def _pybullet_data(relative: str) -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / relative


@dataclass(frozen=True)
class RobotSpec:
    """One arm. home in [rad] (fingers in [m]); kp in [N·m/rad], kd in [N·m·s/rad];
    joint_delta is the largest joint-position change one task action may ask for, in [rad];
    arm_joints are the joints root to end effector; gripper_joints the finger joints (driven
    together by one action, mimic followers included), empty for none; finger_links the links
    that hold an object in a grasp; task_home is where the tasks start, when it differs from
    home; goal_centre and goal_half_extent the box [m] Reach draws its targets from."""

    name: str
    file: str = ""                       # a model file, or a path inside pybullet_data
    home: tuple = ()
    ee_link: str = ""
    arm_joints: tuple = ()
    kp: tuple = ()
    kd: tuple = ()
    gripper_joints: tuple = ()
    gripper_range: tuple = (0.0, 0.0)    # finger joint travel [m] or [rad]: closed, open
    finger_links: tuple = ()
    joint_delta: float = 0.05
    # links whose origins stand in for the arm when measuring clearance to an obstacle
    clearance_links: tuple = field(default=())
    task_home: tuple | None = None
    goal_centre: tuple = ()
    goal_half_extent: tuple = ()
    # ((x, y), (half x, half y)) [m] where Pick places its cube; empty: under the goal box
    cube_region: tuple = ()
    in_pybullet_data: bool = False
    # the shipped file has non-physical inertias both engines refuse: load a cached copy with
    # the nearest valid tensors, the repair urdf-fix makes
    repair_inertias: bool = False

    @property
    def shipped_path(self) -> Path:
        """The model file as its package ships it."""
        return _pybullet_data(self.file) if self.in_pybullet_data else Path(self.file)

    @property
    def path(self) -> Path:
        """The model file the engines load (for repair_inertias, the cached repaired copy)."""
        if self.repair_inertias:
            from .model.inertia_repair import physical_copy
            return physical_copy(self.shipped_path)
        return self.shipped_path

    @property
    def end_effector(self) -> str:
        return self.ee_link

    @property
    def start(self) -> tuple:
        """The pose the tasks start from."""
        return self.home if self.task_home is None else self.task_home

    @property
    def has_gripper(self) -> bool:
        return bool(self.gripper_joints)

    @property
    def complete(self) -> bool:
        return bool(self.home and self.ee_link and self.arm_joints and self.kp and self.kd
                    and self.goal_centre)

    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.kp, dtype=float), np.array(self.kd, dtype=float)


OVERRIDABLE = tuple(f.name for f in dataclasses.fields(RobotSpec)
                    if f.name not in ("name", "file", "in_pybullet_data", "repair_inertias"))


ROBOTS: dict[str, RobotSpec] = {r.name: r for r in (
    RobotSpec(
        name="panda", file="franka_panda/panda.urdf", in_pybullet_data=True,
        home=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785, 0.04, 0.04),
        ee_link="panda_grasptarget", arm_joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        kp=(400.0,) * 7 + (200.0,) * 2, kd=(40.0,) * 7 + (20.0,) * 2,
        gripper_joints=("panda_finger_joint1", "panda_finger_joint2"),
        gripper_range=(0.0, 0.04), finger_links=("panda_leftfinger", "panda_rightfinger"),
        cube_region=((0.5, 0.0), (0.1, 0.15)),
        clearance_links=("panda_link3", "panda_link4", "panda_link5", "panda_link6",
                         "panda_link7", "panda_hand", "panda_grasptarget"),
        goal_centre=DEFAULT_GOAL[0], goal_half_extent=DEFAULT_GOAL[1],
    ),
    RobotSpec(
        name="iiwa", file="kuka_iiwa/model.urdf", in_pybullet_data=True,
        home=(0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0),
        ee_link="lbr_iiwa_link_7", arm_joints=tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8)),
        # Critically damped at about 30 rad/s per joint from the diagonal of M at home
        # (1.76 ... 0.001 kg·m²). The wrist joints are light: a uniform kd = 40 would make the
        # explicit PD update at dt = 2 ms unstable and joint 7 would spin up.
        kp=(1500.0, 2300.0, 450.0, 480.0, 12.0, 8.0, 1.0),
        kd=(100.0, 150.0, 30.0, 32.0, 0.8, 0.5, 0.06),
        clearance_links=("lbr_iiwa_link_3", "lbr_iiwa_link_4", "lbr_iiwa_link_5",
                         "lbr_iiwa_link_6", "lbr_iiwa_link_7"),
        # the tasks start with the elbow bent further: the pose their gains were tuned on
        task_home=(0.0, 0.6, 0.0, -1.6, 0.0, 0.9, 0.0),
        goal_centre=DEFAULT_GOAL[0], goal_half_extent=DEFAULT_GOAL[1],
    ),
    # gains and goal region derived from the model, like any arm's
    RobotSpec(
        name="xarm6", file="xarm/xarm6_robot.urdf", in_pybullet_data=True,
        repair_inertias=True, home=(0.0, -0.5, -0.5, 0.0, 1.0, 0.0), ee_link="link6",
    ),
)}


def bundled_robot(name: str) -> RobotSpec:
    """The registry entry for `name`, completed from its model where it leaves fields empty;
    raises InvalidArgument listing the known robots."""
    try:
        spec = ROBOTS[name]
    except (KeyError, TypeError):
        raise InvalidArgument(
            f"unknown robot {name!r}; known robots: {', '.join(ROBOTS)}") from None
    return spec if spec.complete else _completed(spec, TASK_DT)


def resolve_robot(name_or_path) -> tuple[Path, tuple[float, ...] | None]:
    """A bundled robot's model file and home pose, or the given path with no home pose."""
    text = os.fspath(name_or_path)
    if text in ROBOTS:
        robot = ROBOTS[text]
        return robot.path, robot.home or None
    return Path(text), None


def robot_spec(robot, dt: float = TASK_DT, **overrides) -> RobotSpec:
    """The RobotSpec of a bundled name, a RobotSpec, or a path to any file `make_engine` loads
    in both engines (its spec derived from the model, see `physics_bridge.derive`). Any field
    of OVERRIDABLE may be given; fields that depend on it (the home on the gripper, the gains
    on the home, ...) are derived after it."""
    unknown = set(overrides) - set(OVERRIDABLE)
    if unknown:
        raise InvalidArgument(f"unknown RobotSpec fields {sorted(unknown)}; valid: "
                              f"{', '.join(OVERRIDABLE)}")
    if isinstance(robot, RobotSpec):
        base = robot
    else:
        text = os.fspath(robot) if isinstance(robot, (str, os.PathLike)) else None
        if text is None:
            raise InvalidArgument(f"robot must be a name ({', '.join(ROBOTS)}), a RobotSpec "
                                  f"or a model file path, got {robot!r}")
        if text in ROBOTS:
            base = ROBOTS[text]
        else:
            path = Path(text)
            if not path.is_file() and (path.suffix or os.sep in text or path.exists()):
                raise ModelLoadError(path, "is a folder, not a model file" if path.is_dir()
                                     else "file not found", hint="Pass a URDF or MJCF file, or "
                                     f"one of the known robots: {', '.join(ROBOTS)}")
            if not path.is_file():
                raise InvalidArgument(f"unknown robot {text!r}: not a model file, and not one "
                                      f"of the known robots: {', '.join(ROBOTS)}")
            # the very file of a bundled robot is that robot: its registry home and goal
            # region, not ones derived from the file, which a policy trained on it never saw
            base = _bundled_file(path) or RobotSpec(name=path.stem, file=str(path.resolve()))
    spec = dataclasses.replace(base, **{k: tuple(v) if isinstance(v, (list, np.ndarray))
                                        else v for k, v in overrides.items()})
    return spec if spec.complete else _completed(spec, dt, frozenset(overrides))


def _bundled_file(path: Path) -> RobotSpec | None:
    """The registry entry whose shipped model file `path` is (the same file, by any path).
    An entry that loads a repaired copy of its file (the xArm6) is not matched: the raw file
    given by its path is loaded as it is, not silently repaired."""
    for spec in ROBOTS.values():
        if spec.repair_inertias:
            continue
        try:
            if os.path.samefile(spec.shipped_path, path):
                return spec
        except OSError:  # the package that ships it is not installed here
            continue
    return None


# ----- derivation ---------------------------------------------------------------------------

def _completed(spec: RobotSpec, dt: float, fixed: frozenset = frozenset()) -> RobotSpec:
    """spec with its empty fields derived from the model, cached by file content; fields in
    `fixed` are kept even when empty (gripper_joints=() means no gripper)."""
    path = spec.path
    given = {k: getattr(spec, k) for k in OVERRIDABLE
             if k in fixed or getattr(spec, k) not in ((), None, "")}
    key = content_key(path.read_bytes(), _DERIVATION, f"dt={dt}",
                      json.dumps(given, sort_keys=True, default=list))
    cached = cache_root("robots") / f"{key}.json"
    if cached.is_file():
        try:
            return dataclasses.replace(spec, **{k: tuple(v) if isinstance(v, list) else v
                                                for k, v in json.loads(cached.read_text())
                                                .items()})
        except (ValueError, TypeError):
            log.debug("ignoring unreadable cached spec %s", cached)
    derived = _derive(spec, path, dt, fixed)
    cached.parent.mkdir(parents=True, exist_ok=True)
    tmp = cached.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(derived))
    tmp.replace(cached)
    return dataclasses.replace(spec, **{k: tuple(v) if isinstance(v, list) else v
                                        for k, v in derived.items()})


def _arm_to(model, chain, grip, ee_link: str) -> tuple:
    """The movable joints from the root to `ee_link` (default: the chain's arm), no gripper."""
    if not ee_link:
        return tuple(j for j in chain.arm_joints if j not in grip)
    parent_joint = {j.child: j for j in model.joints}
    parent_fixed = {child: parent for parent, child in model.fixed_joints}
    path, link = [], ee_link
    while link != model.root_link:
        if link in parent_joint:
            path.append(parent_joint[link].name)
            link = parent_joint[link].parent
        elif link in parent_fixed:
            link = parent_fixed[link]
        else:
            break
    return tuple(j for j in reversed(path) if j not in grip)


def _derive(spec: RobotSpec, path: Path, dt: float, fixed: frozenset) -> dict:
    from . import available_backends, make_engine
    from . import load_robot_model
    from .derive import (Chain, classify, clearance_floor, derive_home, goal_region,
                         with_mimic)
    from .gains import stable_gains

    backend = "mujoco" if "mujoco" in available_backends() else available_backends()[0]
    engine = make_engine(backend, path, dt=dt, ground=True, self_collision=True,
                         objects=[clearance_floor(load_robot_model(path))])
    try:
        model = engine.model
        names = model.joint_names
        chain = classify(model)
        for attr in ("arm_joints", "gripper_joints"):
            unknown = [j for j in getattr(spec, attr) if j not in names]
            if unknown:
                raise InvalidArgument(f"{path}: {attr} {unknown} are not movable joints of the "
                                      f"model; valid: {', '.join(names)}")
        if spec.ee_link and spec.ee_link not in model.link_names:
            raise InvalidArgument(f"{path}: ee_link {spec.ee_link!r} is not a link of the "
                                  f"model; valid: {', '.join(model.link_names)}")
        grip = spec.gripper_joints if "gripper_joints" in fixed else \
            spec.gripper_joints or chain.gripper_joints
        if spec.gripper_joints:  # the followers of the named leaders are gripper joints too
            grip = tuple(dict.fromkeys(grip + tuple(
                j.name for j in model.joints if j.mimic is not None and j.mimic[0] in grip)))
        arm = spec.arm_joints or _arm_to(model, chain, grip, spec.ee_link)
        if not arm:
            # a wheeled or gripper-only model (pybullet_data's r2d2): the tasks, the home
            # search and the gains all act on an arm, so there is nothing to derive them for
            raise InvalidArgument(
                f"{path}: no arm found: no chain of movable joints leads from the root link "
                f"{model.root_link!r} to an end effector outside the gripper (movable joints: "
                f"{', '.join(names) or 'none'}). If the model is an arm, name its joints: "
                f"robot_spec(path, arm_joints=(...), ee_link=...)")
        chain = Chain(arm, grip, spec.ee_link or chain.ee_link,
                      spec.finger_links or chain.finger_links, chain.base)
        if spec.home:
            home = np.asarray(spec.home, dtype=float)
            if home.size != len(names):
                raise InvalidArgument(f"{path}: home has {home.size} values for "
                                      f"{len(names)} joints ({', '.join(names)})")
            home = with_mimic(model, home)
        else:
            home = derive_home(engine, chain)
        if spec.kp and spec.kd:
            kp, kd = spec.kp, spec.kd
        else:
            # one spec serves both engines, and PyBullet does not simulate armature
            gains = stable_gains(engine, home, dt, without_armature=True)
            kp, kd = gains.kp.tolist(), gains.kd.tolist()
        if spec.goal_centre:
            centre, half = spec.goal_centre, spec.goal_half_extent
        else:
            centre, half = (v.tolist() for v in goal_region(engine, chain, home))
        gi = [names.index(j) for j in grip]
        leaders = [i for i in gi if model.joints[i].mimic is None] or gi
        grange = spec.gripper_range if spec.gripper_range != (0.0, 0.0) or not leaders else (
            float(model.lower[leaders[0]]), float(model.upper[leaders[0]]))
        clearance = spec.clearance_links or tuple(
            dict.fromkeys([model.joints[names.index(j)].child for j in arm[2:]]
                          + [chain.ee_link]))
    finally:
        engine.close()
    return {"home": [float(v) for v in home], "ee_link": chain.ee_link,
            "arm_joints": list(arm), "gripper_joints": list(grip),
            "finger_links": list(chain.finger_links), "gripper_range": list(grange),
            "kp": [float(v) for v in kp], "kd": [float(v) for v in kd],
            "goal_centre": [float(v) for v in centre],
            "goal_half_extent": [float(v) for v in half],
            "clearance_links": list(clearance)}


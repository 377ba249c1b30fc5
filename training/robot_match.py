"""The robot a policy was trained on, recorded in its manifest and compared with the robot of
the env it is run on.

A robot is known to an env by its name, and a model file's name is its stem, so a policy for
`ur10_robot.urdf` would run on any other arm saved under that name, with no error and nonsense
actions. What the policy learned depends on the arm's kinematics, so that is what is recorded:
the joint names, their limits, the end-effector link, and its Jacobian at the policy's home pose
(link lengths and axes, independent of the masses that domain randomisation changes and of the
inertials that `urdf-fix` repairs). Both engines compute the Jacobian alike (they agree to the
recorded 1e-6 on the bundled Panda). The home itself is not compared: a copy of a bundled arm
gets a home derived from its file, and starting elsewhere is not being another arm. It is
another task, though: `task_differences` names a home (or goal region, where the manifest
records one) that is not the policy's, for the commands to warn of before the episodes.
"""

from __future__ import annotations

import math

import numpy as np

# [rad or m, and m/rad] entries closer than this are the same robot: far above the two engines'
# disagreement, far below any change of a link length or a limit that a policy would notice
TOLERANCE = 1e-3
DIGITS = 6   # recorded to 1e-6


def kinematics(env) -> dict:
    """The record of the env's robot: joint names, limits, the end-effector link, the home
    pose and the end effector's Jacobian there."""
    u = env.unwrapped
    return {**_joints_and_link(u), "home": [round(float(v), DIGITS) for v in u.home],
            "ee_jacobian_at_home": _jacobian(u, u.robot.ee_link, u.home),
            **_goal_region(u)}


def _goal_region(u) -> dict:
    """The box [m] Reach draws its targets from, when the robot has one."""
    robot = u.robot
    if not (robot.goal_centre and robot.goal_half_extent):
        return {}
    return {"goal_centre": [round(float(v), DIGITS) for v in robot.goal_centre],
            "goal_half_extent": [round(float(v), DIGITS) for v in robot.goal_half_extent]}


def _joints_and_link(u) -> dict:
    return {"joints": list(u.engine.joint_names),
            "lower": [_limit(v) for v in u.lower], "upper": [_limit(v) for v in u.upper],
            "ee_link": u.robot.ee_link}


def _jacobian(u, link: str, q) -> list:
    jac = u.engine.jacobian(link, np.asarray(q, dtype=float))
    return [[round(float(v), DIGITS) for v in row] for row in jac]


def _limit(v) -> float | None:
    """A limit as recorded: None for a joint without one (JSON has no infinity)."""
    return round(float(v), DIGITS) if math.isfinite(v) else None


def parsed(data) -> dict:
    """A manifest's record, checked for shape and finite numbers (ValueError otherwise, naming
    the field, which the manifest reader reports as malformed)."""
    try:
        return _parsed(data)
    except (KeyError, TypeError, ValueError) as exc:
        detail = f"no {exc}" if isinstance(exc, KeyError) else str(exc)
        raise ValueError(f"robot_kinematics: {detail}") from None


def _parsed(data) -> dict:
    if not isinstance(data, dict):
        raise TypeError(f"an object expected, got {type(data).__name__}")
    joints = data["joints"]
    if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints):
        raise TypeError("joints must be a list of joint names")
    n = len(joints)
    lower, upper = _numbers(data["lower"], n, True), _numbers(data["upper"], n, True)
    if not isinstance(data["ee_link"], str):
        raise TypeError("ee_link must be a link name")
    rows = data["ee_jacobian_at_home"]
    if not isinstance(rows, list) or len(rows) != 6:
        raise ValueError("ee_jacobian_at_home must have 6 rows")
    goal = {k: _numbers(data[k], 3) for k in ("goal_centre", "goal_half_extent")
            if data.get(k) is not None}  # absent from bundles written before it was recorded
    return {"joints": joints, "lower": lower, "upper": upper, "ee_link": data["ee_link"],
            "home": _numbers(data["home"], n),
            "ee_jacobian_at_home": [_numbers(row, n) for row in rows], **goal}


def _numbers(values, n: int, limits: bool = False) -> list:
    if not isinstance(values, list) or len(values) != n:
        raise ValueError(f"expected a list of {n} numbers")
    out = []
    for v in values:
        if v is None and limits:
            out.append(None)
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"expected finite numbers, got {v!r}")
        out.append(float(v))
    return out


def _shown(v) -> str:
    return "none" if v is None else f"{v:.4g}"


def differences(recorded: dict, env) -> list[str]:
    """What differs between the recorded robot and the env's, in words (empty if nothing).
    The Jacobian is compared at the recorded home: an env whose home was derived from the
    model file (a copy of a bundled arm) starts elsewhere, which is no other arm."""
    now = _joints_and_link(env.unwrapped)  # the Jacobian is taken at the recorded home
    if now["joints"] != recorded["joints"]:
        return [f"joints {now['joints']} (policy: {recorded['joints']})"]
    if now["ee_link"] != recorded["ee_link"]:
        return [f"end-effector link {now['ee_link']} (policy: {recorded['ee_link']})"]
    out = []
    for key, what in (("lower", "lower limit"), ("upper", "upper limit")):
        for name, a, b in zip(now["joints"], now[key], recorded[key]):
            if (a is None) != (b is None) or (a is not None and abs(a - b) > TOLERANCE):
                out.append(f"{name} {what} {_shown(a)} (policy: {_shown(b)})")
    here = _jacobian(env.unwrapped, recorded["ee_link"], recorded["home"])
    gap = float(np.max(np.abs(np.subtract(here, recorded["ee_jacobian_at_home"]))))
    if gap > TOLERANCE:
        out.append(f"end-effector Jacobian at home differs by up to {gap:.3g} (link lengths "
                   "or joint axes differ)")
    return out


def task_differences(recorded: dict, env) -> list[str]:
    """Where the env's task is not the one the policy was trained on, in words (empty if
    nothing): its start pose, and its goal region when the manifest records one. An arm of the
    policy's kinematics that starts elsewhere runs, but its success rate measures another task."""
    u = env.unwrapped
    out = []
    home, theirs = np.asarray(u.home, dtype=float), np.asarray(recorded["home"], dtype=float)
    if home.shape == theirs.shape:
        gap = np.abs(home - theirs)
        worst = int(np.argmax(gap))
        if gap[worst] > TOLERANCE:
            joint = u.engine.model.joints[worst]
            unit = "m" if joint.type == "prismatic" else "rad"
            out.append(f"the env's home pose differs from the policy's by up to "
                       f"{gap[worst]:.3g} {unit} at {joint.name}")
    for key, what in (("goal_centre", "centre"), ("goal_half_extent", "half extent")):
        if key in recorded:
            here = np.asarray(getattr(u.robot, key, ()), dtype=float)
            if here.shape != (3,) or np.max(np.abs(here - recorded[key])) > TOLERANCE:
                out.append(f"the env's goal region {what} is {_xyz(here)} m (policy's: "
                           f"{_xyz(recorded[key])} m)")
    return out


def _xyz(v) -> str:
    return "(" + ", ".join(f"{float(x):.3g}" for x in v) + ")"


def env_record(full: str, env) -> dict:
    """What a bundle records of the env it was made for: the env id, the robot's name, the
    control mode and the robot's kinematics (None for an env that is not this package's)."""
    u = env.unwrapped
    robot = getattr(u, "robot", None)
    return {"env": full, "robot": getattr(robot, "name", None),
            "control": getattr(u, "control", None),
            "robot_kinematics": kinematics(env) if robot is not None else None}

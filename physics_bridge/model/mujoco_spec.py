"""How a RobotModel becomes a MuJoCo model: the one set of rules for the engine and for the MJCF
that `urdf-fix` writes, so that the file a user opens in MuJoCo behaves like the engine.

- The URDF importer keeps fixed links, visuals and absolute mesh paths only when the compiler
  flags sit inside the URDF (`URDF_COMPILER`); set on the spec after parsing they are ignored.
- Joint damping, Coulomb friction (frictionloss), armature, position limits and the effort limit
  (the joint's actuator force range, which clamps every actuator on the joint together) come
  from the RobotModel, with stiffer limit and friction constraints than MuJoCo's defaults.
- One torque actuator per driven joint, named `<joint>_motor`.
- Self-collision filtering by link groups (`RobotModel.self_collision_exclusions`), the same
  pairs the PyBullet adapter filters.
- A `home` keyframe at the model's home pose.
"""

from __future__ import annotations

import re

import mujoco
import numpy as np

from .robot import RobotModel

__all__ = ["URDF_COMPILER", "DEFAULT_FRICTION", "urdf_for_mujoco", "constraint_timeconst",
           "friction_timeconst", "apply_joint_properties", "add_torque_actuators", "actuator_name",
           "exclude_self_collision_pairs", "add_home_keyframe"]

URDF_COMPILER = {"discardvisual": "false", "fusestatic": "false", "strippath": "false",
                 "balanceinertia": "false"}
# MuJoCo's default geom friction: sliding, torsional, rolling.
DEFAULT_FRICTION = (1.0, 0.005, 0.0001)
# MuJoCo's joint limits are soft constraints; a time constant of 5 ms (default 20 ms) keeps the
# penetration past a limit to a few mrad, close to PyBullet's hard limits, while staying above
# the 2*dt that MuJoCo needs for stability.
LIMIT_TIMECONST = 0.005  # [s]
# Friction loss, though, must hold a joint whose PD pull is weaker than its friction (the Z1's
# wrist: 1 N·m of friction, kp = 1.2 N·m/rad) as still as PyBullet's motor does; at 5 ms and
# MuJoCo's default impedance (0.9) it creeps 0.09 rad in 5 s. The stiffest stable setting,
# a time constant of 2 dt and an impedance of 0.9999, brings the gap from 2.4e-2 to 5e-5 rad.
FRICTION_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
DEFAULT_TIMESTEP = 0.002  # [s], MuJoCo's own default, for files written without an engine


def urdf_for_mujoco(text: str) -> str:
    """The URDF text with MuJoCo's compiler flags injected (any old <mujoco> block replaced)."""
    flags = "<mujoco><compiler " + " ".join(f'{k}="{v}"' for k, v in URDF_COMPILER.items()) \
        + "/></mujoco>"
    text = re.sub(r"<mujoco\b.*?</mujoco>", "", text, flags=re.S)
    return re.sub(r"(<robot\b[^>]*?)(/?)>", lambda m: m.group(1) + ">" + flags
                  if not m.group(2) else m.group(0), text, count=1)


def constraint_timeconst(dt: float) -> float:
    return max(LIMIT_TIMECONST, 2.0 * dt)


def friction_timeconst(dt: float) -> float:
    return 2.0 * dt


def actuator_name(joint: str) -> str:
    return f"{joint}_motor"


def apply_joint_properties(spec: mujoco.MjSpec, model: RobotModel, dt: float) -> None:
    """Damping, friction loss, armature, limits and effort of every movable joint."""
    timeconst = constraint_timeconst(dt)
    # An MJCF's compiler reads angles in degrees unless it says otherwise (MuJoCo's default),
    # and converts a range set on the spec at compile time as it would the file's: the model's
    # limits, in radians, went in as degrees and came out 57.3 times narrower (±90° as ±1.57°)
    to_spec_angle = np.degrees(1.0) if spec.compiler.degree else 1.0
    angular = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_BALL)
    for joint in model.joints:
        js = spec.joint(joint.name)
        if js is None:
            from ..errors import ModelLoadError
            raise ModelLoadError(model.path, "joint missing after MuJoCo's import",
                                 f"<joint name={joint.name!r}>",
                                 "Check that the joint connects two links of the robot")
        js.damping = [joint.damping, 0.0, 0.0] if np.ndim(js.damping) else joint.damping
        js.frictionloss = joint.friction
        js.solref_friction = [friction_timeconst(dt), 1.0]
        js.solimp_friction = list(FRICTION_SOLIMP)
        js.armature = joint.armature
        if np.isfinite(joint.effort):
            js.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
            js.actfrcrange = [-joint.effort, joint.effort]
        else:
            js.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if np.isfinite(joint.lower) and np.isfinite(joint.upper):
            js.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            unit = to_spec_angle if js.type in angular else 1.0
            js.range = [joint.lower * unit, joint.upper * unit]
            js.solref_limit = [timeconst, 1.0]
        else:
            js.limited = mujoco.mjtLimited.mjLIMITED_FALSE


def add_torque_actuators(spec: mujoco.MjSpec, model: RobotModel, joints=None,
                         limit_ctrl: bool = True) -> list[str]:
    """A torque actuator (gain 1, no bias) per joint in `joints` (default: every joint that is
    not a mimic follower). With limit_ctrl the control range is the effort limit; the engine
    leaves it open because it rewrites the bias into a PD law whose ctrl is not a torque."""
    names = []
    chosen = model.joints if joints is None else joints
    for joint in chosen:
        if joints is None and joint.mimic is not None:
            continue  # a mimic follower is driven by its equality, not by a motor
        act = spec.add_actuator()
        act.name = actuator_name(joint.name)
        act.target = joint.name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm = np.eye(1, 10).ravel()
        act.biasprm = np.zeros(10)
        if limit_ctrl and np.isfinite(joint.effort):
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-joint.effort, joint.effort]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-joint.effort, joint.effort]
        else:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        names.append(act.name)
    return names


def exclude_self_collision_pairs(spec: mujoco.MjSpec, model: RobotModel) -> list[tuple]:
    """Exclude the link pairs the interface never lets collide (see RobotModel). A pair the
    spec already excludes (an MJCF that `urdf-fix` or a user wrote with these excludes) is
    left as it is: adding it again would repeat its name, which MuJoCo refuses."""
    pairs = model.self_collision_exclusions()
    present = {frozenset((e.bodyname1, e.bodyname2)) for e in spec.excludes}
    names = {e.name for e in spec.excludes}
    for a, b in pairs:
        if frozenset((a, b)) in present:
            continue
        exclude = spec.add_exclude()
        name, k = f"exclude_{a}_{b}", 1
        while name in names:  # a user's exclude of other bodies under this name
            name, k = f"exclude_{a}_{b}_{k}", k + 1
        exclude.name = name
        names.add(name)
        exclude.bodyname1, exclude.bodyname2 = a, b
    return pairs


def add_home_keyframe(spec: mujoco.MjSpec, model: RobotModel) -> np.ndarray:
    """A keyframe `home` at the model's home pose (other qpos entries at MuJoCo's qpos0)."""
    compiled = spec.compile()
    qpos = compiled.qpos0.copy()
    for joint, value in zip(model.joints, model.home):
        qpos[compiled.joint(joint.name).qposadr[0]] = value
    spec.add_key(name="home", qpos=qpos.tolist())
    return qpos

"""RobotModel from an MJCF file, for the MuJoCo backend: joints, limits and dynamics as compiled.

Reading the compiled `MjModel` rather than the XML means defaults, classes, includes and the
compiler's settings (angle units, autolimits, inertiafromgeom) are already applied. The rules
here (names, the effort bound, joint couplings) are also the MJCF -> URDF converter's, so that
both engines see the same joints with the same limits.

Effort, in order: the joint's `actuatorfrcrange`; else, over the actuators on the joint, the sum
of |gear| * max|forcerange| (force-limited) or |gear| * |gain| * max|ctrlrange| (a ctrl-limited
motor: fixed gain, no bias); else no limit (a position servo's ctrlrange is a position, not a
force, and a joint without actuator has no bound in the file).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

from ..errors import ModelLoadError
from .inertia import Inertial
from .robot import JointSpec, RobotModel, default_home

__all__ = ["robot_model_from_mjcf", "compile_mjcf", "model_name", "body_name", "joint_name",
           "joint_effort", "joint_couplings", "ARM_JOINTS", "WORLD"]

ARM_JOINTS = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute",
              int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}
WORLD = "world"  # MuJoCo's name for body 0, and the URDF root that stands for it
_JOINT_TRANSMISSIONS = frozenset({int(mujoco.mjtTrn.mjTRN_JOINT),
                                  int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)})


def compile_mjcf(path: Path) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ModelLoadError(path, f"MuJoCo cannot load the MJCF: {exc}", "mujoco",
                             "Fix the MJCF first: both engines start from the compiled "
                             "model") from None


def model_name(m: mujoco.MjModel) -> str:
    """The <mujoco model=...> name ('' when unset): the first entry of MuJoCo's names."""
    names = bytes(m.names)
    return names[:names.index(b"\0")].decode(errors="replace")


def body_name(m: mujoco.MjModel, b: int) -> str:
    """The body's name; an unnamed body is `body<i>`, body 0 is `world`."""
    if b == 0:
        return WORLD
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"


def joint_name(m: mujoco.MjModel, j: int) -> str:
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"


def joint_effort(m: mujoco.MjModel, j: int) -> tuple[float, str]:
    """(effort bound [N·m or N], the rule that gave it); inf when the file bounds nothing."""
    if m.jnt_actfrclimited[j]:
        return float(np.abs(m.jnt_actfrcrange[j]).max()), "joint actuatorfrcrange"
    total, rules = 0.0, []
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) not in _JOINT_TRANSMISSIONS or m.actuator_trnid[a, 0] != j:
            continue
        gear = abs(float(m.actuator_gear[a, 0]))
        if m.actuator_forcelimited[a]:
            total += gear * float(np.abs(m.actuator_forcerange[a]).max())
            rules.append("|gear|·max|forcerange|")
        elif (m.actuator_ctrllimited[a]
              and int(m.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
              and int(m.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_NONE)):
            total += gear * abs(float(m.actuator_gainprm[a, 0])) * \
                float(np.abs(m.actuator_ctrlrange[a]).max())
            rules.append("|gear|·|gain|·max|ctrlrange| (motor)")
        else:
            return np.inf, "none: an actuator without a force bound (a servo's ctrlrange is " \
                           "a position)"
    if not rules:
        return np.inf, "none: no actuator on the joint"
    return total, " + ".join(rules)


def joint_couplings(m: mujoco.MjModel) -> dict[int, tuple[int, float, float, int]]:
    """Linear joint equalities: follower joint id -> (leader joint id, multiplier, offset,
    equality id), with q_follower = multiplier * q_leader + offset in qpos terms. MuJoCo couples
    q - qpos0: q_f - ref_f = c0 + c1 (q_l - ref_l), so the offset is c0 + ref_f - c1 ref_l.
    Polynomial couplings (c2..c4 != 0) and single-joint locks are not linear: left out."""
    out = {}
    for e in range(m.neq):
        if int(m.eq_type[e]) != int(mujoco.mjtEq.mjEQ_JOINT) or m.eq_obj2id[e] < 0:
            continue
        c = m.eq_data[e][:5]
        if np.any(c[2:] != 0):
            continue
        follower, leader = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
        ref_f = float(m.qpos0[m.jnt_qposadr[follower]])
        ref_l = float(m.qpos0[m.jnt_qposadr[leader]])
        out[follower] = (leader, float(c[1]), float(c[0] + ref_f - c[1] * ref_l), e)
    return out


def _inertial(m: mujoco.MjModel, b: int) -> Inertial:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, m.body_iquat[b])
    rot = rot.reshape(3, 3)
    tensor = rot @ np.diag(m.body_inertia[b]) @ rot.T
    return Inertial(float(m.body_mass[b]), tuple(float(v) for v in m.body_ipos[b]),
                    tuple(map(tuple, tensor.tolist())))


# attributes that hold names or paths, never numbers (a mesh may be called "inf")
_NAMES = frozenset({"name", "file", "class", "childclass", "mesh", "material", "texture",
                    "hfield", "joint", "body", "site", "target", "tendon", "actuator", "objname",
                    "geom1", "geom2", "body1", "body2", "joint1", "joint2", "prefix", "meshdir",
                    "texturedir", "assetdir", "model", "content_type"})


def _non_finite_numbers(value: str) -> bool:
    """A list of numbers (every token one) of which one is NaN or infinite."""
    tokens = value.split()
    try:
        numbers = [float(t) for t in tokens]
    except ValueError:
        return False
    return bool(numbers) and not all(math.isfinite(x) for x in numbers)


def _check_spec(path: Path, root) -> None:
    """What MuJoCo takes silently and the URDF path refuses: a NaN or infinite number in an
    attribute of `root` (the file as the loader parsed it; MuJoCo warns, then a NaN mass
    becomes the density's: NaN is its "unset"), and a joint range whose lower end is above its
    upper (the joint becomes unlimited)."""
    for elem in root.iter():
        for attr, value in elem.attrib.items():
            if attr not in _NAMES and _non_finite_numbers(value):
                name = elem.get("name")
                raise ModelLoadError(path, f"{attr}={value!r} is not a finite number",
                                     f"<{elem.tag}{f' name={name!r}' if name else ''}>",
                                     "Give a finite value")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError:
        return
    for joint in spec.joints:
        lower, upper = (float(v) for v in joint.range)
        if joint.limited != mujoco.mjtLimited.mjLIMITED_FALSE and lower > upper:
            raise ModelLoadError(path, f"range lower {lower:g} is above upper {upper:g}",
                                 f"<joint name={joint.name!r}>",
                                 "Swap the two values (MuJoCo would leave the joint unlimited)")


def robot_model_from_mjcf(path: Path, home=None, root=None) -> RobotModel:
    """The robot of an MJCF file; `root` is its parsed tree when the caller has it (the
    loader's guarded parse), else the file is parsed here the same way."""
    if root is None:
        from .source import read_source  # the guarded parser (entities, depth, size)
        root = read_source(path).root
    _check_spec(path, root)
    m = compile_mjcf(path)
    couplings = joint_couplings(m)
    joints = []
    for j in range(m.njnt):
        if int(m.jnt_type[j]) not in ARM_JOINTS:
            continue  # free and ball joints are not arm joints
        body = m.jnt_bodyid[j]
        limited = bool(m.jnt_limited[j])
        lower, upper = (m.jnt_range[j] if limited else (-np.inf, np.inf))
        dof = m.jnt_dofadr[j]
        kind = ARM_JOINTS[int(m.jnt_type[j])]
        mimic = None
        if j in couplings:
            leader, multiplier, offset, _ = couplings[j]
            mimic = (joint_name(m, leader), multiplier, offset)
        joints.append(JointSpec(
            name=m.joint(j).name, type="continuous" if kind == "revolute" and not limited
            else kind, parent=body_name(m, m.body_parentid[body]), child=body_name(m, body),
            lower=float(lower), upper=float(upper), effort=joint_effort(m, j)[0],
            velocity=np.inf, damping=float(m.dof_damping[dof]),
            friction=float(m.dof_frictionloss[dof]), armature=float(m.dof_armature[dof]),
            mimic=mimic))
    if not joints:
        raise ModelLoadError(path, "the MJCF has no hinge or slide joint", "joint")
    if any(not j.name for j in joints):
        raise ModelLoadError(path, "every joint needs a name", "joint")
    links = tuple(body_name(m, b) for b in range(1, m.nbody))
    fixed = tuple((body_name(m, m.body_parentid[b]), body_name(m, b)) for b in range(1, m.nbody)
                  if m.body_jntnum[b] == 0 and m.body_parentid[b] != 0)
    lower = np.array([j.lower for j in joints])
    upper = np.array([j.upper for j in joints])
    home_q = default_home(lower, upper) if home is None else np.asarray(home, float).reshape(-1)
    if m.nkey and home is None:
        key = m.key("home").id if "home" in [m.key(k).name for k in range(m.nkey)] else 0
        qadr = [m.jnt_qposadr[m.joint(j.name).id] for j in joints]
        home_q = np.asarray(m.key_qpos[key])[qadr]
    if home_q.shape != (len(joints),):
        raise ModelLoadError(path, f"home pose has {home_q.size} values for {len(joints)} "
                             "joints", hint=f"Give one value per joint: "
                             f"{', '.join(j.name for j in joints)}")
    # robosuite ships every arm as robot.xml: the model's own name says which
    return RobotModel(name=model_name(m) or path.stem, path=path.resolve(), format="mjcf",
                      source_text=path.read_text(), joints=tuple(joints), link_names=links,
                      root_link=links[0], home=home_q, fixed_links=tuple(c for _, c in fixed),
                      fixed_joints=fixed,
                      inertials={body_name(m, b): _inertial(m, b) for b in range(1, m.nbody)})

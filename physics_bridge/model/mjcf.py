"""RobotModel from an MJCF file, for the MuJoCo backend: joints, limits and dynamics as compiled."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from ..errors import ModelLoadError
from .robot import JointSpec, RobotModel, default_home

_TYPES = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute", int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}


def robot_model_from_mjcf(path: Path, home=None) -> RobotModel:
    try:
        m = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise ModelLoadError(path, f"MuJoCo cannot load the MJCF: {exc}") from None
    joints = []
    for j in range(m.njnt):
        if int(m.jnt_type[j]) not in _TYPES:
            continue  # free and ball joints are not arm joints
        body = m.jnt_bodyid[j]
        limited = bool(m.jnt_limited[j])
        lower, upper = (m.jnt_range[j] if limited else (-np.inf, np.inf))
        effort = (max(abs(m.jnt_actfrcrange[j][0]), abs(m.jnt_actfrcrange[j][1]))
                  if m.jnt_actfrclimited[j] else np.inf)
        dof = m.jnt_dofadr[j]
        joints.append(JointSpec(
            name=m.joint(j).name, type="revolute" if limited or _TYPES[int(m.jnt_type[j])] != "revolute"
            else "continuous", parent=m.body(m.body_parentid[body]).name, child=m.body(body).name,
            lower=float(lower), upper=float(upper), effort=float(effort), velocity=np.inf,
            damping=float(m.dof_damping[dof]), friction=float(m.dof_frictionloss[dof]),
            armature=float(m.dof_armature[dof])))
    if not joints:
        raise ModelLoadError(path, "the MJCF has no hinge or slide joint", "joint")
    if any(not j.name for j in joints):
        raise ModelLoadError(path, "every joint needs a name", "joint")
    links = tuple(m.body(b).name for b in range(1, m.nbody))
    lower = np.array([j.lower for j in joints])
    upper = np.array([j.upper for j in joints])
    home_q = default_home(lower, upper) if home is None else np.asarray(home, float).reshape(-1)
    if m.nkey and home is None:
        key = m.key("home").id if "home" in [m.key(k).name for k in range(m.nkey)] else 0
        qadr = [m.jnt_qposadr[m.joint(j.name).id] for j in joints]
        home_q = np.asarray(m.key_qpos[key])[qadr]
    return RobotModel(name=path.stem, path=path.resolve(), format="mjcf",
                      source_text=path.read_text(), joints=tuple(joints), link_names=links,
                      root_link=links[0], home=home_q)

"""The plant's MuJoCo model: the URDF compiled by MuJoCo's own importer, plus hidden parts.

Hidden parts are what the nominal model lacks and the "real" arm has:
  payload          an extra body welded to the last arm link (a box with its own inertia)
  mass scale       a link's mass and inertia tensor scaled by a ratio
  armature         reflected rotor inertia on a joint (MuJoCo joint armature)
  gravity          a tilted mounting (gravity rotated in the base frame)
  rotors           a hidden motor rotor per joint, a 1-DOF body of its own, coupled to the link
                   joint by a fixed tendon (rotor angle minus link angle): a spring for an
                   elastic transmission, a dead-band spring for a gear with play. The motor
                   torque then acts on the rotor, not on the link (Spong's flexible-joint model).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np


@dataclass(frozen=True)
class Rotor:
    """A hidden motor rotor on `joint`: inertia [kg·m²], transmission stiffness [N·m/rad] and
    damping [N·m·s/rad]; `half_play` [rad] > 0 makes the spring a dead band of ±half_play."""

    joint: str
    inertia: float
    stiffness: float
    damping: float
    half_play: float = 0.0


@dataclass(frozen=True)
class Hidden:
    """Body- and joint-level changes to the nominal arm (all optional)."""

    payload: tuple | None = None          # (mass [kg], com (3,) [m] in the last link frame)
    mass_scale: dict = field(default_factory=dict)   # link -> ratio
    armature: dict = field(default_factory=dict)     # joint -> [kg·m²]
    gravity: tuple = (0.0, 0.0, -9.81)
    rotors: tuple = ()                    # Rotor, ...


@dataclass(frozen=True)
class Arm:
    """A compiled plant model and where its arm joints and rotors live in MuJoCo's arrays."""

    model: mujoco.MjModel
    joints: tuple[str, ...]               # the revolute arm joints, in file order
    qadr: np.ndarray
    dadr: np.ndarray
    rotor_qadr: dict                      # joint -> qpos address of its rotor
    rotor_dadr: dict                      # joint -> dof address of its rotor
    last_link: str


def _importable_urdf(path: Path) -> tuple[str, list[str], list[str], str]:
    """URDF text for MuJoCo's importer: geometry dropped (the plant needs dynamics only, and
    mesh references would need package:// resolution), and the inertias kept exactly as the
    file states them. MuJoCo fuses fixed links by default and then drops the inertia of a
    massless one; a real arm has whatever the description says, so fusing is off.
    Returns (text, revolute joints, other movable joints, last arm link)."""
    root = ET.parse(path).getroot()
    for tag in ("gazebo", "transmission", "mujoco"):
        for el in root.findall(tag):
            root.remove(el)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    revolute, other, last = [], [], None
    for j in root.findall("joint"):
        kind = j.get("type")
        if kind in ("revolute", "continuous"):
            revolute.append(j.get("name"))
            last = j.find("child").get("link")
        elif kind in ("prismatic", "floating", "planar"):
            other.append(j.get("name"))
    flags = ET.Element("mujoco")
    ET.SubElement(flags, "compiler", fusestatic="false", balanceinertia="false",
                  discardvisual="true")
    root.insert(0, flags)
    text = ET.tostring(root, encoding="unicode")
    return re.sub(r"<\?xml[^>]*\?>", "", text), revolute, other, last


def build_arm(urdf, hidden: Hidden = Hidden(), dt: float = 2.5e-4) -> Arm:
    """Compile the plant for `urdf` with `hidden` parts, physics step `dt` [s]."""
    text, revolute, other, last = _importable_urdf(Path(urdf))
    spec = mujoco.MjSpec.from_string(text)
    spec.option.timestep = dt
    spec.option.gravity = np.asarray(hidden.gravity, dtype=float)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    for eq in list(spec.equalities):  # mimic couplings of the welded joints
        if eq.name1 in other or eq.name2 in other:
            spec.delete(eq)
    for name in other:  # grippers are held closed: their joints are welded
        spec.delete(spec.joint(name))
    for name in revolute:
        # the file's dry friction as a near-hard friction constraint: with MuJoCo's default
        # soft one (20 ms, impedance 0.9) a light wrist creeps through a 1 N·m friction
        joint = spec.joint(name)
        joint.solref_friction = [2 * dt, 1.0]
        joint.solimp_friction = [0.999, 0.999, 0.001, 0.5, 2.0]
    for name, ratio in hidden.mass_scale.items():
        body = spec.body(name)
        body.mass = body.mass * ratio
        body.fullinertia = np.asarray(body.fullinertia) * ratio
        body.inertia = np.asarray(body.inertia) * ratio
    for name, value in hidden.armature.items():
        spec.joint(name).armature = spec.joint(name).armature + value
    if hidden.payload is not None:
        mass, com = hidden.payload
        box = np.array([0.06, 0.06, 0.04])  # a small box, 6 x 6 x 4 cm
        body = spec.body(last).add_body(name="hidden_payload", pos=np.asarray(com, float))
        body.mass = mass
        body.explicitinertial = True
        body.ipos = [0.0, 0.0, 0.0]   # add_body copies pos into the inertial frame otherwise
        body.iquat = [1.0, 0.0, 0.0, 0.0]
        body.inertia = mass / 12.0 * (box[[1, 0, 0]] ** 2 + box[[2, 2, 1]] ** 2)
    for r in hidden.rotors:
        rotor = spec.worldbody.add_body(name=f"rotor_{r.joint}")
        rotor.mass, rotor.explicitinertial = 1e-3, True
        rotor.ipos = [0.0, 0.0, 0.0]
        rotor.inertia = [1e-7, 1e-7, 1e-7]
        rj = rotor.add_joint(name=f"rotor_{r.joint}", type=mujoco.mjtJoint.mjJNT_HINGE,
                             axis=[0, 0, 1])
        rj.armature = r.inertia
        tendon = spec.add_tendon(name=f"transmission_{r.joint}")
        tendon.wrap_joint(f"rotor_{r.joint}", 1.0)
        tendon.wrap_joint(r.joint, -1.0)
        tendon.stiffness = [r.stiffness, 0.0, 0.0]
        tendon.damping = [r.damping, 0.0, 0.0]
        tendon.springlength = [-r.half_play, r.half_play]
    model = spec.compile()
    qadr = np.array([model.joint(n).qposadr[0] for n in revolute])
    dadr = np.array([model.joint(n).dofadr[0] for n in revolute])
    rq = {r.joint: int(model.joint(f"rotor_{r.joint}").qposadr[0]) for r in hidden.rotors}
    rd = {r.joint: int(model.joint(f"rotor_{r.joint}").dofadr[0]) for r in hidden.rotors}
    return Arm(model, tuple(revolute), qadr, dadr, rq, rd, last)


def effective_inertia(arm: Arm, q: np.ndarray) -> np.ndarray:
    """Per arm joint, the inertia it moves with the other joints free, 1/(M^-1)_jj [kg·m²]."""
    d = mujoco.MjData(arm.model)
    d.qpos[arm.qadr] = q
    mujoco.mj_forward(arm.model, d)
    full = np.zeros((arm.model.nv, arm.model.nv))
    mujoco.mj_fullM(arm.model, d, full)
    sub = full[np.ix_(arm.dadr, arm.dadr)]
    return 1.0 / np.diag(np.linalg.inv(sub))


def gravity_and_inertia(arm: Arm, data: mujoco.MjData, q: np.ndarray, ddq: np.ndarray | None):
    """Nominal torques g(q) (+ M(q)·ddq when ddq is given) on the arm joints, with the arm at
    rest: what a gravity-compensating (feed-forward) controller computes."""
    data.qpos[arm.qadr] = q
    data.qvel[:] = 0.0
    data.qacc[:] = 0.0
    if ddq is not None:
        data.qacc[arm.dadr] = ddq
    mujoco.mj_inverse(arm.model, data)
    return data.qfrc_inverse[arm.dadr].copy()


def inverse_dynamics(arm: Arm, data: mujoco.MjData, q, dq, ddq) -> np.ndarray:
    """Joint torques M(q)·ddq + c(q, dq) + g(q) on the arm joints, plus the joint damping the
    file states (MuJoCo's inverse dynamics includes passive forces)."""
    data.qpos[arm.qadr], data.qvel[:], data.qacc[:] = q, 0.0, 0.0
    data.qvel[arm.dadr], data.qacc[arm.dadr] = dq, ddq
    mujoco.mj_inverse(arm.model, data)
    return data.qfrc_inverse[arm.dadr].copy()

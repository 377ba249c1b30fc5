"""Random cases for the first plant, the hardware proxy (`proxy`): one hidden effect with a
realistic magnitude at a location where it is observable, friction on every joint plus others,
or none."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import physics_bridge as pb
from physics_bridge.errors import InvalidArgument
from .arms import ARMS, arm_path
from .effects import EFFECT_NAMES
from .proxy import HiddenEffect, MultiSine, controller_gains, logged_joints, reference_torques, work_pose

NULL = "none"

# Joints (0-based, among the logged ones) where an effect is observable from joint torques and
# positions. A vertical first axis makes an encoder offset invisible to gravity, and the wrist
# joints carry so little load that a realistic offset moves gravity torques by < 0.02 N·m.
# Elasticity needs a joint with a large torque; backlash one whose torque changes sign and
# that carries enough inertia for the take-up of the play to show (the light wrists do not).
OBSERVABLE = {
    "encoder_offset": (1, 2, 3),
    "joint_elasticity": (1, 3),
    "backlash": (0, 2),
}
MASS_LINKS = (1, 2, 3, 4)   # child links of these logged joints get a mass error


def robot_path(name: str) -> str:
    """Model file of a benchmark arm (the repaired one for the xArm6)."""
    if name not in ARMS:
        raise InvalidArgument(f"unknown robot {name!r}; choose from {', '.join(ARMS)}")
    return arm_path(name)


@dataclass
class ProxyCase:
    """One benchmark case on the proxy: the arm, the kind (null, single or multi), the hidden
    effects, the seed and the excitation."""

    robot: str
    kind: str
    effects: tuple
    seed: int
    excitation: MultiSine


def draw_case(rng: np.random.Generator, robot: str, seed: int, kind: str,
              excitation: MultiSine, duration: float, effect: str | None = None) -> ProxyCase:
    """A case of `kind`: "null", "single" (one effect: `effect`, or drawn uniformly from the
    catalogue) or "multi" (friction on every joint plus one or two other effects)."""
    if kind == "null":
        return ProxyCase(robot, kind, (), seed, excitation)
    if kind == "single":
        while True:
            e = draw_effect(rng, effect or str(rng.choice(EFFECT_NAMES)), robot, excitation,
                            duration)
            if e is not None:
                return ProxyCase(robot, kind, (e,), seed, excitation)
            effect = None
    model = pb.load_robot_model(robot_path(robot))
    n = len(logged_joints(model))
    effects = [draw_effect(rng, "joint_friction", robot, excitation, duration, joint=j)
               for j in range(n)]
    others = [x for x in EFFECT_NAMES if x != "joint_friction"]
    taken: set = set()
    for name in rng.choice(others, size=int(rng.integers(1, 3)), replace=False):
        e = draw_effect(rng, str(name), robot, excitation, duration, avoid=taken)
        if e is not None:
            effects.append(e)
            taken.add(e.joint)
    return ProxyCase(robot, kind, tuple(effects), seed, excitation)


def draw_effect(rng: np.random.Generator, name: str, robot: str, excitation: MultiSine,
                duration: float, avoid=(), joint: int | None = None) -> HiddenEffect | None:
    """One hidden effect `name` with a realistic magnitude (at logged joint `joint` if given),
    or None when no observable location is left."""
    model = pb.load_robot_model(robot_path(robot))
    idx = logged_joints(model)
    names = [model.joint_names[i] for i in idx]

    def pick(pool) -> int | None:
        pool = [j for j in pool if j < len(names) and names[j] not in avoid]
        return int(rng.choice(pool)) if pool else None

    local = {"joint_friction", "armature", "torque_saturation", "backlash", "encoder_offset",
             "link_mass_error", "joint_elasticity"}
    pools = {"backlash": OBSERVABLE["backlash"], "encoder_offset": OBSERVABLE["encoder_offset"],
             "link_mass_error": MASS_LINKS, "joint_elasticity": OBSERVABLE["joint_elasticity"]}
    j = None
    if name in local:
        j = joint if joint is not None else pick(pools.get(name, range(len(idx))))
        if j is None:
            return None
    if name == "joint_friction":
        j = joint if joint is not None else pick(range(len(idx)))
        big = j < 4
        e = HiddenEffect(name, names[j], params={
            "coulomb": rng.uniform(0.8, 2.5) if big else rng.uniform(0.2, 0.6),
            "viscous": rng.uniform(0.3, 1.5) if big else rng.uniform(0.05, 0.3)})
    elif name == "armature":
        e = HiddenEffect(name, names[j], params={
            "inertia": rng.uniform(0.1, 0.3) if j < 4 else rng.uniform(0.03, 0.1)})
    elif name == "actuation_delay":
        e = HiddenEffect(name, params={"delay": float(rng.integers(2, 5)) * 1e-3})
    elif name == "torque_saturation":
        e = HiddenEffect(name, names[j], params={"fraction": rng.uniform(0.75, 0.9)})
    elif name == "backlash":
        nominal = pb.make_engine("mujoco", model, dt=1e-3, ground=False)
        kp = controller_gains(nominal, work_pose(model))[0][idx[j]]
        nominal.close()
        width = rng.uniform(0.004, 0.01)
        # a play taken up over a torque band narrower than kp·width would make the encoder
        # feedback loop unstable (a limit cycle the PD controller cannot damp)
        e = HiddenEffect(name, names[j], params={"width": width,
                                                 "band": kp * width * rng.uniform(1.0, 1.6)})
    elif name == "encoder_offset":
        e = HiddenEffect(name, names[j], params={
            "offset": float(rng.choice([-1, 1]) * rng.uniform(0.015, 0.04))})
    elif name == "payload_mass":
        e = HiddenEffect(name, params={"mass": rng.uniform(0.5, 2.0), "com": [
            rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(0.1, 0.2)]})
    elif name == "link_mass_error":
        e = HiddenEffect(name, names[j], link=model.joints[idx[j]].child, params={
            "ratio": float(1 + rng.choice([-1, 1]) * rng.uniform(0.15, 0.35))})
    elif name == "joint_elasticity":
        # the magnitude is a deflection at the trajectory's peak torque, 0.2-0.6 degrees
        # (harmonic drives), rather than a stiffness that a lightly loaded joint would hide
        nominal = pb.make_engine("mujoco", model, dt=1e-3, ground=False)
        peak = np.abs(reference_torques(nominal, excitation, idx, duration)[:, j]).max()
        nominal.close()
        e = HiddenEffect(name, names[j], params={
            "stiffness": peak / np.deg2rad(rng.uniform(0.2, 0.6))})
    else:  # base_tilt
        angle, axis = np.deg2rad(rng.uniform(1.0, 3.0)), rng.uniform(0, 2 * np.pi)
        e = HiddenEffect(name, params={"angle_x": angle * np.cos(axis),
                                       "angle_y": angle * np.sin(axis)})
    return e



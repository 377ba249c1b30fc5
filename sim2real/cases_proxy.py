"""Random cases for the first plant, the hardware proxy (`proxy`): one hidden effect with a
realistic magnitude at a location where it is observable, friction on every joint plus others,
or none."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import physics_bridge as pb
from physics_bridge.errors import InvalidArgument
from . import case_rules
from .arms import ARMS, arm_path
from .effects import EFFECT_NAMES
from .proxy import (HiddenEffect, MultiSine, controller_gains, logged_joints, reference_torques,
                    run_proxy, work_pose)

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
    redraws: int = 0          # draws refused by `case_rules` before this one
    detectability: float | None = None   # held-out gap / clean twin's, single effects


def draw_case(rng: np.random.Generator, robot: str, seed: int, kind: str,
              excitation: MultiSine, duration: float, effect: str | None = None,
              clean_command: np.ndarray | None = None) -> ProxyCase:
    """A case of `kind`: "null", "single" (one effect: `effect`, or drawn uniformly from the
    catalogue) or "multi" (friction on every joint plus one or two other effects)."""
    if kind == "null":
        return ProxyCase(robot, kind, (), seed, excitation)
    if kind == "single":
        while True:
            e = draw_effect(rng, effect or str(rng.choice(EFFECT_NAMES)), robot, excitation,
                            duration, clean_command=clean_command)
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
        e = draw_effect(rng, str(name), robot, excitation, duration, avoid=taken,
                        clean_command=clean_command)
        if e is not None:
            effects.append(e)
            taken.add(e.joint)
    return ProxyCase(robot, kind, tuple(effects), seed, excitation)


def draw_effect(rng: np.random.Generator, name: str, robot: str, excitation: MultiSine,
                duration: float, avoid=(), joint: int | None = None,
                clean_command: np.ndarray | None = None) -> HiddenEffect | None:
    """One hidden effect `name` with a realistic magnitude (at logged joint `joint` if given),
    or None when no observable location is left. `clean_command`: the clean twin's logged
    torques (samples, n_logged), where a saturation limit is drawn from."""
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
        # a drive saturates at its command's peaks: the limit clips a few per cent of the
        # clean twin's command (a fraction of the reference's peak without a twin)
        e = HiddenEffect(name, names[j], params=(
            {"limit": case_rules.saturation_limit(clean_command[:, j], rng)}
            if clean_command is not None else {"fraction": rng.uniform(0.75, 0.9)}))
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




def _residual(model, log, backend: str) -> np.ndarray:
    """Held-out residual of a proxy log against the nominal model (`case_rules`)."""
    idx = logged_joints(model)
    nominal = pb.make_engine(backend, model, dt=1e-3, ground=False)
    q0 = work_pose(model)

    def inverse(q, dq, ddq):
        full = [q0.copy(), np.zeros(len(q0)), np.zeros(len(q0))]
        for x, v in zip(full, (q, dq, ddq)):
            x[idx] = v
        return nominal.inverse_dynamics(*full)[idx] + model.damping[idx] * dq
    try:
        return case_rules.residual(log.time, log.q, log.tau, inverse, model.friction[idx])
    finally:
        nominal.close()


def run_case(rng: np.random.Generator, robot: str, seed: int, kind: str, excitation: MultiSine,
             duration: float, effect: str | None, backend: str = "mujoco"):
    """Draw a case and run it on the proxy: (case, log). The draw is checked by `case_rules`
    against its clean twin (the same seed and excitation without the effects) and drawn again
    while it breaks them: up to `case_rules.REDRAWS` times for one effect, then another
    effect. The returned case counts the redraws."""
    urdf = robot_path(robot)
    if kind == "null":
        case = draw_case(rng, robot, seed, kind, excitation, duration, effect)
        return case, run_proxy(urdf, [], duration=duration, seed=seed, backend=backend,
                               excitation=excitation)
    model = pb.load_robot_model(urdf)
    names = [model.joint_names[i] for i in logged_joints(model)]
    clean = run_proxy(urdf, [], duration=duration, seed=seed, backend=backend,
                      excitation=excitation)
    floor = case_rules.rms(_residual(model, clean, backend))

    def run(effects):
        return run_proxy(urdf, list(effects), duration=duration, seed=seed, backend=backend,
                         excitation=excitation)

    def own_signature_seen(e, full, effects) -> bool:
        without = _residual(model, run([x for x in effects if x is not e]), backend)
        return case_rules.detectability(case_rules.rms(full - without), floor) \
            >= case_rules.DETECTABLE_RATIO

    for attempt in range(4 * case_rules.REDRAWS):
        if kind == "single" and attempt and attempt % case_rules.REDRAWS == 0:
            effect = None        # this effect cannot be made fair on this arm: another one
        case = draw_case(rng, robot, seed, kind, excitation, duration, effect,
                         clean_command=clean.tau)
        effect = case.effects[0].name if kind == "single" else effect
        log = run(case.effects)
        ok = all(case_rules.clip_ok(log.tau[:, names.index(e.joint)], e.params["limit"])
                 for e in case.effects if e.name == "torque_saturation")
        ratio = None
        if ok and kind == "single":
            ratio = case_rules.detectability(case_rules.rms(_residual(model, log, backend)),
                                             floor)
            ok = ratio >= case_rules.DETECTABLE_RATIO
        elif ok:   # multi: each effect beside the frictions shows on its own
            full = _residual(model, log, backend)
            ok = all(own_signature_seen(e, full, case.effects) for e in case.effects
                     if e.name != "joint_friction")
        if ok:
            return ProxyCase(robot, kind, case.effects, seed, excitation, attempt, ratio), log
    raise case_rules.NoFairCase(f"seed {seed}: no fair {kind} case in {4 * case_rules.REDRAWS} "
                                "draws")

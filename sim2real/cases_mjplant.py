"""Random cases for the second plant (`mjplant`): nuisances, effects and their magnitudes.

Everything is drawn from ranges a robot team would meet, relative to the arm where physics
says so (a reflected rotor inertia is a fraction of the link inertia it drives; a saturation
limit a fraction of the torque the trajectory needs). Where an effect cannot show in joint
torques at all, the location is not drawn: an encoder offset on a joint whose gravity load
does not depend on it, a play on a joint whose torque never reverses. These rules use the
plant's own MuJoCo model, not the diagnosis.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

from physics_bridge.mujoco_messages import route_to_logging

from . import case_rules
from .mjplant import Planted, PlantSettings, PlantUnstable, run_plant
from .mjplant.model import effective_inertia, gravity_and_inertia, inverse_dynamics
from .mjplant.plant import BACKLASH_FORMS, EFFECTS, controller_gains, experiment

route_to_logging()  # the plant reports its divergence as PlantUnstable, on no stdout or file

RATED_PAYLOAD = {"panda": 3.0, "iiwa": 7.0, "xarm6": 5.0}   # [kg], the vendors' figures
MULTI_OTHERS = tuple(e for e in EFFECTS if e != "joint_friction")


@dataclass(frozen=True)
class PlantCase:
    """One benchmark case: the arm, the kind (null, single or multi), the planted effects, the
    experiment's nuisances and its seed."""

    robot: str
    kind: str
    planted: tuple
    settings: PlantSettings
    seed: int
    redraws: int = 0          # draws refused by `case_rules` before this one
    detectability: float | None = None   # held-out gap / clean twin's, single effects


def draw_settings(rng: np.random.Generator, duration: float) -> PlantSettings:
    """The nuisances of one log, from soft to stiff control and poor to rich excitation."""
    return PlantSettings(
        duration=duration,
        encoder_noise=float(rng.uniform(0.0, 5e-5)),
        decimals=4,                                         # 1e-4 rad in the CSV export
        velocity_cutoff=float(rng.uniform(15.0, 150.0)),
        torque_noise=float(rng.uniform(0.0, 0.05)) if rng.random() < 0.5 else 0.0,
        jitter=float(rng.uniform(0.0, 50e-6)),
        drop=float(rng.uniform(0.0, 0.01)),
        bandwidth=float(rng.uniform(1.5, 6.0)),
        damping_ratio=float(rng.uniform(0.6, 1.0)),
        feedforward=bool(rng.random() < 0.5),
        harmonics=int(rng.integers(2, 8)),
        band=float(rng.uniform(0.4, 1.2)),
        amplitude=float(rng.uniform(0.25, 0.5)),
    )


class _Arm:
    """What the drawing needs to know about the nominal plant along this case's reference."""

    def __init__(self, urdf, settings: PlantSettings, seed: int):
        self.urdf = urdf
        self.exp = exp = experiment(urdf, settings, seed)
        self.joints = exp.nominal.joints
        self.t, self.q, self.dq, self.ddq, self.tau = exp.along_reference(settings.duration)
        self.meff = effective_inertia(exp.nominal, exp.reference.start)
        self.kp = controller_gains(exp.nominal, exp.reference.start, settings.bandwidth,
                                   settings.damping_ratio)[0]
        self.peak = np.abs(self.tau).max(axis=0)
        data = mujoco.MjData(exp.nominal.model)
        g0 = np.array([gravity_and_inertia(exp.nominal, data, q, None) for q in self.q[::10]])
        sens = []
        for j in range(len(self.joints)):
            dq = np.zeros(len(self.joints))
            dq[j] = 1e-3
            g1 = np.array([gravity_and_inertia(exp.nominal, data, q + dq, None)
                           for q in self.q[::10]])
            sens.append(np.sqrt(np.mean(((g1 - g0) / 1e-3) ** 2)))
        self.gravity_sensitivity = np.array(sens)       # [N·m/rad], RMS over the joints
        self.reversals = np.array([np.sum(np.diff(np.sign(self.tau[:, j])) != 0)
                                   for j in range(len(self.joints))])

        self.clean_command = None   # the clean twin's logged command, once it has run

    def gaps(self, log: dict) -> np.ndarray:
        """Per joint held-out gap of a plant log against this nominal model (`case_rules`)."""
        return case_rules.rms(self.residual(log))

    def residual(self, log: dict) -> np.ndarray:
        """Held-out residual of a plant log against this nominal model (`case_rules`)."""
        # the nominal model's dry friction goes through the friction cone of `case_rules.gaps`
        # (MuJoCo's inverse dynamics would give the soft constraint's velocity-driven force)
        nominal = self.exp.nominal
        coulomb = nominal.model.dof_frictionloss[nominal.dadr].copy()
        frictionless = copy.copy(nominal.model)
        frictionless.dof_frictionloss[:] = 0.0
        data = mujoco.MjData(frictionless)
        rigid = dataclasses.replace(nominal, model=frictionless)
        return case_rules.residual(log["time"], log["q"], log["tau"],
                                   lambda q, dq, ddq: inverse_dynamics(rigid, data, q, dq, ddq),
                                   coulomb)

    def bodies(self):
        m = self.exp.nominal.model
        return [m.body(m.jnt_bodyid[m.joint(j).id]).name for j in self.joints]


def _friction(rng, arm: _Arm, j: int, strength: float = 1.0) -> Planted:
    scale = float(np.clip(np.sqrt(arm.exp.effort[j] / 87.0), 0.4, 1.0))
    return Planted("joint_friction", arm.joints[j], params={
        "phi1": strength * scale * float(rng.uniform(0.3, 1.5)),
        "phi2": float(rng.uniform(15.0, 70.0)),
        "phi3": float(rng.uniform(-0.03, 0.03)),
        "viscous": strength * scale * float(rng.uniform(0.05, 0.6))})


def _rotor(rng, arm: _Arm, j: int, contact_hz: tuple[float, float]) -> dict | None:
    """A motor rotor behind a play: light beside the link, but heavy enough that the position
    loop alone (while the play is open) stays below 80 Hz at a 1 kHz control rate; None where
    no such rotor exists (a light wrist under a stiff loop)."""
    loop_min = arm.kp[j] / (2 * np.pi * 80.0) ** 2
    inertia = float(max(rng.uniform(0.01, 0.03) * arm.meff[j], loop_min))
    if inertia > 0.05 * arm.meff[j]:
        return None
    k = (2 * np.pi * rng.uniform(*contact_hz)) ** 2 * inertia
    return {"rotor_inertia": inertia, "contact_stiffness": float(k),
            "contact_damping": float(2 * rng.uniform(0.3, 0.7) * np.sqrt(k * inertia))}


def settings_dt(arm: _Arm) -> float:
    """The plant's physics step [s]."""
    return float(arm.exp.nominal.model.opt.timestep)


def draw_effect(rng, name: str, arm: _Arm, robot: str, avoid=()) -> Planted | None:
    """One effect of kind `name` at an observable location not in `avoid` (None if none)."""
    n = len(arm.joints)
    free = [j for j in range(n) if arm.joints[j] not in avoid]

    def pick(pool):
        pool = [j for j in pool if j in free]
        return int(rng.choice(pool)) if pool else None

    if name == "joint_friction":
        j = pick(range(n))
        return None if j is None else _friction(rng, arm, j)
    if name == "armature":
        # a geared motor's reflected rotor inertia: a fraction of the link inertia it drives,
        # but never less than a small motor's behind a 1:100 gear (the xArm6's wrist links
        # weigh 1e-4 kg·m² about their axes; their motors do not)
        j = pick(range(n))
        return None if j is None else Planted(name, arm.joints[j], params={
            "inertia": float(max(rng.uniform(0.15, 0.6) * arm.meff[j],
                                 rng.uniform(0.003, 0.015)))})
    if name == "actuation_delay":
        return Planted(name, params={"delay": float(rng.uniform(1.5e-3, 6e-3))})
    if name == "torque_saturation":
        # a drive saturates at its command's peaks: the limit clips a few per cent of the clean
        # twin's command (the reference's rigid-body peak before the twin has run)
        j = pick([j for j in range(n) if arm.peak[j] > 1.0])
        if j is None:
            return None
        limit = (case_rules.saturation_limit(arm.clean_command[:, j], rng)
                 if arm.clean_command is not None else float(rng.uniform(0.65, 0.9) * arm.peak[j]))
        return Planted(name, arm.joints[j], params={"limit": limit})
    if name == "backlash":
        form = str(rng.choice(BACKLASH_FORMS))
        pool = range(n) if form == "measurement" else [j for j in range(n)
                                                        if arm.reversals[j] >= 4]
        j = pick(pool)
        if j is None:
            return None
        params = {"width": float(rng.uniform(0.004, 0.015)), "form": form}
        if form != "measurement":
            rotor = _rotor(rng, arm, j, (100.0, 200.0) if form == "rotor_gap" else (25.0, 50.0))
            if rotor is None:
                return None
            params.update(rotor)
        return Planted(name, arm.joints[j], params=params)
    if name == "encoder_offset":
        # observable where a 0.02 rad error moves the gravity torques by 0.05 N·m or more
        j = pick([j for j in range(n) if 0.02 * arm.gravity_sensitivity[j] >= 0.05])
        return None if j is None else Planted(name, arm.joints[j], params={
            "offset": float(rng.choice([-1, 1]) * rng.uniform(0.01, 0.04))})
    if name == "payload_mass":
        return Planted(name, params={
            "mass": float(rng.uniform(0.1, 0.5) * RATED_PAYLOAD[robot]),
            "com": [float(rng.uniform(-0.03, 0.03)), float(rng.uniform(-0.03, 0.03)),
                    float(rng.uniform(0.03, 0.15))]})
    if name == "link_mass_error":
        # the links whose weight the joints carry: children of the 2nd to 5th joints
        j = pick(range(1, min(5, n)))
        return None if j is None else Planted(name, arm.joints[j], arm.bodies()[j], params={
            "ratio": float(1 + rng.choice([-1, 1]) * rng.uniform(0.15, 0.35))})
    if name == "joint_elasticity":
        # the deflection at the trajectory's peak torque, 0.15-0.5 degrees (harmonic drives);
        # the rotor must be heavy enough for the spring at the plant's time step, and light
        # beside the link, or the case would carry a large armature as well
        dt = settings_dt(arm)
        stiffness = arm.peak / np.deg2rad(rng.uniform(0.15, 0.5))
        rotor = np.maximum(rng.uniform(0.005, 0.02) * arm.meff, 16 * stiffness * dt * dt)
        j = pick([j for j in range(n) if arm.peak[j] > 0.5 and rotor[j] <= 0.05 * arm.meff[j]])
        if j is None:
            return None
        return Planted(name, arm.joints[j], params={
            "stiffness": float(stiffness[j]),
            "damping": float(stiffness[j] * rng.uniform(0.5e-3, 4e-3)),
            "rotor_inertia": float(rotor[j])})
    if name == "base_tilt":
        angle, axis = np.deg2rad(rng.uniform(1.0, 3.0)), rng.uniform(0, 2 * np.pi)
        return Planted(name, params={"angle_x": float(angle * np.cos(axis)),
                                     "angle_y": float(angle * np.sin(axis))})
    raise ValueError(f"unknown effect {name!r}")


def draw_case(rng: np.random.Generator, robot: str, urdf, seed: int, kind: str,
              duration: float, effect: str | None = None, arm: _Arm | None = None,
              settings: PlantSettings | None = None) -> PlantCase:
    """A case of `kind`: "null", "single" (one effect: `effect`, or drawn uniformly from the
    catalogue) or "multi" (friction on every joint plus one or two other effects). Given
    `arm` and `settings`, only the effects are drawn (a redraw of the same experiment)."""
    settings = settings or draw_settings(rng, duration)
    if kind == "null":
        return PlantCase(robot, kind, (), settings, seed)
    arm = arm or _Arm(urdf, settings, seed)
    if kind == "single":
        while True:
            planted = draw_effect(rng, effect or str(rng.choice(EFFECTS)), arm, robot)
            if planted is not None:
                return PlantCase(robot, kind, (planted,), settings, seed)
            effect = None  # not observable on this arm and trajectory: another effect
    planted = [_friction(rng, arm, j) for j in range(len(arm.joints))]
    others = rng.choice(MULTI_OTHERS, size=int(rng.integers(1, 3)), replace=False)
    taken: set = set()
    for name in others:
        effect = draw_effect(rng, str(name), arm, robot, avoid=taken)
        if effect is not None:
            planted.append(effect)
            if effect.joint:
                taken.add(effect.joint)
    return PlantCase(robot, kind, tuple(planted), settings, seed)


def _fair(case: PlantCase, log: dict, arm: _Arm, floor: np.ndarray) -> tuple[bool, float]:
    """Does the case's log pass `case_rules` (saturations bounded; a single effect detectable)?"""
    joints = list(arm.joints)
    for p in case.planted:
        if p.name == "torque_saturation" and not case_rules.clip_ok(
                log["tau"][:, joints.index(p.joint)], p.params["limit"]):
            return False, 0.0
    if case.kind == "single":
        ratio = case_rules.detectability(arm.gaps(log), floor)
        return ratio >= case_rules.DETECTABLE_RATIO, ratio
    full = arm.residual(log)
    for p in case.planted:
        if p.name == "joint_friction":
            continue
        without = run_plant(arm.urdf, [x for x in case.planted if x is not p], case.settings,
                            seed=case.seed)
        own = case_rules.rms(full - arm.residual(without))
        if case_rules.detectability(own, floor) < case_rules.DETECTABLE_RATIO:
            return False, 0.0
    return True, 0.0


def run_case(rng: np.random.Generator, robot: str, urdf, seed: int, kind: str, duration: float,
             effect: str | None, out) -> PlantCase:
    """Draw a case, run it on the plant and write its log to `out`. The draw is checked by
    `case_rules` against its clean twin (the same seed and nuisances without the effects) and
    drawn again while it breaks them: up to `case_rules.REDRAWS` times for one effect, then
    another effect; an unstable plant is drawn again too. The returned case counts them."""
    settings = draw_settings(rng, duration)
    if kind == "null":
        run_plant(urdf, (), settings, seed=seed, out=out)
        return PlantCase(robot, kind, (), settings, seed)
    arm = _Arm(urdf, settings, seed)
    clean = run_plant(urdf, (), settings, seed=seed)
    arm.clean_command = clean["tau"]
    floor = arm.gaps(clean)
    redraws = 0
    for attempt in range(4 * case_rules.REDRAWS):
        if kind == "single" and attempt and attempt % case_rules.REDRAWS == 0:
            effect = None        # this effect cannot be made fair on this arm: another one
        case = draw_case(rng, robot, urdf, seed, kind, duration, effect, arm=arm,
                         settings=settings)
        effect = case.planted[0].name if kind == "single" else effect
        try:
            log = run_plant(urdf, case.planted, settings, seed=seed, out=out)
            ok, ratio = _fair(case, log, arm, floor)
        except PlantUnstable:
            ok = False
        if ok:
            return PlantCase(robot, kind, case.planted, settings, seed, redraws,
                             ratio if kind == "single" else None)
        redraws += 1
    raise case_rules.NoFairCase(f"seed {seed}: no fair {kind} case in {4 * case_rules.REDRAWS} "
                                "draws")

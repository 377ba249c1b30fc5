"""The cross-engine agreement battery: the same robot, the same inputs, both engines compared,
and the explanation of a disagreement by the features the engines really differ on.

Each check returns plain numbers so that the `check` command, the tests and the benchmarks read
the same measurements. `explain` re-runs the trajectory checks with one feature switched off at
a time (`neutralise`), for the features the model uses and that one engine's capabilities list
as emulated or unsupported, and says which brings the gap under its target.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from .engine import BasePhysicsEngine, Feature, Support
from .gains import BANDWIDTH, Gains, stable_gains
from .model import RobotModel
from .neutralise import NEUTRALISABLE, SWITCHED_OFF, neutralised, uses
from .objects import Box

# The targets the agreement battery is held to, by `physics-bridge check` and by the tests.
TARGETS = {
    "gravity_rel": 1e-6, "mass_matrix_rel": 1e-6, "inverse_dynamics_rel": 1e-6,
    "pd_rms_rad": 1e-3, "pd_max_rad": 5e-3, "fall_rms_rad": 1e-2,
}
BOX_FORCE_RTOL = 0.01  # the resting box's normal force against m·g
TRAJECTORY_CHECKS = ("pd_rms_rad", "pd_max_rad", "fall_rms_rad")
# The battery's step is 1 ms; where the PD law cannot run at the target bandwidth at that step
# (`gains`), the step is halved, at most this many times, and the report says so.
MAX_HALVINGS = 4
LIMIT_STRIKE = 1e-3  # [rad or m] from a limit at which a falling gripper joint has struck it


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    """||a - b|| / ||a||, guarded for tiny references."""
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(a), 1e-12))


def sample_configurations(engine: BasePhysicsEngine, n: int, seed: int = 0) -> np.ndarray:
    """n joint configurations drawn uniformly inside the joint limits (±π where unlimited),
    kept 5% away from the limits."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(engine.model.lower), engine.model.lower, -np.pi)
    hi = np.where(np.isfinite(engine.model.upper), engine.model.upper, np.pi)
    margin = 0.05 * (hi - lo)
    return rng.uniform(lo + margin, hi - margin, size=(n, engine.n_joints))


@dataclass
class DynamicsAgreement:
    """Worst relative difference over the sampled configurations."""

    gravity: float
    mass_matrix: float
    inverse_dynamics: float
    jacobian: float
    n_configs: int


def compare_dynamics(a: BasePhysicsEngine, b: BasePhysicsEngine, n_configs: int = 20,
                     seed: int = 0, link: str | None = None) -> DynamicsAgreement:
    rng = np.random.default_rng(seed + 1)
    link = link or a.link_names[-1]
    worst = dict(g=0.0, m=0.0, id=0.0, j=0.0)
    for q in sample_configurations(a, n_configs, seed):
        dq, ddq = rng.normal(0, 1, a.n_joints), rng.normal(0, 1, a.n_joints)
        worst["g"] = max(worst["g"], _relative(a.gravity_torques(q), b.gravity_torques(q)))
        worst["m"] = max(worst["m"], _relative(a.mass_matrix(q), b.mass_matrix(q)))
        worst["id"] = max(worst["id"], _relative(a.inverse_dynamics(q, dq, ddq),
                                                 b.inverse_dynamics(q, dq, ddq)))
        worst["j"] = max(worst["j"], _relative(a.jacobian(link, q), b.jacobian(link, q)))
    return DynamicsAgreement(worst["g"], worst["m"], worst["id"], worst["j"], n_configs)


def multisine(home: np.ndarray, lower: np.ndarray, upper: np.ndarray, t: np.ndarray,
              amplitude: float = 0.25, seed: int = 0):
    """A smooth multi-sine joint trajectory around `home`: (q, dq), each (len(t), n). Three
    incommensurate frequencies per joint (0.2-1.2 Hz), amplitude clipped to stay in limits."""
    rng = np.random.default_rng(seed)
    n = home.size
    freqs = rng.uniform(0.2, 1.2, size=(3, n))
    phases = rng.uniform(0, 2 * np.pi, size=(3, n))
    lo = np.where(np.isfinite(lower), lower, home - 1.0)
    hi = np.where(np.isfinite(upper), upper, home + 1.0)
    room = np.minimum(home - lo, hi - home) * 0.8
    amp = np.minimum(amplitude, room) / 3.0
    w = 2 * np.pi * freqs
    arg = w[None] * t[:, None, None] + phases[None]
    # start at rest at home: subtract the initial offset and velocity by a smooth ramp
    q = home + amp * (np.sin(arg) - np.sin(phases)[None]).sum(axis=1)
    dq = amp * (w[None] * np.cos(arg)).sum(axis=1)
    ramp = np.clip(t / 0.5, 0, 1)[:, None]
    ramp = ramp * ramp * (3 - 2 * ramp)
    return home + ramp * (q - home), ramp * dq


@dataclass
class TrajectoryAgreement:
    rms: float
    max: float
    per_joint_rms: np.ndarray = field(repr=False)
    held: tuple = ()      # joints held by PD during a fall (see zero_torque_fall)


def _compare_trajectories(qa: np.ndarray, qb: np.ndarray) -> TrajectoryAgreement:
    d = qa - qb
    return TrajectoryAgreement(float(np.sqrt(np.mean(d ** 2))), float(np.abs(d).max()),
                               np.sqrt(np.mean(d ** 2, axis=0)))


def critically_damped_gains(engine: BasePhysicsEngine, bandwidth: float = BANDWIDTH):
    """Per-joint (kp, kd) from the diagonal of M at home, critically damped at `bandwidth`
    [rad/s] or slower where the PD step at the engine's dt would not be stable (`gains`)."""
    g = stable_gains(engine, engine.model.home, engine.dt, bandwidth)
    return g.kp, g.kd


def battery_gains(engine: BasePhysicsEngine, home, dt: float) -> tuple[Gains, float]:
    """Gains at `dt`, or at the largest dt / 2^k (k <= MAX_HALVINGS) at which the target
    bandwidth is stable; returns the gains and that step."""
    for k in range(MAX_HALVINGS + 1):
        step = dt / 2 ** k
        gains = stable_gains(engine, home, step)
        if not gains.limited:
            return gains, step
    return gains, step


def pd_tracking(engines, duration: float = 5.0, bandwidth: float = BANDWIDTH,
                seed: int = 0, gains: Gains | None = None) -> tuple[TrajectoryAgreement, dict]:
    """Track the same multi-sine with gravity-compensated PD in every engine; all engines must
    share dt. Returns the agreement between the first two and each engine's trajectory."""
    first = engines[0]
    kp, kd = (gains.kp, gains.kd) if gains is not None else \
        critically_damped_gains(first, bandwidth)
    n_steps = int(round(duration / first.dt))
    t = np.arange(n_steps) * first.dt
    q_ref, dq_ref = multisine(first.model.home, first.model.lower, first.model.upper, t, seed=seed)
    out = {}
    for eng in engines:
        eng.reset()
        q = np.empty((n_steps, eng.n_joints))
        for k in range(n_steps):
            eng.apply_pd_control(q_ref[k], dq_ref[k], kp=kp, kd=kd, gravity_compensation=True)
            q[k] = eng.step().q
        out[eng.backend] = q
    qa, qb = out[engines[0].backend], out[engines[1].backend]
    return _compare_trajectories(qa, qb), out


def zero_torque_fall(engines, duration: float = 0.25, offset: float = 0.3,
                     seed: int = 0, gripper: Sequence[str] = ()) -> TrajectoryAgreement:
    """Release the robot from a non-singular pose near home with zero torque and compare.

    The fall compares free motion, not impact models: a `gripper` joint that strikes its stop
    during the fall in either engine (a light jaw swinging under gravity, as the SO-100's
    does) is held at its start by PD instead, in both engines, and `held` says so."""
    rng = np.random.default_rng(seed)
    first = engines[0]
    q0 = first.model.home + rng.uniform(-offset, offset, first.n_joints)
    lower, upper = first.model.lower, first.model.upper
    # 0.05 inside each limit, or a tenth of the travel on short joints (a 4 cm finger)
    margin = np.minimum(0.05, 0.1 * np.where(np.isfinite(upper - lower), upper - lower, 1.0))
    q0 = np.clip(q0, lower + margin, upper - margin)
    n_steps = int(round(duration / first.dt))

    def fall(held: np.ndarray) -> list[np.ndarray]:
        out = []
        if held.any():
            gains = stable_gains(first, q0, first.dt)
            kp, kd = np.where(held, gains.kp, 0.0), np.where(held, gains.kd, 0.0)
        for eng in engines[:2]:
            eng.reset(q0)
            if held.any():
                eng.apply_pd_control(q0, kp=kp, kd=kd)
            else:
                eng.apply_torque(np.zeros(eng.n_joints))
            out.append(np.array([eng.step().q for _ in range(n_steps)]))
        return out

    candidates = np.isin(first.joint_names, list(gripper))
    out = fall(np.zeros(first.n_joints, dtype=bool))
    struck = candidates & np.any([(q <= lower + LIMIT_STRIKE) | (q >= upper - LIMIT_STRIKE)
                                  for q in out], axis=(0, 1))
    if struck.any():
        out = fall(candidates)
    result = _compare_trajectories(*out)
    result.held = tuple(np.asarray(first.joint_names)[candidates].tolist()) if struck.any() \
        else ()
    return result


def resting_box_force(backend: str, mass: float = 2.0, dt: float = 0.001,
                      settle: float = 1.0) -> tuple[float, np.ndarray]:
    """Summed normal force [N] of a box resting on the ground, and the mean normal from the
    ground to the box. The scene holds a one-link stand-in robot far away from the box."""
    from . import make_engine
    from .robots import bundled_robot

    robot = bundled_robot("iiwa")
    box = Box("box", size=(0.1, 0.1, 0.1), mass=mass, position=(1.5, 0.0, 0.05))
    with make_engine(backend, robot.path, objects=[box], dt=dt, home=robot.home) as eng:
        kp, kd = critically_damped_gains(eng)
        eng.apply_pd_control(eng.model.home, kp=kp, kd=kd, gravity_compensation=True)
        eng.step(int(settle / dt))
        contacts = [c for c in eng.contact_forces("box") if c.body_b == "ground"]
        total = sum(c.normal_force for c in contacts)
        # the contact normals point from the box to the ground; flip for the ground's push
        normal = -np.mean([c.normal for c in contacts], axis=0) if contacts else np.zeros(3)
    return float(total), normal


def link_inertial_table(engines) -> list[dict]:
    """Per-link mass, COM and inertia as each engine simulates them, with the differences."""
    rows = []
    first = engines[0]
    for link in first.link_names:
        # a fixed base is not simulated (PyBullet gives it zero mass); nothing to compare
        row = {"link": link, "fixed_base": first.fixed_base and link == first.model.root_link}
        values = [eng.link_inertial(link) for eng in engines]
        for eng, inertial in zip(engines, values):
            row[eng.backend] = {"mass": inertial.mass, "com": list(inertial.com),
                                "inertia": inertial.matrix.tolist()}
        (m0, c0, i0), (m1, c1, i1) = [(v.mass, np.asarray(v.com), v.matrix) for v in values[:2]]
        if row["fixed_base"]:
            m1, c1, i1 = m0, c0, i0
        row["mass_diff"] = abs(m0 - m1)
        row["com_diff"] = float(np.abs(c0 - c1).max())
        row["inertia_diff"] = float(np.abs(i0 - i1).max())
        rows.append(row)
    return rows


# ----- explanations -------------------------------------------------------------------------

def run_trajectory_checks(engines, gains: Gains, duration: float = 5.0,
                          checks: Sequence[str] = TRAJECTORY_CHECKS,
                          gripper: Sequence[str] = ()):
    """PD tracking and zero-torque fall on two engines: (gaps by check, PD trajectories,
    divergence message or None). A run that diverges in either engine counts as an infinite
    gap: the engines disagree on whether the motion is stable."""
    from .errors import SimulationDiverged

    out, traces, diverged = {}, {}, None
    try:
        if {"pd_rms_rad", "pd_max_rad"} & set(checks):
            pd, traces = pd_tracking(engines, duration=duration, gains=gains)
            out.update(pd_rms_rad=pd.rms, pd_max_rad=pd.max, pd_per_joint=pd.per_joint_rms)
        if "fall_rms_rad" in checks:
            fall = zero_torque_fall(engines, gripper=gripper)
            out.update(fall_rms_rad=fall.rms, fall_held=fall.held)
    except SimulationDiverged as exc:
        diverged = str(exc)
        for k in checks:
            out.setdefault(k, float("inf"))
    return out, traces, diverged


def trajectory_gaps(model: RobotModel, backends: Sequence[str], dt: float, gains: Gains,
                    duration: float = 5.0, checks: Sequence[str] = TRAJECTORY_CHECKS,
                    gripper: Sequence[str] = (), redesign: bool = False) -> dict[str, float]:
    """The trajectory checks of `model` in two backends, loaded for the purpose; with
    `redesign`, the gains are derived again for this model at the bandwidth of `gains`."""
    from . import make_engine

    engines = [make_engine(b, model, dt=dt, ground=False) for b in backends[:2]]
    try:
        if redesign:
            gains = stable_gains(engines[0], model.home, dt, gains.omega)
        out, _, _ = run_trajectory_checks(engines, gains, duration, checks, gripper)
    finally:
        for eng in engines:
            eng.close()
    return {k: v for k, v in out.items() if k in checks}


@dataclass(frozen=True)
class Explanation:
    """The gaps of the failing checks before and after switching `feature` off in both
    engines; `support` is each backend's capability for it, `notes` how each handles it."""

    feature: Feature
    support: Mapping[str, Support]
    notes: Mapping[str, str]
    before: Mapping[str, float]
    after: Mapping[str, float]
    # what the model has of the feature, e.g. "armature 0.1 on joint2 and joint3"
    detail: str = ""

    @property
    def explains(self) -> bool:
        """Every failing check meets its target with the feature off."""
        return all(v <= TARGETS[k] for k, v in self.after.items())

    def describe(self) -> str:
        """e.g. 'armature 0.1 on joint2 not representable in pybullet: pd_rms_rad 2.4e-02 ->
        3.1e-05 with armature 0 in MuJoCo'."""
        how = " and ".join(f"{'not representable' if s is Support.UNSUPPORTED else s.value} "
                           f"in {b}" for b, s in self.support.items() if s is not Support.NATIVE)
        gaps = "; ".join(f"{k} {self.before[k]:.1e} -> {self.after[k]:.1e}" for k in self.before)
        what = self.detail or self.feature.value.replace("_", " ")
        return f"{what} {how}: {gaps} with {SWITCHED_OFF[self.feature]}"

    def to_dict(self) -> dict:
        return {"feature": self.feature.value, "support": {b: s.value for b, s in
                                                           self.support.items()},
                "notes": dict(self.notes), "before": dict(self.before),
                "after": dict(self.after), "explains": self.explains, "detail": self.detail,
                "text": self.describe()}


# the JointSpec field of each per-joint feature
_PER_JOINT = {Feature.ARMATURE: "armature", Feature.JOINT_DAMPING: "damping",
              Feature.JOINT_FRICTION: "friction"}


def feature_detail(model: RobotModel, feature: Feature) -> str:
    """The joints that carry `feature` and their values, for a report ("armature 5 on
    finger_joint1 and finger_joint2"); '' for a feature without per-joint values."""
    if feature not in _PER_JOINT:
        return ""
    attr = _PER_JOINT[feature]
    values: dict[float, list[str]] = {}
    for joint in model.joints:
        value = getattr(joint, attr)
        if value > 0:
            values.setdefault(float(value), []).append(joint.name)
    parts = []
    for value, names in values.items():
        shown = names if len(names) <= 3 else names[:2] + [f"{len(names) - 2} more"]
        listed = ", ".join(shown[:-1]) + " and " + shown[-1] if len(shown) > 1 else shown[0]
        parts.append(f"{value:g} on {listed}")
    return f"{attr} " + "; ".join(parts)


def candidate_features(model: RobotModel, backends: Sequence[str]) -> list[Feature]:
    """Features the model uses that some backend emulates or lacks: the only reasons a gap
    between the engines may be put down to."""
    from .backends import engine_class

    caps = [engine_class(b).CAPABILITIES for b in backends[:2]]
    return [f for f in NEUTRALISABLE if uses(model, f)
            and any(c[f] is not Support.NATIVE for c in caps)]


def explain(model: RobotModel, backends: Sequence[str], failing: Mapping[str, float],
            dt: float, gains: Gains, duration: float = 5.0,
            features: Sequence[Feature] | None = None,
            gripper: Sequence[str] = ()) -> list[Explanation]:
    """Re-run the failing trajectory checks with one feature switched off at a time (the
    candidate features by default); one Explanation per feature, best first. Checks other
    than the trajectory ones (rigid-body dynamics) are never explained this way."""
    from .backends import engine_class

    failing = {k: float(v) for k, v in failing.items() if k in TRAJECTORY_CHECKS}
    if not failing:
        return []
    classes = {b: engine_class(b) for b in backends[:2]}
    out = []
    for feature in (candidate_features(model, backends) if features is None else features):
        feature = Feature(feature)
        # Without armature the robot is a lighter one, and gains designed for the heavier one
        # can be past its stability bound (the kitchen Franka's 0.09 kg fingers under gains for
        # 5 kg of armature: 9e-4 rad instead of 7e-17): the PD law is designed again for the
        # robot that is simulated, as it was for the original. Other features leave M alone.
        after = trajectory_gaps(neutralised(model, feature), backends, dt, gains, duration,
                                tuple(failing), gripper,
                                redesign=feature is Feature.ARMATURE)
        out.append(Explanation(
            feature, {b: c.CAPABILITIES[feature] for b, c in classes.items()},
            {b: c.CAPABILITIES.notes.get(feature, "") for b, c in classes.items()},
            failing, after, feature_detail(model, feature)))
    # explaining ones first, then by how much of the worst gap they remove
    return sorted(out, key=lambda e: (not e.explains,
                                      max(e.after[k] / TARGETS[k] for k in e.after)))

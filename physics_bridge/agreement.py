"""The cross-engine agreement battery: the same robot, the same inputs, both engines compared.

Each check returns plain numbers so that the `check` command, the tests and the benchmarks read
the same measurements.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .engine import BasePhysicsEngine
from .objects import Box

# The targets the agreement battery is held to, by `physics-bridge check` and by the tests.
TARGETS = {
    "gravity_rel": 1e-6, "mass_matrix_rel": 1e-6, "inverse_dynamics_rel": 1e-6,
    "pd_rms_rad": 1e-3, "pd_max_rad": 5e-3, "fall_rms_rad": 1e-2,
}
BOX_FORCE_RTOL = 0.01  # the resting box's normal force against m·g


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


def _compare_trajectories(qa: np.ndarray, qb: np.ndarray) -> TrajectoryAgreement:
    d = qa - qb
    return TrajectoryAgreement(float(np.sqrt(np.mean(d ** 2))), float(np.abs(d).max()),
                               np.sqrt(np.mean(d ** 2, axis=0)))


def critically_damped_gains(engine: BasePhysicsEngine, bandwidth: float = 40.0):
    """Per-joint (kp, kd) giving each joint, on its own, a critically damped response at
    `bandwidth` [rad/s], from the diagonal of M at home. Fixed gains for every joint would make
    light distal joints stiff enough for the explicit PD update to go unstable at dt = 1 ms."""
    inertia = np.diag(engine.mass_matrix(engine.model.home)) + engine.model.armature
    return inertia * bandwidth ** 2, 2.0 * inertia * bandwidth


def pd_tracking(engines, duration: float = 5.0, bandwidth: float = 40.0,
                seed: int = 0) -> tuple[TrajectoryAgreement, dict]:
    """Track the same multi-sine with gravity-compensated PD in every engine; all engines must
    share dt. Returns the agreement between the first two and each engine's trajectory."""
    first = engines[0]
    kp, kd = critically_damped_gains(first, bandwidth)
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
                     seed: int = 0) -> TrajectoryAgreement:
    """Release the robot from a non-singular pose near home with zero torque and compare."""
    rng = np.random.default_rng(seed)
    first = engines[0]
    q0 = first.model.home + rng.uniform(-offset, offset, first.n_joints)
    lower, upper = first.model.lower, first.model.upper
    # 0.05 inside each limit, or a tenth of the travel on short joints (a 4 cm finger)
    margin = np.minimum(0.05, 0.1 * np.where(np.isfinite(upper - lower), upper - lower, 1.0))
    q0 = np.clip(q0, lower + margin, upper - margin)
    n_steps = int(round(duration / first.dt))
    out = []
    for eng in engines[:2]:
        eng.reset(q0)
        eng.apply_torque(np.zeros(eng.n_joints))
        out.append(np.array([eng.step().q for _ in range(n_steps)]))
    return _compare_trajectories(*out)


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

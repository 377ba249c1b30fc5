"""A hardware proxy: a simulated "real" arm that carries hidden effects the nominal model lacks.

It is deliberately written apart from the diagnosis code (`effects/`): the effects here are
implemented the way the physical world would add them (modified bodies in the URDF, native
joint friction and armature, actuator delay lines and torque limits, sensor models on the
encoders), not through the regressors the diagnosis fits. The arm is driven by a PD plus
gravity-compensation controller computed from the NOMINAL model, tracking a multi-sine
excitation; encoders have noise and quantisation, velocities are filtered with lag, torques
are noisy and time stamps jitter. The output is the CSV log format of `log_io`.
"""

from __future__ import annotations

import dataclasses
import logging
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physics_bridge import load_robot_model, make_engine
from physics_bridge.errors import InvalidArgument
from physics_bridge.model import RobotModel
from physics_bridge.model.urdf import write_inertial
from .log_io import TrajectoryLog, write_log

log = logging.getLogger(__name__)

# Typical working poses: the upright zero pose of an arm hides gravity-driven effects.
WORK_POSES = {
    "panda": [0.0, -0.4, 0.0, -2.0, 0.0, 1.8, 0.8],
    "lbr_iiwa": [0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0],
}


@dataclass(frozen=True)
class HiddenEffect:
    """One effect the proxy adds. `name` is a catalogue name; `joint` or `link` locate it.

    params per effect (SI units):
      joint_friction: coulomb [N·m], viscous [N·m·s/rad]
      armature: inertia [kg·m²]
      actuation_delay: delay [s] (all joints)
      torque_saturation: limit [N·m], or fraction (of the reference trajectory's peak |torque|
                         on the joint)
      backlash: width [rad], band [N·m] (torque over which the play is taken up)
      encoder_offset: offset [rad]
      payload_mass: mass [kg], com (3,) [m] in the frame of the last arm link
      link_mass_error: ratio (true mass / nominal mass)
      joint_elasticity: stiffness [N·m/rad]
      base_tilt: angle_x, angle_y [rad] (rotation of the mounting about the world axes)
    """

    name: str
    joint: str | None = None
    link: str | None = None
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class SensorNoise:
    """Measurement imperfections. encoder in [rad] (std), resolution [rad/count], velocity
    filter cut-off [Hz], torque noise std [N·m], time-stamp jitter std [s], dropped-sample
    fraction."""

    encoder: float = 2e-5
    resolution: float = 2 * np.pi / 2 ** 19
    velocity_cutoff: float = 40.0
    torque: float = 0.03
    jitter: float = 2e-5
    drop: float = 0.01


def logged_joints(model: RobotModel) -> list[int]:
    """Indices of the joints a log records: the revolute arm joints (grippers are held)."""
    return [i for i, j in enumerate(model.joints) if j.type in ("revolute", "continuous")]


def work_pose(model: RobotModel) -> np.ndarray:
    """A bent working pose for the robot (known arms) or the middle of the joint ranges."""
    idx = logged_joints(model)
    q0 = np.zeros(len(model.joints))
    for key, pose in WORK_POSES.items():
        if key in model.name.lower() and len(pose) == len(idx):
            q0[idx] = pose
            break
    else:
        lo, hi = np.nan_to_num(model.lower, neginf=-1.0), np.nan_to_num(model.upper, posinf=1.0)
        q0[idx] = 0.5 * (lo + hi)[idx]
    return np.clip(q0, model.lower, model.upper)


@dataclass(frozen=True)
class MultiSine:
    """q_ref(t) = q0 + env(t) * sum_k a_k sin(2π f_k t + φ_k), per logged joint; env ramps up
    over `ramp` [s] so that the arm starts at rest."""

    q0: np.ndarray
    amp: np.ndarray        # (n_logged, K) [rad]
    freq: np.ndarray       # (n_logged, K) [Hz]
    phase: np.ndarray      # (n_logged, K) [rad]
    ramp: float = 1.0

    @classmethod
    def random(cls, model: RobotModel, rng: np.random.Generator, components: int = 4,
               amplitude: float = 0.45) -> MultiSine:
        idx = logged_joints(model)
        q0 = work_pose(model)[idx]
        n = len(idx)
        freq = rng.uniform(0.12, 0.75, size=(n, components))
        amp = rng.dirichlet(np.ones(components), size=n) * amplitude
        amp *= rng.uniform(0.7, 1.0, size=(n, 1))
        phase = rng.uniform(0, 2 * np.pi, size=(n, components))
        lo, hi = model.lower[idx], model.upper[idx]
        room = np.minimum(q0 - lo, hi - q0) - 0.1
        scale = np.clip(room / np.maximum(amp.sum(axis=1), 1e-9), 0.2, 1.0)
        return cls(q0, amp * scale[:, None], freq, phase)

    def __call__(self, t: float):
        """(q, dq, ddq) of the reference at time t [s]."""
        w = 2 * np.pi * self.freq
        arg = w * t + self.phase
        s = (self.amp * np.sin(arg)).sum(axis=1)
        ds = (self.amp * w * np.cos(arg)).sum(axis=1)
        dds = -(self.amp * w ** 2 * np.sin(arg)).sum(axis=1)
        if t < self.ramp:
            x = t / self.ramp
            e, de, dde = x * x * (3 - 2 * x), 6 * x * (1 - x) / self.ramp, (6 - 12 * x) / self.ramp ** 2
        else:
            e, de, dde = 1.0, 0.0, 0.0
        return self.q0 + e * s, e * ds + de * s, e * dds + 2 * de * ds + dde * s


def _modified_model(model: RobotModel, effects, last_link: str) -> RobotModel:
    """The model with the body-level effects (payload, wrong link mass) built in (`model`
    itself when there are none). The modified URDF is written to a folder of its own, loaded
    (the model holds its text) and the folder removed."""
    body = [e for e in effects if e.name in ("payload_mass", "link_mass_error")]
    if not body:
        return model
    root = ET.fromstring(model.source_text)
    links = {el.get("name"): el for el in root.findall("link")}
    for e in body:
        if e.name == "link_mass_error":
            old = model.inertials.get(e.link)
            if e.link not in links or old is None:
                raise InvalidArgument(f"link_mass_error: link {e.link!r} has no <inertial>")
            ratio = float(e.params["ratio"])
            write_inertial(links[e.link], old.mass * ratio, old.com, old.matrix * ratio)
        else:
            mass = float(e.params["mass"])
            com = np.asarray(e.params["com"], dtype=float)
            r = 0.03  # a small solid sphere, 3 cm radius
            link = ET.SubElement(root, "link", name="proxy_payload")
            write_inertial(link, mass, (0.0, 0.0, 0.0), 0.4 * mass * r * r * np.eye(3))
            joint = ET.SubElement(root, "joint", name="proxy_payload_mount", type="fixed")
            ET.SubElement(joint, "parent", link=e.link or last_link)
            ET.SubElement(joint, "child", link="proxy_payload")
            ET.SubElement(joint, "origin", xyz=" ".join(repr(float(c)) for c in com),
                          rpy="0 0 0")
    with tempfile.TemporaryDirectory(prefix="s2r_proxy_") as folder:
        path = Path(folder) / f"{model.path.stem}_proxy.urdf"
        path.write_text(ET.tostring(root, encoding="unicode"))
        return load_robot_model(path)


def _tilted_gravity(ax: float, ay: float) -> np.ndarray:
    cx, sx, cy, sy = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    # the base is rotated by R; in base coordinates gravity is R^T g
    return (ry @ rx).T @ np.array([0.0, 0.0, -9.81])


def controller_gains(nominal, q0: np.ndarray, bandwidth: float = 3.0, zeta: float = 0.8):
    """PD gains from the nominal mass matrix at q0: a `bandwidth` [Hz] loop per joint.

    The effective inertia of a joint with the others free, 1/(M^-1)_jj, is used rather than
    M_jj: nearly coaxial joints (Panda 1 and 3) share a light mode that M_jj overestimates."""
    w = 2 * np.pi * bandwidth
    mjj = np.maximum(1.0 / np.diag(np.linalg.inv(nominal.mass_matrix(q0))), 0.02)
    return w * w * mjj, 2 * zeta * w * mjj


def reference_torques(nominal, ref: MultiSine, idx, duration: float, rate: float = 100.0):
    """Nominal inverse-dynamics torques along the reference, (samples, n_logged) [N·m]."""
    n = nominal.n_joints
    out = []
    for t in np.arange(0.0, duration, 1.0 / rate):
        q, dq, ddq = np.zeros(n), np.zeros(n), np.zeros(n)
        q[idx], dq[idx], ddq[idx] = ref(t)
        out.append(nominal.inverse_dynamics(q, dq, ddq)[idx])
    return np.array(out)


def run_proxy(urdf, effects=(), duration: float = 20.0, seed: int = 0, backend: str = "mujoco",
              dt: float = 1e-3, noise: SensorNoise = SensorNoise(), out=None,
              excitation: MultiSine | None = None) -> TrajectoryLog:
    """Run the proxy arm for `duration` [s] and return (and with `out`, write) its log."""
    rng = np.random.default_rng(seed)
    model = load_robot_model(urdf)
    idx = logged_joints(model)
    names = [model.joint_names[i] for i in idx]
    n, nl = len(model.joints), len(idx)
    effects = tuple(effects)
    for e in effects:
        if e.joint is not None and e.joint not in names:
            raise InvalidArgument(f"{e.name}: joint {e.joint!r} is not a logged joint ({names})")
    last_link = model.joints[idx[-1]].child
    ref = excitation or MultiSine.random(model, rng)

    nominal = make_engine(backend, model, dt=dt, ground=False)
    q0_full = work_pose(model)
    kp, kd = controller_gains(nominal, q0_full)

    # ----- the "real" robot: nominal model plus body-level and joint-level effects -------------
    real_model = _modified_model(model, effects, last_link)
    arm = {e.joint: e.params for e in effects if e.name == "armature"}
    use_native_armature = False
    if arm:
        use_native_armature = nominal.capabilities.features.get("armature") == "native"
        if use_native_armature:
            joints = tuple(dataclasses.replace(j, armature=j.armature + float(arm[j.name]["inertia"]))
                           if j.name in arm else j for j in real_model.joints)
            real_model = dataclasses.replace(real_model, joints=joints)
    gravity = np.array([0.0, 0.0, -9.81])
    for e in effects:
        if e.name == "base_tilt":
            gravity = _tilted_gravity(float(e.params["angle_x"]), float(e.params["angle_y"]))
    real = make_engine(backend, real_model, dt=dt, ground=False, gravity=gravity)
    for e in effects:
        if e.name == "joint_friction":
            j = model.joints[model.joint_names.index(e.joint)]
            real.set_joint_dynamics(e.joint, damping=j.damping + float(e.params["viscous"]),
                                    friction=j.friction + float(e.params["coulomb"]))
    arm_vec = np.zeros(n)
    if arm and not use_native_armature:
        for jn, p in arm.items():
            arm_vec[model.joint_names.index(jn)] = float(p["inertia"])

    delay_steps = 0
    sat = np.full(n, np.inf)
    offset = np.zeros(n)
    compliance = np.zeros(n)
    play = np.zeros(n)
    play_band = np.ones(n)
    for e in effects:
        j = model.joint_names.index(e.joint) if e.joint else None
        if e.name == "actuation_delay":
            delay_steps = int(round(float(e.params["delay"]) / dt))
        elif e.name == "encoder_offset":
            offset[j] = float(e.params["offset"])
        elif e.name == "joint_elasticity":
            compliance[j] = 1.0 / float(e.params["stiffness"])
        elif e.name == "backlash":
            play[j] = 0.5 * float(e.params["width"])
            play_band[j] = float(e.params["band"])
    for e in effects:
        if e.name == "torque_saturation" and "limit" in e.params:
            sat[model.joint_names.index(e.joint)] = float(e.params["limit"])
    if any(e.name == "torque_saturation" and "limit" not in e.params for e in effects):
        peak = np.abs(reference_torques(nominal, ref, idx, duration)).max(axis=0)
        for e in effects:
            if e.name == "torque_saturation" and "limit" not in e.params:
                j = model.joint_names.index(e.joint)
                sat[j] = float(e.params["fraction"]) * peak[idx.index(j)]

    # ----- run -------------------------------------------------------------------------------
    steps = int(round(duration / dt))
    q_start = q0_full.copy()
    q_start[idx] = ref(0.0)[0]
    state = real.reset(q_start)
    effort = model.effort_limits
    finger = [i for i in range(n) if i not in idx]
    alpha = dt / (dt + 1.0 / (2 * np.pi * noise.velocity_cutoff))
    deflection = np.zeros(n)      # motor-side minus link-side position (elasticity, play)
    defl_rate = dt / 0.01         # the motor side takes up a deflection within ~10 ms
    tau_prev = np.zeros(n)
    q_meas_prev = None
    dq_f = np.zeros(n)
    queue = [np.zeros(n)] * delay_steps
    rows_t, rows_q, rows_dq, rows_tau, rows_qd, rows_dqd = [], [], [], [], [], []
    for k in range(steps):
        t = k * dt
        target = compliance * tau_prev + play * np.tanh(tau_prev / play_band)
        deflection += defl_rate * (target - deflection)
        q_meas = state.q + offset + deflection + rng.normal(0.0, noise.encoder, n)
        q_meas = np.round(q_meas / noise.resolution) * noise.resolution
        if q_meas_prev is None:
            q_meas_prev = q_meas
        dq_f += alpha * ((q_meas - q_meas_prev) / dt - dq_f)
        q_meas_prev = q_meas
        q_ref, dq_ref, _ = ref(t)
        qd, dqd = q0_full.copy(), np.zeros(n)
        qd[idx], dqd[idx] = q_ref, dq_ref
        qd[finger] = 0.0
        tau_cmd = kp * (qd - q_meas) + kd * (dqd - dq_f) + nominal.gravity_torques(q_meas)
        tau_cmd = np.clip(tau_cmd, -effort, effort)
        queue.append(tau_cmd)
        tau_act = queue.pop(0) if delay_steps else tau_cmd
        tau_act = np.clip(tau_act, -sat, sat)
        if arm_vec.any():
            # (M + A) ddq = tau - h  =>  apply tau - A (M + A)^-1 (tau - h) to the rigid model
            h = real.inverse_dynamics(state.q, state.dq, np.zeros(n)) + model.damping * state.dq
            mm = real.mass_matrix(state.q)
            tau_act = tau_act - arm_vec * np.linalg.solve(mm + np.diag(arm_vec), tau_act - h)
        real.apply_torque(tau_act)
        tau_prev = np.clip(tau_act, -effort, effort)
        rows_t.append(t)
        rows_q.append(q_meas[idx])
        rows_dq.append(dq_f[idx])
        rows_tau.append(tau_cmd[idx] + rng.normal(0.0, noise.torque, nl))
        rows_qd.append(q_ref)
        rows_dqd.append(dq_ref)
        state = real.step(1)
    real.close()
    nominal.close()

    t = np.array(rows_t) + rng.normal(0.0, noise.jitter, steps)
    keep = rng.random(steps) >= noise.drop
    keep[:2] = keep[-2:] = True
    t = np.maximum.accumulate(np.where(keep, t, -np.inf))  # jitter never reorders samples
    keep &= np.concatenate([[True], np.diff(t) > 0])
    traj = TrajectoryLog(
        time=t[keep], joint_names=tuple(names), q=np.array(rows_q)[keep],
        tau=np.array(rows_tau)[keep], dq=np.array(rows_dq)[keep],
        q_des=np.array(rows_qd)[keep], dq_des=np.array(rows_dqd)[keep],
        comments=[f"hardware proxy of {model.path.name}, backend {backend}, seed {seed}"])
    if out is not None:
        write_log(out, traj)
    return traj

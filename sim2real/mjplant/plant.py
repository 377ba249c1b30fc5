"""Run the plant: a closed-loop excitation experiment that writes a CSV log.

One control period (1 ms by default): read the encoders, estimate velocities, compute
PD + gravity compensation (optionally + inertial feed-forward) from the NOMINAL model at the
MEASURED state, log (stamp, q_meas, dq_meas, tau_cmd), send the command down the drive. The drive
then acts for several physics substeps: delayed, clipped, against friction, through the hidden
transmissions.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from .csvlog import write_csv
from .drive import DelayLine, Friction
from .excitation import Fourier
from .model import (Hidden, Rotor, build_arm, effective_inertia, gravity_and_inertia,
                    inverse_dynamics)
from .sensing import Encoders, VelocityFilter, time_stamps

log = logging.getLogger(__name__)

EFFECTS = ("joint_friction", "armature", "actuation_delay", "torque_saturation", "backlash",
           "encoder_offset", "payload_mass", "link_mass_error", "joint_elasticity", "base_tilt")
BACKLASH_FORMS = ("rotor_gap", "compliant_gap", "measurement")


class PlantUnstable(RuntimeError):
    """The drawn plant cannot be simulated (a hidden transmission too stiff for its rotor)."""


@dataclass(frozen=True)
class Planted:
    """An effect the plant carries. params (SI units):
      joint_friction     phi1 [N·m], phi2 [s/rad], phi3 [rad/s], viscous [N·m·s/rad]
      armature           inertia [kg·m²]
      actuation_delay    delay [s]
      torque_saturation  limit [N·m]
      backlash           width [rad], form (BACKLASH_FORMS), rotor_inertia [kg·m²],
                         contact_stiffness [N·m/rad], contact_damping [N·m·s/rad]
      encoder_offset     offset [rad]
      payload_mass       mass [kg], com (3,) [m] in the last arm link's frame
      link_mass_error    ratio
      joint_elasticity   stiffness [N·m/rad], damping [N·m·s/rad], rotor_inertia [kg·m²]
      base_tilt          angle_x, angle_y [rad]
    """

    name: str
    joint: str | None = None
    link: str | None = None
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.name not in EFFECTS:
            raise ValueError(f"unknown plant effect {self.name!r}; known: {', '.join(EFFECTS)}")


@dataclass(frozen=True)
class PlantSettings:
    """The experiment and its nuisances.
    duration [s]; control period dt [s] with `substeps` physics steps each; encoder_noise std
    [rad]; encoder resolution [rad/count]; decimals: the CSV export's rounding (4 -> 1e-4 rad);
    velocity_cutoff [Hz] of the drive's velocity filter; torque_noise std [N·m] on the logged
    torque; jitter std [s] of the time stamps; drop: fraction of samples lost; bandwidth [Hz]
    and damping ratio of the PD loop; feedforward: add M(q_d)·ddq_d; harmonics, band [Hz] and
    amplitude [rad] of the excitation; center: the joints' mean pose (None: a bent default)."""

    duration: float = 12.0
    dt: float = 1e-3
    substeps: int = 4
    encoder_noise: float = 2e-5
    resolution: float = 2 * np.pi / 2 ** 20
    decimals: int = 4
    velocity_cutoff: float = 50.0
    torque_noise: float = 0.0
    jitter: float = 2e-5
    drop: float = 0.0
    bandwidth: float = 3.0
    damping_ratio: float = 0.8
    feedforward: bool = False
    harmonics: int = 5
    band: float = 0.8
    amplitude: float = 0.4
    center: tuple | None = None


def default_center(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """A bent pose: each joint a third of the way from the middle of its range towards one
    end, alternating, so that gravity loads the shoulder and elbow (the zero pose of most arms
    is upright and hides gravity effects)."""
    mid = 0.5 * (lower + upper)
    half = 0.5 * (upper - lower)
    sign = np.where(np.arange(len(lower)) % 2 == 0, 0.0, -1.0)
    return np.clip(mid + sign * np.minimum(half, 3.0) / 3, lower + 0.2, upper - 0.2)


def _hidden(planted, arm_nominal) -> tuple[Hidden, dict]:
    """Model-level parts of the planted effects, and the drive/sensor ones as a dict."""
    joints = arm_nominal.joints
    n = len(joints)
    hidden = dict(mass_scale={}, armature={}, rotors=[], payload=None,
                  gravity=(0.0, 0.0, -9.81))
    rest = dict(delay=0.0, limit=np.full(n, np.inf), offset=np.zeros(n), half_play=np.zeros(n),
                friction=np.zeros((4, n)), contact={})
    for p in planted:
        j = joints.index(p.joint) if p.joint else None
        par = p.params
        if p.name == "joint_friction":
            rest["friction"][:, j] = [par["phi1"], par["phi2"], par["phi3"], par["viscous"]]
        elif p.name == "armature":
            hidden["armature"][p.joint] = float(par["inertia"])
        elif p.name == "actuation_delay":
            rest["delay"] = float(par["delay"])
        elif p.name == "torque_saturation":
            rest["limit"][j] = float(par["limit"])
        elif p.name == "encoder_offset":
            rest["offset"][j] = float(par["offset"])
        elif p.name == "payload_mass":
            hidden["payload"] = (float(par["mass"]), tuple(par["com"]))
        elif p.name == "link_mass_error":
            hidden["mass_scale"][p.link] = float(par["ratio"])
        elif p.name == "base_tilt":
            ax, ay = float(par["angle_x"]), float(par["angle_y"])
            rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
            ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
            # the base is rotated by R = Ry·Rx; gravity in base coordinates is R^T g
            hidden["gravity"] = tuple((ry @ rx).T @ np.array([0.0, 0.0, -9.81]))
        elif p.name == "joint_elasticity":
            hidden["rotors"].append(Rotor(p.joint, float(par["rotor_inertia"]),
                                          float(par["stiffness"]), float(par["damping"])))
        elif p.name == "backlash":
            form = par["form"]
            if form not in BACKLASH_FORMS:
                raise ValueError(f"backlash form {form!r}; known: {', '.join(BACKLASH_FORMS)}")
            if form == "measurement":
                rest["half_play"][j] = 0.5 * float(par["width"])
            else:
                # a free rotor (no tendon): the dead-band contact is an explicit torque below
                hidden["rotors"].append(Rotor(p.joint, float(par["rotor_inertia"]), 0.0, 0.0))
                rest["contact"][p.joint] = (0.5 * float(par["width"]),
                                            float(par["contact_stiffness"]),
                                            float(par["contact_damping"]))
    hidden["rotors"] = tuple(hidden["rotors"])
    return Hidden(**hidden), rest


def controller_gains(arm, center, bandwidth: float, zeta: float):
    """PD gains for a `bandwidth` [Hz] loop on each joint: stiffness and damping for its
    effective inertia at `center`, plus the stiffness that a joint dominated by its own viscous
    damping needs to reach that bandwidth, plus enough to break away from its dry friction
    within 20 mrad. A light wrist (the xArm6's weighs 1e-4 kg·m² about its axis) then still
    tracks, while its derivative gain stays small enough for a filtered velocity."""
    w = 2 * np.pi * bandwidth
    m = np.maximum(effective_inertia(arm, center), 1e-5)
    damping = arm.model.dof_damping[arm.dadr]
    friction = arm.model.dof_frictionloss[arm.dadr]
    return w * w * m + w * damping + friction / 0.02, 2 * zeta * w * m


@dataclass(frozen=True)
class Experiment:
    """What a case's seed fixes before any effect is chosen: the nominal plant, its joint
    limits and efforts, and the excitation."""

    nominal: object          # model.Arm
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    reference: Fourier

    def along_reference(self, duration: float, rate: float = 100.0):
        """(t, q, dq, ddq, nominal rigid-body torques) sampled along the reference."""
        data = mujoco.MjData(self.nominal.model)
        t = np.arange(0.0, duration, 1.0 / rate)
        q, dq, ddq = (np.array(x) for x in zip(*(self.reference(tk) for tk in t)))
        tau = np.array([inverse_dynamics(self.nominal, data, *s) for s in zip(q, dq, ddq)])
        return t, q, dq, ddq, tau


def experiment(urdf, settings: PlantSettings, seed: int) -> Experiment:
    """The nominal plant and the excitation of case `seed` (its own random stream, so that
    drawing an effect's magnitude from them does not change them)."""
    s = settings
    nominal = build_arm(urdf, Hidden(), dt=s.dt / s.substeps)
    ids = [nominal.model.joint(j).id for j in nominal.joints]
    limited = nominal.model.jnt_limited[ids].astype(bool)
    lower = np.where(limited, nominal.model.jnt_range[ids, 0], -np.pi)
    upper = np.where(limited, nominal.model.jnt_range[ids, 1], np.pi)
    center = default_center(lower, upper) if s.center is None else np.asarray(s.center, float)
    rng = np.random.default_rng([seed, 1])
    ref = Fourier.draw(rng, center, lower, upper, s.harmonics, s.band, s.amplitude)
    return Experiment(nominal, lower, upper, _urdf_efforts(urdf, nominal.joints), ref)


def run_plant(urdf, planted=(), settings: PlantSettings = PlantSettings(), seed: int = 0,
              out=None) -> dict:
    """Run the experiment; returns the logged arrays (and writes the CSV to `out` if given):
    {"time", "joints", "q", "dq", "tau", "q_des", "dq_des", "q_link"} (q_link: the true link
    angles, for checks only; the CSV does not carry them)."""
    s = settings
    exp = experiment(urdf, s, seed)
    rng = np.random.default_rng([seed, 2])
    nominal, ref, effort = exp.nominal, exp.reference, exp.effort
    joints = nominal.joints
    n = len(joints)
    hidden, rest = _hidden(planted, nominal)
    arm = build_arm(urdf, hidden, dt=s.dt / s.substeps)
    m, d = arm.model, mujoco.MjData(arm.model)
    nominal_data = mujoco.MjData(nominal.model)
    kp, kd = controller_gains(nominal, ref.start, s.bandwidth, s.damping_ratio)
    drive_dof = arm.dadr.copy()             # where the motor torque acts
    shaft_q = arm.qadr.copy()               # what the encoder's shaft is
    for jn in arm.rotor_dadr:
        i = joints.index(jn)
        drive_dof[i] = arm.rotor_dadr[jn]
        shaft_q[i] = arm.rotor_qadr[jn]
    contact = [(joints.index(jn), arm.rotor_qadr[jn], arm.rotor_dadr[jn], *c)
               for jn, c in rest["contact"].items()]
    friction = Friction(*rest["friction"])
    delay = DelayLine(n, rest["delay"])
    enc = Encoders(n, rng, s.encoder_noise, s.resolution, rest["offset"], rest["half_play"])
    vel = VelocityFilter(s.dt, s.velocity_cutoff)

    q0, _, _ = ref(0.0)
    d.qpos[arm.qadr] = q0
    for jn, adr in arm.rotor_qadr.items():
        d.qpos[adr] = q0[joints.index(jn)]
    mujoco.mj_forward(m, d)
    # start in equilibrium: rotors wound up against their springs by the gravity load
    g0 = gravity_and_inertia(nominal, nominal_data, q0, None)
    for r in hidden.rotors:
        i = joints.index(r.joint)
        if r.stiffness > 0:
            d.qpos[arm.rotor_qadr[r.joint]] += g0[i] / r.stiffness
    for i, qa, _, half, k, _ in contact:
        d.qpos[qa] += np.sign(g0[i]) * (half + abs(g0[i]) / k)

    steps = int(round(s.duration / s.dt))
    h = s.dt / s.substeps
    rows = {k: np.empty((steps, n)) for k in ("q", "dq", "tau", "q_des", "dq_des", "q_link")}
    for k in range(steps):
        t = k * s.dt
        q_meas = enc.read(d.qpos[shaft_q])
        dq_meas = vel.update(q_meas)
        q_d, dq_d, ddq_d = ref(t)
        tau = kp * (q_d - q_meas) + kd * (dq_d - dq_meas) + gravity_and_inertia(
            nominal, nominal_data, q_meas, ddq_d if s.feedforward else None)
        tau = np.clip(tau, -effort, effort)
        rows["q"][k], rows["dq"][k], rows["tau"][k] = q_meas, dq_meas, tau
        rows["q_des"][k], rows["dq_des"][k] = q_d, dq_d
        rows["q_link"][k] = d.qpos[arm.qadr]
        delay.push(t, tau)
        for sub in range(s.substeps):
            applied = np.clip(delay.at(t + sub * h), -rest["limit"], rest["limit"])
            d.qfrc_applied[:] = 0.0
            d.qfrc_applied[drive_dof] = applied
            if friction.active:
                d.qfrc_applied[arm.dadr] -= friction.torque(d.qvel[arm.dadr])
            for i, qa, da, half, kc, cc in contact:
                gap = d.qpos[qa] - d.qpos[arm.qadr[i]]
                if abs(gap) > half:
                    rate = d.qvel[da] - d.qvel[arm.dadr[i]]
                    # the teeth push, never pull: damping only while in contact
                    f = kc * (gap - np.sign(gap) * half) + cc * rate
                    f = max(f, 0.0) if gap > 0 else min(f, 0.0)
                    d.qfrc_applied[da] -= f
                    d.qfrc_applied[arm.dadr[i]] += f
            mujoco.mj_step(m, d)
        # MuJoCo resets an unstable simulation and only counts a warning: check the counter
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number or not np.all(np.isfinite(d.qpos)):
            raise PlantUnstable(f"the plant diverged at t={t:.3f} s with {list(planted)}")
    lost = _joint_lost(m, joints, rows["q"] - rest["offset"], rows["q_link"])
    if lost:
        raise PlantUnstable(f"{lost} with {list(planted)}")
    stamps, keep = time_stamps(steps, s.dt, rng, s.jitter, s.drop)
    if s.torque_noise > 0:
        rows["tau"] += rng.normal(0.0, s.torque_noise, rows["tau"].shape)
    result = {"time": stamps[keep], "joints": joints,
              **{key: value[keep] for key, value in rows.items()}}
    if out is not None:
        write_csv(out, result, s.decimals, comments=(f"plant log of {Path(urdf).name}, "
                                                     f"seed {seed}",))
    return result


# [rad] a link past its range by this much, or a reading this far from its link (beyond the
# planted offset), shows a plant that lost the joint (a rotor driven out of its gear's play);
# no arm logs that, and the controller's targets stay inside the range
RANGE_MARGIN = 0.2


def _joint_lost(m, joints, reading, link) -> str | None:
    """Why the run lost a joint, or None. `reading` is the encoder's without its offset."""
    for i, name in enumerate(joints):
        apart = float(np.abs(reading[:, i] - link[:, i]).max())
        if apart > RANGE_MARGIN:
            return (f"the plant lost {name}: its reading moved {apart:.3g} rad away from its "
                    "link")
        jid = m.joint(name).id
        if m.jnt_limited[jid]:
            lo, hi = m.jnt_range[jid]
            past = max(lo - float(link[:, i].min()), float(link[:, i].max()) - hi)
            if past > RANGE_MARGIN:
                return (f"the plant lost {name}: its link left the range [{lo:.3g}, {hi:.3g}] "
                        f"rad by {past:.3g} rad")
    return None


def _urdf_efforts(urdf, joints) -> np.ndarray:
    """The URDF's effort limits (MuJoCo's importer keeps them only as actuator ranges)."""
    import xml.etree.ElementTree as ET
    root = ET.parse(urdf).getroot()
    out = {}
    for j in root.findall("joint"):
        lim = j.find("limit")
        value = float(lim.get("effort", "inf")) if lim is not None else np.inf
        out[j.get("name")] = value if value > 0 else np.inf
    return np.array([out.get(name, np.inf) for name in joints])

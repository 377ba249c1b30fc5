"""Drive and sensor properties of a robot that a URDF or MJCF file cannot hold.

A model file states bodies and joint dynamics. What lies between a controller's command and the
joint (a delay, a torque limit), between the joint and its encoder (an offset, a play, an
elastic deflection), the mounting (gravity in the base frame) and the shape of a friction law
beyond one Coulomb level live in a profile beside the model: `<model stem>.drive.json`.
`make_engine` applies the profile it finds there (see `DrivenEngine`), and sim-to-real tools
read and write it.

The schema is plain JSON: {"version": 1, "delay": s, "gravity": [x, y, z] | null,
"joints": {name: {field: value}}} with the fields of `JointDrive`. Units are SI.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from .errors import InvalidArgument, ModelLoadError

SUFFIX = ".drive.json"
VERSION = 1
BACKLASH_FORMS = ("", "torque", "motion", "load")
# [s] the longest delay a profile may state: a delay line holds one command per engine step
# (10 s at dt = 1e-4 is 10^5 of them), and no drive between a controller and its joints lags
# by more; a profile's 1e9 s ran an engine out of memory
MAX_DELAY = 10.0
MAX_PLAY = 1.0      # [rad] a backlash wider than this is a unit error, not a gear's play
MAX_GRAVITY = 100.0  # [m/s²] ten times Earth's: a larger base-frame gravity is a unit error


@dataclass(frozen=True)
class JointDrive:
    """One joint's drive and sensor.

    encoder_offset [rad]        the reading minus the link angle
    torque_limit [N·m]          the amplifier's clip (inf: none)
    compliance [rad/(N·m)]      the reading ahead of the link per N·m transmitted (elasticity)
    compliance_lag [s]          the time constant with which that deflection follows the torque
    backlash [rad]              the width of a play between the reading and the link
    backlash_form               "torque": the reading switches sides as the torque's impulse
                                reverses (motor-side play); "motion": it trails the link by
                                half the play (play in the measurement); "load": it is
                                ahead by half the play times tanh(torque / band), a play
                                taken up over a band of the transmitted torque
    backlash_threshold          impulse [N·m·s] ("torque"), travel [rad] ("motion") or torque
                                band [N·m] ("load") that carries the reading across the play
    backlash_lead [s]           how much earlier than that the switch is seen in a log
    backlash_take_up [s]        how long the switch takes (a Gaussian's standard deviation)
    friction_coulomb_pos/_neg   [N·m] the Coulomb level the model's friction adds when moving
                                forwards / backwards (their mean is in the model file)
    friction_velocity [rad/s]   transition velocity of that Coulomb term (tanh(dq / v))
    timing [s]                  this joint's torque acts the profile's delay plus this late (it
                                may be negative, down to minus the delay): how a log of this
                                joint lines up, within a sample, beside the others
    """

    encoder_offset: float = 0.0
    torque_limit: float = math.inf
    compliance: float = 0.0
    compliance_lag: float = 0.0
    backlash: float = 0.0
    backlash_form: str = ""
    backlash_threshold: float = 0.0
    backlash_lead: float = 0.0
    backlash_take_up: float = 0.0
    friction_coulomb_pos: float = 0.0
    friction_coulomb_neg: float = 0.0
    friction_velocity: float = 0.02
    timing: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "backlash_form":
                if value not in BACKLASH_FORMS:
                    raise InvalidArgument(f"backlash_form must be one of {BACKLASH_FORMS[1:]}, "
                                          f"got {value!r}")
            elif (not isinstance(value, (int, float)) or isinstance(value, bool)
                  or math.isnan(value) or (math.isinf(value) and f.name != "torque_limit")):
                raise InvalidArgument(f"{f.name} must be a finite number, got {value!r}")
        for name in ("compliance", "compliance_lag", "backlash", "backlash_threshold",
                     "backlash_take_up", "friction_coulomb_pos", "friction_coulomb_neg"):
            if getattr(self, name) < 0:
                raise InvalidArgument(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.torque_limit > 0:
            raise InvalidArgument(f"torque_limit must be > 0 N·m, got {self.torque_limit}")
        if not self.friction_velocity > 0:
            raise InvalidArgument(f"friction_velocity must be > 0, got {self.friction_velocity}")
        if not abs(self.encoder_offset) < 2 * math.pi:
            raise InvalidArgument(f"encoder_offset must be within a turn (±2π rad), got "
                                  f"{self.encoder_offset}: a larger one is a wrap-around or a "
                                  "unit error (degrees?)")
        if not self.backlash <= MAX_PLAY:
            raise InvalidArgument(f"backlash must be at most {MAX_PLAY:g} rad, got "
                                  f"{self.backlash}: a wider play is no gear's (degrees?)")
        if not abs(self.timing) <= MAX_DELAY:
            raise InvalidArgument(f"timing must be within ±{MAX_DELAY:g} s, got {self.timing}")
        if self.backlash > 0 and not self.backlash_form:
            raise InvalidArgument("a backlash needs its backlash_form ('torque', 'motion' or "
                                  "'load')")


@dataclass(frozen=True)
class DriveProfile:
    """A robot's drive profile: a delay common to all joints [s], gravity in the base frame
    [m/s²] (None: the engine's), and per-joint drives by joint name."""

    delay: float = 0.0
    gravity: tuple | None = None
    joints: dict = field(default_factory=dict)

    def __post_init__(self):
        if not 0 <= self.delay <= MAX_DELAY:
            raise InvalidArgument(f"delay must be in [0, {MAX_DELAY:g}] s, got {self.delay}")
        for name, drive in self.joints.items():
            if self.delay + drive.timing < 0:
                raise InvalidArgument(f"joint {name}: timing {drive.timing} s would make its "
                                      f"delay negative (delay {self.delay} s)")
        if self.gravity is not None and (len(self.gravity) != 3 or
                                         not all(math.isfinite(g) for g in self.gravity)):
            raise InvalidArgument(f"gravity must be 3 finite numbers, got {self.gravity}")
        if self.gravity is not None and math.hypot(*self.gravity) > MAX_GRAVITY:
            raise InvalidArgument(f"gravity must be at most {MAX_GRAVITY:g} m/s² in magnitude "
                                  f"(the base frame's gravity, 9.81 on Earth), got "
                                  f"{list(self.gravity)}")

    def joint(self, name: str) -> JointDrive:
        return self.joints.get(name, JointDrive())

    def summary(self) -> str:
        """What the profile changes, in one line (for reports that apply it)."""
        parts = [f"delay {self.delay * 1e3:.3g} ms"] if self.delay else []
        if self.gravity is not None:
            parts.append(f"gravity [{', '.join(f'{g:.4g}' for g in self.gravity)}] m/s²")
        for name, drive in self.joints.items():
            changed = [f.name for f in fields(JointDrive)
                       if getattr(drive, f.name) != f.default]
            if changed:
                parts.append(f"{name}: {', '.join(changed)}")
        return "; ".join(parts) or "nothing"

    def to_dict(self) -> dict:
        def clean(d):  # the fields that differ from their defaults; JSON has no infinity
            return {k: (None if isinstance(v, float) and math.isinf(v) else v)
                    for k, v in d.items() if v != getattr(JointDrive, k)}
        return {"version": VERSION, "delay": self.delay,
                "gravity": list(self.gravity) if self.gravity is not None else None,
                "joints": {n: clean(asdict(j)) for n, j in self.joints.items()}}

    def save(self, path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, path) -> DriveProfile:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError, RecursionError) as exc:  # RecursionError: nested deep
            raise ModelLoadError(path, f"cannot read the drive profile: {exc}") from None
        if not isinstance(data, dict) or data.get("version") != VERSION:
            raise ModelLoadError(path, f"not a version-{VERSION} drive profile",
                                 hint="Write it with the same physics_bridge version")
        known = {f.name for f in fields(JointDrive)}
        joints = {}
        table = data.get("joints") or {}
        if not isinstance(table, dict):
            raise ModelLoadError(path, "joints must map joint names to their fields",
                                 "joints", 'Write it as {"joint1": {"encoder_offset": 0.01}}')
        for name, values in table.items():
            if not isinstance(values, dict):
                raise ModelLoadError(path, "must map field names to values", f"joints/{name}",
                                     'Write it as {"encoder_offset": 0.01}')
            unknown = set(values) - known
            if unknown:
                raise ModelLoadError(path, f"unknown fields {sorted(unknown)}",
                                     f"joints/{name}", f"Known fields: {', '.join(sorted(known))}")
            values = {k: (math.inf if k == "torque_limit" and v is None else v)
                      for k, v in values.items()}
            try:
                joints[name] = JointDrive(**values)
            except InvalidArgument as exc:
                raise ModelLoadError(path, str(exc), f"joints/{name}") from None
        try:
            gravity = data.get("gravity")
            if gravity is not None and not isinstance(gravity, list):
                raise InvalidArgument(f"gravity must be 3 numbers or null, got {gravity!r}")
            return cls(_number("delay", data.get("delay", 0.0)),
                       tuple(_number("gravity", g) for g in gravity) if gravity is not None
                       else None, joints)
        except (InvalidArgument, TypeError, ValueError) as exc:
            raise ModelLoadError(path, str(exc), hint="delay is a number of seconds and gravity "
                                 "three numbers or null") from None


def _number(name: str, value) -> float:
    """A JSON number: float() would read true as 1 s of delay and "0.01" as a number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidArgument(f"{name} must be a number, got {value!r}")
    return float(value)


def profile_path(model_path) -> Path:
    """Where the profile of a model file lives: beside it, `<stem>.drive.json`."""
    model_path = Path(model_path)
    return model_path.with_name(model_path.stem + SUFFIX)


def find_profile(model_path, joints=None) -> DriveProfile | None:
    """The profile beside `model_path`, or None; with the model's `joints`, a profile that
    names any other joint is refused here, naming its file (ModelLoadError)."""
    path = profile_path(model_path)
    if not path.is_file():
        if path.exists():  # a folder or a device by that name: not silently "no profile"
            raise ModelLoadError(path, "is not a file, so it cannot be the model's drive "
                                 "profile", hint="Rename or remove it")
        return None
    profile = DriveProfile.load(path)
    unknown = sorted(set(profile.joints) - set(joints)) if joints is not None else []
    if unknown:
        raise ModelLoadError(path, f"names joints the model lacks: {unknown}", "joints",
                             f"The model's joints are {', '.join(joints)}; write the profile "
                             "again for this model, or remove it")
    return profile


# ----- application while stepping an engine (causal) -----------------------------------------
def play_step(state: float, x: float, width: float) -> float:
    """One step of the play (backlash) operator: the output follows x once x has moved more
    than `width` from it."""
    return min(max(state, x - width), x + width)


class DrivenEngine:
    """An engine seen through a drive profile. Torques pass a delay line and the torque limits;
    joint states report what the encoders read (offset, elastic deflection, play). Everything
    else is the wrapped engine's. Stepping is causal, so a play is crossed when the torque's
    impulse (or the link's travel) has reversed by its threshold, and a log's `backlash_lead`
    (seen only after the fact) is not applied."""

    def __init__(self, engine, profile: DriveProfile):
        self.engine, self.profile = engine, profile
        names = list(engine.joint_names)
        unknown = sorted(set(profile.joints) - set(names))
        if unknown:
            raise InvalidArgument(f"drive profile names joints the model lacks: {unknown}")
        drives = [profile.joint(n) for n in names]
        self._offset = np.array([d.encoder_offset for d in drives])
        self._limit = np.array([d.torque_limit for d in drives])
        self._compliance = np.array([d.compliance for d in drives])
        self._take_up = np.array([d.compliance_lag for d in drives])
        self._play = np.array([d.backlash for d in drives])
        self._form = [d.backlash_form for d in drives]
        self._load = np.array([f == "load" for f in self._form])
        self._threshold = np.array([max(d.backlash_threshold, 1e-12) for d in drives])
        # per joint, the steps its torque lags the command by (the delay plus its timing)
        self._lags = np.array([int(round((profile.delay + d.timing) / engine.dt))
                               for d in drives])
        self._steps = int(self._lags.max()) if len(self._lags) else 0
        self._uniform = bool(np.all(self._lags == self._steps))
        if profile.gravity is not None:
            engine.set_gravity(profile.gravity)
        self._reset_drive()

    def __getattr__(self, name):
        return getattr(self.engine, name)

    def _reset_drive(self, q=None):
        n = self.engine.n_joints
        # the last _steps + 1 commands, newest last
        self._queue = deque([np.zeros(n)] * (self._steps + 1), maxlen=self._steps + 1)
        self._command = np.zeros(n)
        self._applied = np.zeros(n)
        self._deflection = np.zeros(n)
        self._impulse = np.zeros(n)
        self._driver = None if q is None else self._drivers(np.asarray(q, float))
        self._held = None if self._driver is None else self._driver.copy()

    def reset(self, q=None, dq=None):
        """Reset with the link at `q` (the readings then add the drive's offsets)."""
        state = self.engine.reset(q, dq)
        self._reset_drive(state.q)
        return self._measured(state)

    def apply_torque(self, tau) -> None:
        """The command, held until the next one; it reaches the joints through the delay
        line and the torque limits as the engine steps."""
        self._command = np.asarray(tau, dtype=float)

    def step(self, n: int = 1):
        state = None
        for _ in range(int(n)):
            tau = self._command
            if self._steps:
                self._queue.append(tau)
                if self._uniform:
                    tau = self._queue[0]
                else:  # each joint's own lag
                    tau = np.array([self._queue[-1 - k][j] for j, k in enumerate(self._lags)])
            self._applied = np.clip(tau, -self._limit, self._limit)
            self.engine.apply_torque(self._applied)
            state = self.engine.step(1)
            self._advance(state)
        return self._measured(state)

    def sync_state(self):
        return self._measured(self.engine.sync_state())

    def _drivers(self, q_link):
        """What carries each reading across its play: the torque's impulse or the link angle."""
        return np.where([f == "motion" for f in self._form], q_link, self._impulse)

    def _advance(self, state):
        dt = self.engine.dt
        tau = self._applied
        lag = np.where(self._take_up > 0, np.exp(-dt / np.maximum(self._take_up, 1e-12)), 0.0)
        self._deflection = lag * self._deflection + (1 - lag) * self._compliance * tau
        self._impulse = self._impulse + tau * dt
        x = self._drivers(np.asarray(state.q, float))
        if self._held is None:
            self._held = x.copy()
        self._held = np.clip(self._held, x - self._threshold, x + self._threshold)
        self._driver = x

    def _measured(self, state):
        q = np.array(state.q, dtype=float) + self._offset + self._deflection
        if self._driver is not None:
            side = np.clip((self._driver - self._held) / self._threshold, -1.0, 1.0)
            sign = np.where([f == "motion" for f in self._form], -1.0, 1.0)
            # a take-up over a torque band has no memory: its side is the applied torque's
            side = np.where(self._load, np.tanh(self._applied / self._threshold), side)
            q += 0.5 * self._play * sign * side
        return state._replace(q=q)

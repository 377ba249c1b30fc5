"""The engine interface every backend implements, and the value types it returns.

Conventions, for every backend: SI units, world frame, quaternions (w, x, y, z), and per-joint
arrays in `joint_names` order (the URDF order of the movable joints).

Every public method validates its arguments here, once, and then calls an underscored backend
primitive, so that every backend (a third one included) inherits the whole contract: the same
errors for the same mistakes, torque clipping, PD laws, divergence detection and name lookup.
"""

from __future__ import annotations

import abc
import math
import numbers
import operator
from dataclasses import dataclass, field
from enum import Enum
from types import MappingProxyType
from typing import Mapping, NamedTuple, Sequence

import numpy as np

from .errors import InvalidArgument, SimulationDiverged, UnknownNameError
from .model import Inertial, RobotModel
from .objects import SHAPES, SceneObject

# The name of the ground plane in contact queries and friction settings, in every backend.
GROUND = "ground"


class JointState(NamedTuple):
    """Robot joint state. time in [s]; q in [rad] or [m]; dq per second; tau in [N·m] or [N],
    the actuation torque applied during the last physics step (after clipping)."""

    time: float
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray


class Contact(NamedTuple):
    """One contact point in the world frame. normal is a unit vector from body_a to body_b;
    normal_force >= 0 [N] is the force magnitude along it; friction_force (3,) [N] is the
    tangential force on body_b."""

    body_a: str
    body_b: str
    position: np.ndarray
    normal: np.ndarray
    normal_force: float
    friction_force: np.ndarray

    def flipped(self) -> "Contact":
        """The same contact seen from body_b (normal and force reversed)."""
        return Contact(self.body_b, self.body_a, self.position, -self.normal, self.normal_force,
                       -self.friction_force)


class Pose(NamedTuple):
    """A frame: position (3,) [m] and orientation quaternion (w, x, y, z)."""

    position: np.ndarray
    quaternion: np.ndarray


class Support(str, Enum):
    """How a backend handles a feature. A str Enum, so `Support.NATIVE == "native"`."""

    NATIVE = "native"          # the engine does it
    EMULATED = "emulated"      # the shared layer or the adapter does it on top of the engine
    UNSUPPORTED = "unsupported"  # not simulated; the user is told when a model needs it

    __hash__ = str.__hash__  # so that plain strings find members in dicts, as they compare


NATIVE, EMULATED, UNSUPPORTED = Support.NATIVE, Support.EMULATED, Support.UNSUPPORTED


class Feature(str, Enum):
    """The model and interface features whose support differs between engines."""

    INERTIA_FROM_FILE = "inertia_from_file"
    JOINT_DAMPING = "joint_damping"
    JOINT_FRICTION = "joint_friction"
    ARMATURE = "armature"
    EFFORT_LIMITS = "effort_limits"
    VELOCITY_LIMITS = "velocity_limits"
    POSITION_LIMITS = "position_limits"
    MIMIC_JOINTS = "mimic_joints"
    PD_CONTROL = "pd_control"
    GRAVITY_COMPENSATION = "gravity_compensation"
    SELF_COLLISION = "self_collision"
    CONTACTS = "contacts"
    RENDERING = "rendering"

    __hash__ = str.__hash__


@dataclass(frozen=True)
class Capabilities:
    """Which features a backend handles natively, emulates, or cannot do; `notes` says how
    each one works so that users can judge its fidelity. Class data of each backend."""

    features: Mapping[Feature, Support]
    notes: Mapping[Feature, str] = field(default_factory=dict)

    def __post_init__(self):
        missing = set(Feature) - set(self.features)
        if missing:
            raise InvalidArgument(f"capabilities must cover every feature; missing "
                                  f"{sorted(f.value for f in missing)}")
        object.__setattr__(self, "features", MappingProxyType(
            {Feature(k): Support(v) for k, v in self.features.items()}))
        object.__setattr__(self, "notes", MappingProxyType(
            {Feature(k): str(v) for k, v in self.notes.items()}))

    def __getitem__(self, feature: Feature | str) -> Support:
        return self.features[Feature(feature)]

    def not_native(self) -> dict[Feature, Support]:
        """The features this backend emulates or lacks."""
        return {f: s for f, s in self.features.items() if s is not Support.NATIVE}


# Any joint faster than this [rad/s or m/s] is treated as a blown-up simulation, not physics.
# Real arms move below 10 rad/s. It sits below PyBullet's silent joint-speed clamp (100 rad/s),
# so that a blow-up is reported by both engines instead of being clamped in one of them.
DIVERGENCE_SPEED = 80.0

# PD gains above this are a units mistake, not a controller, and would overflow MuJoCo's
# control range check (it resets the state when |ctrl| > 1e10).
MAX_GAIN = 1.0e7

# A reset state may sit this far outside a joint's limits [rad or m] (rounding in a logged or
# computed pose); further out, the engines disagree: MuJoCo's soft limit throws the joint back,
# PyBullet's hard limit holds it.
LIMIT_TOLERANCE = 1e-6

# A joint this far [rad or m] beyond a position limit is a broken simulation, not physics: both
# engines overshoot by about 10 mrad when pushed with full effort at sane steps, but at dt = 0.1
# PyBullet left a Panda joint 2.2 rad past its limit, and MuJoCo's soft limit let a light link
# driven at 1000 N·m sit 10 rad past it, each without a word.
LIMIT_BREACH = 0.1
_SPEED_SQUARED = DIVERGENCE_SPEED ** 2
_le = operator.le

MAX_DT = 0.1  # [s]; a physics step longer than this is a units mistake
# Physics steps one step() call may ask for: MuJoCo's mj_step takes its count as a C int, and
# every backend keeps the same limit so that a call valid in one is valid in the other.
MAX_STEPS_PER_CALL = 2**31 - 1
# [m/s²] about 10 g; a larger gravity is a units mistake (9810 is mm/s²), and the engines blow
# up under it
MAX_GRAVITY = 100.0


def _real(value, what: str) -> float:
    """A finite real number; strings, bools and NaN are refused."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise InvalidArgument(f"{what} must be a number, got {value!r} "
                              f"({type(value).__name__})")
    value = float(value)
    if not np.isfinite(value):
        raise InvalidArgument(f"{what} must be finite, got {value}")
    return value


def vector(value, n: int, what: str) -> np.ndarray:
    """n finite floats; InvalidArgument (not a numpy error) for anything else."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidArgument(f"{what} must be {n} numbers, got {value!r}") from None
    if arr.shape != (n,):
        raise InvalidArgument(f"{what} must be {n} numbers, got shape {np.shape(value)}")
    if not np.isfinite(arr).all():
        raise InvalidArgument(f"{what} contains NaN or inf: {arr}")
    return arr


def _gravity(value) -> np.ndarray:
    g = vector(value, 3, "gravity [m/s²]")
    if np.abs(g).max() > MAX_GRAVITY or np.linalg.norm(g) > MAX_GRAVITY:
        raise InvalidArgument(f"gravity {g.tolist()} m/s² is stronger than {MAX_GRAVITY:g} m/s² "
                              "(10 g); is it in mm/s²? Earth's is (0, 0, -9.81)")
    return g


def unit_quaternion(value, what: str) -> np.ndarray:
    quat = vector(value, 4, f"{what} (w, x, y, z)")
    if np.abs(quat).max() < 1e-9:
        raise InvalidArgument(f"{what} is the zero quaternion; expected a rotation such as "
                              "(1, 0, 0, 0)")
    # scaled first: with entries of 1e308 the norm overflows, and quat / inf would be zero
    quat = quat / np.abs(quat).max()
    return quat / np.linalg.norm(quat)


class BasePhysicsEngine(abc.ABC):
    """One robot (plus optional free objects) in one physics engine.

    Subclasses implement the underscored primitives and set CAPABILITIES; this class holds
    everything that must behave identically across engines.
    """

    backend: str = ""
    CAPABILITIES: Capabilities

    def __init__(self, model: RobotModel, objects: Sequence[SceneObject], dt: float,
                 gravity, fixed_base: bool, ground: bool, self_collision: bool):
        dt = _real(dt, "dt")
        if not 0 < dt <= MAX_DT:
            raise InvalidArgument(f"dt must be in (0, {MAX_DT}] s, got {dt}")
        self.model = model
        self.dt = dt
        self.gravity = _gravity(gravity)
        self.fixed_base = bool(fixed_base)
        self.ground = bool(ground)
        self.self_collision = bool(self_collision)
        objects = tuple(objects)
        for obj in objects:
            if not isinstance(obj, SceneObject) or obj.kind not in SHAPES:
                raise InvalidArgument(f"objects must be physics_bridge scene objects "
                                      f"({', '.join(c.__name__ for c in SHAPES.values())}), "
                                      f"got {type(obj).__name__}")
        names = [o.name for o in objects]
        if len(set(names)) != len(names):
            raise InvalidArgument(f"object names must be unique, got {names}")
        clash = set(names) & (set(model.link_names) | {GROUND})
        if clash:
            raise InvalidArgument(f"object names {sorted(clash)} clash with robot link names "
                                  f"or {GROUND!r}; rename the objects")
        self.objects = {o.name: o for o in objects}
        self.effort_limit = model.effort_limits.copy()
        self.joint_index = {n: i for i, n in enumerate(model.joint_names)}
        self._n_joints = len(model.joint_names)
        self._links = frozenset(model.link_names)
        self._bodies = self._links | set(self.objects) | {GROUND}
        self._lower = model.lower - LIMIT_TOLERANCE
        self._upper = model.upper + LIMIT_TOLERANCE
        self._breach_lower = model.lower - LIMIT_BREACH
        self._breach_upper = model.upper + LIMIT_BREACH
        # preallocated for the per-call checks (see _check_state, _joint_vector)
        self._zeros = np.zeros(self._n_joints)
        self._zeros.flags.writeable = False  # also the dq_des of every PD call without one
        # the breach bounds as Python floats, for the state check's quick test
        self._breach_lists = self._breach_lower.tolist(), self._breach_upper.tolist()
        # the last gains checked, per name: (what was passed, the checked read-only array)
        self._gains_checked: dict = {}
        self._closed = False
        self._check_pose(self._joint_vector(model.home, "home"), "home")

    # ----- identity -------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.model.joint_names

    @property
    def link_names(self) -> tuple[str, ...]:
        return self.model.link_names

    @property
    def n_joints(self) -> int:
        return self._n_joints

    @property
    def capabilities(self) -> Capabilities:
        return self.CAPABILITIES

    # ----- state ----------------------------------------------------------------------------
    def reset(self, q=None, dq=None) -> JointState:
        """Put the robot at the home pose (or q, dq), objects at their initial poses, time 0,
        and clear any held torque or PD command. q must lie inside the joint limits."""
        self._check_open()
        q = self.model.home.copy() if q is None else self._joint_vector(q, "q")
        dq = np.zeros(self.n_joints) if dq is None else self._joint_vector(dq, "dq")
        self._check_pose(q, "reset")
        self._reset(q, dq)
        return self._sync_state()

    def _check_pose(self, q: np.ndarray, what: str) -> None:
        outside = (q < self._lower) | (q > self._upper)
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise InvalidArgument(
                f"{what}: joint {self.joint_names[i]!r} at {q[i]:.6g} is outside its limits "
                f"[{self.model.lower[i]:.6g}, {self.model.upper[i]:.6g}]; the engines would "
                "disagree on where it goes. Clip the pose to the limits")

    def sync_state(self) -> JointState:
        """The current joint state (copies)."""
        if self._closed:
            self._check_open()
        return self._sync_state()

    @property
    def time(self) -> float:
        """Simulated time since the last reset [s]."""
        if self._closed:
            self._check_open()
        return self._current_time()

    @abc.abstractmethod
    def _sync_state(self) -> JointState: ...

    @abc.abstractmethod
    def _current_time(self) -> float: ...

    @abc.abstractmethod
    def _reset(self, q: np.ndarray, dq: np.ndarray) -> None: ...

    # ----- actuation ------------------------------------------------------------------------
    def apply_torque(self, tau) -> None:
        """Hold joint torques tau (clipped to the URDF effort limits) until replaced."""
        if self._closed:
            self._check_open()
        tau = np.clip(self._joint_vector(tau, "tau"), -self.effort_limit, self.effort_limit)
        self._set_torque(tau)

    def apply_pd_control(self, q_des, dq_des=None, kp=100.0, kd=10.0,
                         gravity_compensation: bool = False) -> None:
        """Hold a joint PD law, re-evaluated at every physics step until replaced:
        tau = clip(kp*(q_des - q) + kd*(dq_des - dq) [+ g(q)], -effort, effort).
        kp in [N·m/rad], kd in [N·m·s/rad]; scalars or per-joint arrays."""
        if self._closed:
            self._check_open()
        q_des = self._joint_vector(q_des, "q_des")
        dq_des = self._zeros if dq_des is None else self._joint_vector(dq_des, "dq_des")
        last = self._gains_checked.get("kp, kd")
        if last is not None and last[0] is kp and last[1] is kd and type(kp) is float \
                and type(kd) is float:
            # The very float objects of the last call, checked then: floats are immutable, and
            # holding them here keeps their identity from being reused by another number. A
            # controller passing the same constants at 1 kHz skips both gain look-ups.
            kp, kd = last[2], last[3]
        else:
            kp_in, kd_in = kp, kd
            kp = self._gain(kp, "kp")
            kd = self._gain(kd, "kd")
            self._gains_checked["kp, kd"] = (kp_in, kd_in, kp, kd)
        self._set_pd(q_des, dq_des, kp, kd, bool(gravity_compensation))

    @abc.abstractmethod
    def _set_torque(self, tau: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _set_pd(self, q_des, dq_des, kp, kd, gravity_compensation: bool) -> None: ...

    def step(self, n: int = 1) -> JointState:
        """Advance n physics steps of dt (1 <= n <= MAX_STEPS_PER_CALL); raises
        SimulationDiverged (with the time of the first bad step) on NaN, runaway speeds, or a
        joint far beyond a position limit."""
        if type(n) is not int or not 1 <= n <= MAX_STEPS_PER_CALL:  # a plain int: one test
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
                raise InvalidArgument(f"step(n) needs a whole number n >= 1, got {n!r}")
            if n > MAX_STEPS_PER_CALL:
                raise InvalidArgument(f"step(n) takes at most {MAX_STEPS_PER_CALL} steps per "
                                      f"call, got {n}; call it in a loop for longer runs")
            n = int(n)
        if self._closed:
            self._check_open()
        self._step(n)
        state = self._sync_state()
        try:
            self._check_state(state.time, state.q, state.dq)
        except SimulationDiverged as exc:
            raise self._first_failure(int(n), exc) from None
        return state

    @abc.abstractmethod
    def _step(self, n: int) -> None:
        """n physics steps. A backend that can see each step checks it with _check_state and
        raises at the first bad one; the shared layer checks the state after the batch."""

    def _first_failure(self, n: int, exc: SimulationDiverged) -> SimulationDiverged:
        """The divergence at the first bad step of a batch whose end state failed; a backend
        that runs batches in one call (MuJoCo) replays the batch to find it."""
        return exc

    def _check_state(self, time: float, q: np.ndarray, dq: np.ndarray) -> None:
        """Raise SimulationDiverged when (q, dq) at `time` is not a physical state."""
        # On every step() (and every PyBullet substep), so it starts with a quick test that
        # passes only states the full test below passes:
        # - lower <= q_i <= upper for each i, compared exactly as Python floats (a float64
        #   converts to a Python float exactly); NaN compares False, so it fails too. Right
        #   after a physics step this costs less than numpy comparisons on 7-9 values, whose
        #   ufunc machinery the step has pushed out of the CPU's caches;
        # - dq.dq < 80² implies |dq_i| < 80 for each i (a sum of non-negative squares rounds to
        #   no less than its largest term).
        # What fails it (NaN, inf, an overflowing dq.dq, a joint on or past a bound) goes to
        # the full test, which says which joint failed and why.
        lower, upper = self._breach_lists
        q_list = q.tolist()
        if all(map(_le, lower, q_list)) and all(map(_le, q_list, upper)) \
                and dq.dot(dq) < _SPEED_SQUARED:
            return
        bad = ~np.isfinite(q) | ~(np.abs(dq) < DIVERGENCE_SPEED)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            value = q[i] if not np.isfinite(q[i]) else dq[i]
            raise SimulationDiverged(time, self.joint_names[i], float(value), self.backend)
        below, above = q < self._breach_lower, q > self._breach_upper
        if not (below | above).any():
            return  # exactly on a bound
        i = int(np.flatnonzero(below | above)[0])
        limit = self.model.lower[i] if below[i] else self.model.upper[i]
        raise SimulationDiverged(
            time, self.joint_names[i], float(q[i]), self.backend,
            reason=f"is at {q[i]:.4g}, {abs(q[i] - limit):.3g} beyond its limit {limit:.4g} "
                   "(the engine no longer holds its joint limits)")

    # ----- scene queries --------------------------------------------------------------------
    def contact_forces(self, body: str | None = None) -> list[Contact]:
        """Contacts in the world frame; with `body` (a link, an object or 'ground'), only those
        touching it, oriented so that body_a is `body`."""
        self._check_open()
        contacts = self._contacts()
        if body is None:
            return contacts
        self._check_name(body, self._bodies, "body")
        out = []
        for c in contacts:
            if c.body_a == body:
                out.append(c)
            elif c.body_b == body:
                out.append(c.flipped())
        return out

    @abc.abstractmethod
    def _contacts(self) -> list[Contact]:
        """Every contact, body names filled in, normal from body_a to body_b."""

    def touching(self, body: str) -> frozenset:
        """The bodies (links, objects, 'ground') in contact with `body`: the other side of
        every contact `contact_forces(body)` reports, found without computing any force (a
        per-step check costs a fraction of the full query)."""
        self._check_name(body, self._bodies, "body")
        return self._touching(body)

    def _touching(self, body: str) -> frozenset:
        found = set()
        for c in self._contacts():
            if c.body_a == body:
                found.add(c.body_b)
            elif c.body_b == body:
                found.add(c.body_a)
        return frozenset(found)

    def link_pose(self, name: str) -> Pose:
        """The URDF link frame of `name` in the world."""
        self._check_name(name, self._links, "link")
        return self._link_pose(name)

    def link_positions(self, names: Sequence[str]) -> np.ndarray:
        """(k, 3) world positions [m] of the named link frames' origins, in one read."""
        names = tuple(names)
        for name in names:
            self._check_name(name, self._links, "link")
        return self._link_positions(names)

    def _link_positions(self, names: tuple) -> np.ndarray:
        return np.array([self._link_pose(n).position for n in names]).reshape(-1, 3)

    def object_pose(self, name: str) -> Pose:
        self._check_name(name, self.objects, "object")
        return self._object_pose(name)

    def object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(linear [m/s], angular [rad/s]) velocity of a free object in the world frame."""
        self._check_name(name, self.objects, "object")
        return self._object_velocity(name)

    def set_object_pose(self, name: str, position, quaternion=None, linear_velocity=None) -> None:
        """Move an object (and stop it, or give it `linear_velocity` [m/s]); a static object
        (mass 0) is moved kinematically."""
        self._check_name(name, self.objects, "object")
        pos = vector(position, 3, f"object {name!r} position")
        quat = None if quaternion is None else unit_quaternion(quaternion,
                                                               f"object {name!r} orientation")
        vel = None if linear_velocity is None else vector(linear_velocity, 3,
                                                          f"object {name!r} velocity")
        self._set_object_pose(name, pos, quat, vel)

    @abc.abstractmethod
    def _link_pose(self, name: str) -> Pose: ...

    @abc.abstractmethod
    def _object_pose(self, name: str) -> Pose: ...

    @abc.abstractmethod
    def _object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]: ...

    @abc.abstractmethod
    def _set_object_pose(self, name: str, position: np.ndarray, quaternion: np.ndarray | None,
                         linear_velocity: np.ndarray | None) -> None: ...

    # ----- dynamics queries (at q, or at the current state when q is None) ------------------
    def jacobian(self, link: str, q=None) -> np.ndarray:
        """(6, n) world-frame Jacobian of the link frame origin: rows 0-2 linear, 3-5 angular."""
        self._check_name(link, self._links, "link")
        return self._jacobian(link, self._q_or_current(q))

    def mass_matrix(self, q=None) -> np.ndarray:
        """(n, n) rigid-body joint-space inertia M(q) [kg·m²], without armature."""
        return self._mass_matrix(self._q_or_current(q))

    def gravity_torques(self, q=None) -> np.ndarray:
        """g(q) [N·m]: the torques that hold the robot still against gravity."""
        return self._gravity_torques(self._q_or_current(q))

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """Joint torques that produce ddq at (q, dq): M(q) ddq + C(q, dq) dq + g(q), rigid body
        only (no damping, friction or armature terms, which are the joint's, not the links')."""
        self._check_open()
        return self._inverse_dynamics(self._joint_vector(q, "q"), self._joint_vector(dq, "dq"),
                                      self._joint_vector(ddq, "ddq"))

    def _q_or_current(self, q) -> np.ndarray:
        self._check_open()
        return self.sync_state().q if q is None else self._joint_vector(q, "q")

    @abc.abstractmethod
    def _jacobian(self, link: str, q: np.ndarray) -> np.ndarray: ...

    @abc.abstractmethod
    def _mass_matrix(self, q: np.ndarray) -> np.ndarray: ...

    @abc.abstractmethod
    def _gravity_torques(self, q: np.ndarray) -> np.ndarray: ...

    @abc.abstractmethod
    def _inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray: ...

    # ----- model parameters that domain randomisation and sim-to-real change ----------------
    def link_inertial(self, link: str) -> Inertial:
        """Mass [kg], COM in the link frame [m] and inertia about the COM in the link frame's
        axes [kg·m²], as the engine simulates them."""
        self._check_name(link, self._links, "link")
        return self._link_inertial(link)

    def link_mass(self, link: str) -> float:
        return self.link_inertial(link).mass

    def set_link_mass(self, link: str, mass: float) -> None:
        """Change a link's mass [kg]; its inertia scales with it (radius of gyration kept)."""
        self._check_name(link, self._links, "link")
        mass = _real(mass, f"link {link!r} mass")
        if mass <= 0:
            raise InvalidArgument(f"link {link!r}: mass must be > 0 kg, got {mass}")
        self._set_link_mass(link, mass)

    def set_joint_dynamics(self, joint: str, damping: float | None = None,
                           friction: float | None = None) -> None:
        """Viscous damping [N·m·s/rad] and Coulomb friction [N·m] of one joint (>= 0)."""
        self._check_open()
        index = self._joint_id(joint)
        values = {}
        for what, value in (("damping", damping), ("friction", friction)):
            if value is not None:
                value = _real(value, f"joint {joint!r} {what}")
                if value < 0:
                    raise InvalidArgument(f"joint {joint!r}: {what} must be >= 0, got {value}")
            values[what] = value
        self._set_joint_dynamics(index, values["damping"], values["friction"])

    def set_gravity(self, gravity) -> None:
        """World gravity vector in [m/s²]; a tilted vector models a mis-mounted base."""
        self._check_open()
        self.gravity = _gravity(gravity)
        self._set_gravity(self.gravity)

    def set_friction(self, body: str, friction: float) -> None:
        """Sliding friction coefficient (>= 0) of a link's, an object's or the ground's shapes."""
        self._check_name(body, self._bodies, "body")
        friction = _real(friction, f"{body!r} friction")
        if friction < 0:
            raise InvalidArgument(f"{body!r}: friction must be >= 0, got {friction}")
        self._set_friction(body, friction)

    @abc.abstractmethod
    def _link_inertial(self, link: str) -> Inertial: ...

    @abc.abstractmethod
    def _set_link_mass(self, link: str, mass: float) -> None: ...

    @abc.abstractmethod
    def _set_joint_dynamics(self, index: int, damping: float | None,
                            friction: float | None) -> None: ...

    @abc.abstractmethod
    def _set_gravity(self, gravity: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _set_friction(self, body: str, friction: float) -> None: ...

    def render(self, width: int = 320, height: int = 240, eye=(1.3, 1.3, 1.0),
               target=(0.0, 0.0, 0.4), fovy: float = 45.0) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 from a camera at `eye` [m] looking at `target`
        with vertical field of view `fovy` [deg]."""
        return self._render(*self._camera_args(width, height, eye, target, fovy))

    def robot_mask(self, width: int = 320, height: int = 240, eye=(1.3, 1.3, 1.0),
                   target=(0.0, 0.0, 0.4), fovy: float = 45.0) -> np.ndarray:
        """A boolean image (height, width): True where the robot is seen from the camera of
        `render` with the same arguments (objects and the ground are False)."""
        return self._robot_mask(*self._camera_args(width, height, eye, target, fovy))

    def _camera_args(self, width, height, eye, target, fovy) -> tuple:
        self._check_open()
        w, h = _real(width, "width"), _real(height, "height")
        if not (16 <= w <= 2048 and 16 <= h <= 2048 and w == int(w) and h == int(h)):
            raise InvalidArgument(f"image size must be whole numbers in 16..2048 pixels, got "
                                  f"{width}x{height}")
        eye, target = vector(eye, 3, "camera eye"), vector(target, 3, "camera target")
        if np.linalg.norm(eye - target) < 1e-6:
            raise InvalidArgument("camera eye and target must differ")
        fovy = _real(fovy, "fovy")
        if not 1.0 <= fovy <= 170.0:
            raise InvalidArgument(f"fovy must be in [1, 170] degrees, got {fovy}")
        return int(w), int(h), eye, target, fovy

    @abc.abstractmethod
    def _render(self, width, height, eye, target, fovy) -> np.ndarray: ...

    @abc.abstractmethod
    def _robot_mask(self, width, height, eye, target, fovy) -> np.ndarray: ...

    def close(self) -> None:
        """Free the engine's resources; every later call raises InvalidArgument."""
        if not getattr(self, "_closed", True):
            self._closed = True
            self._close()

    @abc.abstractmethod
    def _close(self) -> None: ...

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ----- helpers shared by the backends ---------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise InvalidArgument(f"this {self.backend} engine is closed; make a new one with "
                                  "physics_bridge.make_engine")

    def _check_name(self, name, valid, kind: str) -> None:
        if self._closed:
            self._check_open()
        try:
            known = name in valid
        except TypeError:  # an unhashable name (a list, say) is no name of ours
            known = False
        if not known:  # list the valid names in model order: links, objects, the ground
            names = {"link": self.link_names, "object": list(self.objects),
                     "body": [*self.link_names, *self.objects, GROUND]}.get(kind, list(valid))
            raise UnknownNameError(kind, name, names)

    def _joint_vector(self, value, what: str) -> np.ndarray:
        # On every control call. A float64 vector of the right length (what envs and
        # controllers pass) is used as it is when the sum of its entries is finite, which it is
        # only if every entry is (inf and NaN propagate, inf - inf is NaN); Python floats add
        # without numpy's overflow warnings, and huge values whose sum overflows take the
        # general path below, which decides exactly.
        if type(value) is np.ndarray and value.dtype == np.float64 \
                and value.shape == self._zeros.shape and math.isfinite(sum(value.tolist())):
            return value
        if np.iscomplexobj(value):  # numpy would drop the imaginary part with a warning
            raise InvalidArgument(f"{what} must be real numbers, one per joint, got {value!r}")
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InvalidArgument(f"{what} must be numbers, one per joint, got {value!r}") from None
        if arr.shape[0] != self._n_joints:
            raise InvalidArgument(
                f"{what} must have one entry per joint ({self.n_joints}: "
                f"{', '.join(self.joint_names)}), got shape {np.shape(value)}")
        if not np.isfinite(arr).all():
            raise InvalidArgument(f"{what} contains NaN or inf: {arr}")
        return arr

    def _gain(self, value, what: str) -> np.ndarray:
        """A checked gain vector (read-only). The gains of the last call are remembered, per
        name, by value: a plain number by itself, a float64 vector by its bytes (a copy, so
        changing the caller's array in place is seen as a new gain); envs pass the same gains
        at every control step, which then skip the check and the array they would build."""
        if type(value) is float or type(value) is int:
            # 0.0 and -0.0 compare equal but are not the same gain bit for bit
            key = value if value else (value, math.copysign(1.0, value))
        elif type(value) is np.ndarray and value.dtype == np.float64:
            key = (value.shape, value.tobytes())
        else:
            return self._checked_gain(value, what)
        last = self._gains_checked.get(what)
        if last is not None and type(last[0]) is type(key) and last[0] == key:
            return last[1]
        arr = self._checked_gain(value, what).copy()
        arr.flags.writeable = False
        self._gains_checked[what] = (key, arr)
        return arr

    def _checked_gain(self, value, what: str) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InvalidArgument(f"{what} must be a number or one per joint, got {value!r}") \
                from None
        arr = np.full(self.n_joints, float(arr)) if arr.ndim == 0 else arr.reshape(-1)
        # min/max comparisons are False for NaN, so they also reject NaN and inf
        if arr.shape[0] != self.n_joints or not (arr.min() >= 0.0 and arr.max() <= MAX_GAIN):
            raise InvalidArgument(
                f"{what} must be a scalar or one value per joint in [0, {MAX_GAIN:g}], got {value}")
        return arr

    def _joint_id(self, name: str) -> int:
        try:
            return self.joint_index[name]
        except (KeyError, TypeError):
            raise UnknownNameError("joint", name, self.joint_names) from None

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.model.name!r} {self.n_joints} joints dt={self.dt}>"

"""The engine interface every backend implements, and the value types it returns.

Conventions, for every backend: SI units, world frame, quaternions (w, x, y, z), and per-joint
arrays in `joint_names` order (the URDF order of the movable joints).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np

from .errors import InvalidArgument, SimulationDiverged, UnknownNameError
from .objects import SceneObject
from .model import RobotModel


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


class Pose(NamedTuple):
    """A frame: position (3,) [m] and orientation quaternion (w, x, y, z)."""

    position: np.ndarray
    quaternion: np.ndarray


# How a backend supports a feature of the model or the interface.
NATIVE, EMULATED, UNSUPPORTED = "native", "emulated", "unsupported"


@dataclass(frozen=True)
class Capabilities:
    """Which features a backend handles natively, emulates in the shared layer, or cannot do.
    `notes` says how each emulation works so that users can judge its fidelity."""

    features: dict = field(default_factory=dict)
    notes: dict = field(default_factory=dict)

    def __getitem__(self, feature: str) -> str:
        return self.features[feature]


# Any joint faster than this [rad/s or m/s] is treated as a blown-up simulation, not physics.
# Real arms move below 10 rad/s. It sits below PyBullet's silent joint-speed clamp (100 rad/s),
# so that a blow-up is reported by both engines instead of being clamped in one of them.
DIVERGENCE_SPEED = 80.0

# PD gains above this are a units mistake, not a controller, and would overflow MuJoCo's
# control range check (it resets the state when |ctrl| > 1e10).
MAX_GAIN = 1.0e7


class BasePhysicsEngine(abc.ABC):
    """One robot (plus optional free objects) in one physics engine.

    Subclasses implement the underscored primitives; this class holds everything that must
    behave identically across engines: argument checks, torque clipping, PD laws, divergence
    detection and name lookup.
    """

    backend: str = ""

    def __init__(self, model: RobotModel, objects: Sequence[SceneObject], dt: float,
                 gravity, fixed_base: bool, ground: bool, self_collision: bool):
        if not (np.isfinite(dt) and 0 < dt <= 0.1):
            raise InvalidArgument(f"dt must be in (0, 0.1] s, got {dt}")
        self.model = model
        self.dt = float(dt)
        self.gravity = np.asarray(gravity, dtype=float).reshape(3)
        self.fixed_base = bool(fixed_base)
        self.ground = bool(ground)
        self.self_collision = bool(self_collision)
        names = [o.name for o in objects]
        if len(set(names)) != len(names):
            raise InvalidArgument(f"object names must be unique, got {names}")
        clash = set(names) & set(model.link_names)
        if clash:
            raise InvalidArgument(f"object names {sorted(clash)} clash with robot link names")
        self.objects = {o.name: o for o in objects}
        self.effort_limit = model.effort_limits.copy()
        self.joint_index = {n: i for i, n in enumerate(model.joint_names)}
        self._n_joints = len(model.joint_names)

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
    @abc.abstractmethod
    def capabilities(self) -> Capabilities: ...

    # ----- state ----------------------------------------------------------------------------
    def reset(self, q=None, dq=None) -> JointState:
        """Put the robot at the home pose (or q, dq), objects at their initial poses, time 0,
        and clear any held torque or PD command."""
        q = self.model.home.copy() if q is None else self._joint_vector(q, "q")
        dq = np.zeros(self.n_joints) if dq is None else self._joint_vector(dq, "dq")
        self._reset(q, dq)
        return self.sync_state()

    @abc.abstractmethod
    def sync_state(self) -> JointState: ...

    @abc.abstractmethod
    def _reset(self, q: np.ndarray, dq: np.ndarray) -> None: ...

    @property
    @abc.abstractmethod
    def time(self) -> float: ...

    # ----- actuation ------------------------------------------------------------------------
    def apply_torque(self, tau) -> None:
        """Hold joint torques tau (clipped to the URDF effort limits) until replaced."""
        tau = np.clip(self._joint_vector(tau, "tau"), -self.effort_limit, self.effort_limit)
        self._set_torque(tau)

    def apply_pd_control(self, q_des, dq_des=None, kp=100.0, kd=10.0,
                         gravity_compensation: bool = False) -> None:
        """Hold a joint PD law, re-evaluated at every physics step until replaced:
        tau = clip(kp*(q_des - q) + kd*(dq_des - dq) [+ g(q)], -effort, effort).
        kp in [N·m/rad], kd in [N·m·s/rad]; scalars or per-joint arrays."""
        q_des = self._joint_vector(q_des, "q_des")
        dq_des = np.zeros(self.n_joints) if dq_des is None else self._joint_vector(dq_des, "dq_des")
        kp = self._gain(kp, "kp")
        kd = self._gain(kd, "kd")
        self._set_pd(q_des, dq_des, kp, kd, bool(gravity_compensation))

    @abc.abstractmethod
    def _set_torque(self, tau: np.ndarray) -> None: ...

    @abc.abstractmethod
    def _set_pd(self, q_des, dq_des, kp, kd, gravity_compensation: bool) -> None: ...

    def step(self, n: int = 1) -> JointState:
        """Advance n physics steps of dt; raises SimulationDiverged on NaN or runaway speeds."""
        if n < 1:
            raise InvalidArgument(f"step(n) needs n >= 1, got {n}")
        self._step(int(n))
        state = self.sync_state()
        self._check_finite(state)
        return state

    @abc.abstractmethod
    def _step(self, n: int) -> None: ...

    def _check_finite(self, state: JointState) -> None:
        # NaN fails every comparison, so one bound check per array covers NaN, inf and speed
        if np.abs(state.dq).max() < DIVERGENCE_SPEED and np.isfinite(state.q).all():
            return
        bad = ~np.isfinite(state.q) | ~(np.abs(state.dq) < DIVERGENCE_SPEED)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            value = state.q[i] if not np.isfinite(state.q[i]) else state.dq[i]
            raise SimulationDiverged(state.time, self.joint_names[i], float(value), self.backend)

    # ----- scene queries --------------------------------------------------------------------
    @abc.abstractmethod
    def contact_forces(self, body: str | None = None) -> list[Contact]:
        """Contacts in the world frame; with `body`, only those touching it, oriented so that
        body_a is `body`."""

    @abc.abstractmethod
    def link_pose(self, name: str) -> Pose: ...

    @abc.abstractmethod
    def object_pose(self, name: str) -> Pose: ...

    @abc.abstractmethod
    def object_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(linear, angular) velocity of a free object in the world frame."""

    @abc.abstractmethod
    def set_object_pose(self, name: str, position, quaternion=None, linear_velocity=None) -> None: ...

    # ----- dynamics queries (at q, or at the current state when q is None) ------------------
    @abc.abstractmethod
    def jacobian(self, link: str, q=None) -> np.ndarray:
        """(6, n) world-frame Jacobian of the link frame origin: rows 0-2 linear, 3-5 angular."""

    @abc.abstractmethod
    def mass_matrix(self, q=None) -> np.ndarray: ...

    @abc.abstractmethod
    def gravity_torques(self, q=None) -> np.ndarray: ...

    @abc.abstractmethod
    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """Joint torques that produce ddq at (q, dq): M(q) ddq + C(q, dq) dq + g(q), rigid body
        only (no damping, friction or armature terms, which are the joint's, not the links')."""

    # ----- model parameters that domain randomisation and sim-to-real change ----------------
    @abc.abstractmethod
    def link_inertial(self, link: str) -> tuple[float, np.ndarray, np.ndarray]:
        """(mass [kg], COM (3,) in the link frame [m], inertia (3, 3) about the COM in the
        link frame's axes [kg·m²]) as the engine simulates it."""

    @abc.abstractmethod
    def set_link_mass(self, link: str, mass: float) -> None: ...

    @abc.abstractmethod
    def link_mass(self, link: str) -> float: ...

    @abc.abstractmethod
    def set_joint_dynamics(self, joint: str, damping: float | None = None,
                           friction: float | None = None) -> None:
        """Viscous damping [N·m·s/rad] and Coulomb friction [N·m] of one joint."""

    @abc.abstractmethod
    def set_gravity(self, gravity) -> None:
        """World gravity vector in [m/s²]; a tilted vector models a mis-mounted base."""

    @abc.abstractmethod
    def set_friction(self, body: str, friction: float) -> None:
        """Sliding friction coefficient of a link's or object's collision shapes."""

    def render(self, width: int = 320, height: int = 240, eye=(1.3, 1.3, 1.0),
               target=(0.0, 0.0, 0.4), fovy: float = 45.0) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 from a camera at `eye` [m] looking at `target`
        with vertical field of view `fovy` [deg]."""
        if not (16 <= int(width) <= 2048 and 16 <= int(height) <= 2048):
            raise InvalidArgument(f"image size must be 16..2048 pixels, got {width}x{height}")
        eye, target = np.asarray(eye, float).reshape(3), np.asarray(target, float).reshape(3)
        if np.linalg.norm(eye - target) < 1e-6:
            raise InvalidArgument("camera eye and target must differ")
        return self._render(int(width), int(height), eye, target, float(fovy))

    @abc.abstractmethod
    def _render(self, width, height, eye, target, fovy) -> np.ndarray: ...

    def close(self) -> None:
        """Free the engine's resources; the engine is unusable afterwards."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ----- helpers shared by the backends ---------------------------------------------------
    def _joint_vector(self, value, what: str) -> np.ndarray:
        # on every control call: kept to a few array operations
        arr = np.asarray(value, dtype=float).reshape(-1)
        if arr.shape[0] != self.n_joints:
            raise InvalidArgument(
                f"{what} must have one entry per joint ({self.n_joints}: "
                f"{', '.join(self.joint_names)}), got shape {np.shape(value)}")
        if not np.isfinite(arr).all():
            raise InvalidArgument(f"{what} contains NaN or inf: {arr}")
        return arr

    def _gain(self, value, what: str) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        arr = np.full(self.n_joints, float(arr)) if arr.ndim == 0 else arr.reshape(-1)
        # min/max comparisons are False for NaN, so they also reject NaN and inf
        if arr.shape[0] != self.n_joints or not (arr.min() >= 0.0 and arr.max() <= MAX_GAIN):
            raise InvalidArgument(
                f"{what} must be a scalar or one value per joint in [0, {MAX_GAIN:g}], got {value}")
        return arr

    def _link_id(self, name: str, table: dict):
        try:
            return table[name]
        except KeyError:
            raise UnknownNameError("link", name, self.link_names) from None

    def _object_id(self, name: str, table: dict):
        try:
            return table[name]
        except KeyError:
            raise UnknownNameError("object", name, self.objects) from None

    def _joint_id(self, name: str) -> int:
        try:
            return self.joint_index[name]
        except KeyError:
            raise UnknownNameError("joint", name, self.joint_names) from None

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.model.name!r} {self.n_joints} joints dt={self.dt}>"

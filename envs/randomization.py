"""Seeded domain randomisation with the same semantics in every engine.

Parameters are drawn at each reset from the environment's own generator (`np_random`), in a
fixed order that does not depend on the engine, so a seed gives the same physical parameters in
MuJoCo and in PyBullet. They are applied only through the physics_bridge interface
(`set_link_mass`, `set_friction`, `set_joint_dynamics`) and, for gains, latency and noise, in the
shared env layer.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from physics_bridge import InvalidArgument


def _range(value, what: str, low_bound: float = 0.0) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InvalidArgument(f"randomisation {what} must be two numbers lo, hi, got "
                              f"{value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and low_bound <= lo <= hi):
        raise InvalidArgument(f"randomisation {what} must be a range lo <= hi with lo >= "
                              f"{low_bound}, got {value!r}")
    return lo, hi


# Beyond these a draw is no longer a perturbation of the task: a latency longer than an episode
# (the actions of the first 100 steps never arrive), a noise larger than the observation's own
# scale (every observation is clipped noise).
MAX_LATENCY_STEPS = 100
MAX_OBS_NOISE = 1.0


@dataclass(frozen=True)
class Randomization:
    """Ranges sampled uniformly at every reset.

    link_mass_scale: factor on each robot link's nominal mass (inertia scales with it);
    friction_scale: factor on the nominal sliding friction of every robot link and object;
    joint_damping: viscous damping of each joint in [N·m·s/rad] (replaces the nominal value);
    gain_scale: one factor on kp and one on kd, per joint;
    obs_noise_std: std of Gaussian noise added to every observation entry (after scaling);
    latency_steps: inclusive range of the action delay, in control steps.
    """

    link_mass_scale: tuple = (0.8, 1.2)
    friction_scale: tuple = (0.7, 1.3)
    joint_damping: tuple = (0.0, 0.5)
    gain_scale: tuple = (0.8, 1.2)
    obs_noise_std: float = 0.005
    latency_steps: tuple = (0, 2)

    def __post_init__(self):
        for name in ("link_mass_scale", "friction_scale", "gain_scale"):
            lo, _ = _range(getattr(self, name), name)
            if lo <= 0:
                raise InvalidArgument(f"randomisation {name} must be > 0, got {getattr(self, name)}")
            object.__setattr__(self, name, _range(getattr(self, name), name))
        object.__setattr__(self, "joint_damping", _range(self.joint_damping, "joint_damping"))
        try:
            lat = tuple(int(v) for v in self.latency_steps)
            # a whole number of control steps: int() would truncate 1.9 to 1 in silence
            whole = all(float(v) == int(v) for v in self.latency_steps)
        except (TypeError, ValueError, OverflowError):
            lat, whole = (), False
        if len(lat) != 2 or not whole or not 0 <= lat[0] <= lat[1] <= MAX_LATENCY_STEPS:
            raise InvalidArgument(f"latency_steps must be whole numbers 0 <= lo <= hi <= "
                                  f"{MAX_LATENCY_STEPS} (control steps), got "
                                  f"{self.latency_steps}")
        object.__setattr__(self, "latency_steps", lat)
        if isinstance(self.obs_noise_std, bool) \
                or not isinstance(self.obs_noise_std, (int, float, np.integer, np.floating)) \
                or not (np.isfinite(self.obs_noise_std)
                        and 0 <= self.obs_noise_std <= MAX_OBS_NOISE):
            raise InvalidArgument(f"obs_noise_std must be in [0, {MAX_OBS_NOISE:g}] (the "
                                  f"observation's own scale), got {self.obs_noise_std}")

    @classmethod
    def from_arg(cls, value) -> "Randomization | None":
        """None/False: off; True: defaults; a dict of fields or a Randomization."""
        if value is None or value is False:
            return None
        if value is True:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            known = {f.name for f in fields(cls)}
            unknown = set(value) - known
            if unknown:
                raise InvalidArgument(f"unknown randomisation fields {sorted(unknown)}; "
                                      f"valid: {sorted(known)}")
            return cls(**value)
        raise InvalidArgument(f"randomize must be None, True, a dict or a Randomization, "
                              f"got {type(value).__name__}")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Sample:
    """One draw of the randomised parameters."""

    link_masses: dict
    frictions: dict
    joint_damping: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    latency: int
    obs_noise_std: float


@dataclass(frozen=True)
class Nominal:
    """The unrandomised parameters, read from the engine once at construction."""

    link_masses: dict
    frictions: dict
    joint_damping: np.ndarray
    joint_friction: np.ndarray
    kp: np.ndarray
    kd: np.ndarray

    def as_sample(self) -> Sample:
        return Sample(dict(self.link_masses), dict(self.frictions), self.joint_damping.copy(),
                      self.kp.copy(), self.kd.copy(), 0, 0.0)


def sample(config: Randomization, nominal: Nominal, rng: np.random.Generator) -> Sample:
    """Draw one set of parameters; the order of draws is fixed (sorted names)."""
    masses = {name: m * rng.uniform(*config.link_mass_scale)
              for name, m in sorted(nominal.link_masses.items())}
    frictions = {name: mu * rng.uniform(*config.friction_scale)
                 for name, mu in sorted(nominal.frictions.items())}
    n = len(nominal.joint_damping)
    damping = rng.uniform(*config.joint_damping, size=n)
    kp = nominal.kp * rng.uniform(*config.gain_scale, size=n)
    kd = nominal.kd * rng.uniform(*config.gain_scale, size=n)
    latency = int(rng.integers(config.latency_steps[0], config.latency_steps[1] + 1))
    return Sample(masses, frictions, damping, kp, kd, latency, float(config.obs_noise_std))


def apply(engine, params: Sample, nominal: Nominal) -> None:
    """Write the engine-side parameters (mass, friction, damping) through the interface."""
    for name, mass in params.link_masses.items():
        engine.set_link_mass(name, mass)
    for name, mu in params.frictions.items():
        engine.set_friction(name, mu)
    for joint, damping, friction in zip(engine.joint_names, params.joint_damping,
                                        nominal.joint_friction):
        engine.set_joint_dynamics(joint, damping=float(damping), friction=float(friction))

"""The effect catalogue: one entry per unmodelled physical effect the diagnosis can name.

Each effect has a physical model with parameters (`CATALOGUE`), a fitting routine (the
`candidates` function of its module, which turns the effect into regressors on the
inverse-dynamics residual), and a way to add it to a simulation through physics_bridge
(`simulate.EffectSimulator`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EffectInfo:
    """What an effect is: scope ('joint', 'link' or 'global'), model and residual signature."""

    name: str
    scope: str
    model: str
    signature: str
    params: tuple[str, ...]


CATALOGUE = (
    EffectInfo("joint_friction", "joint",
               "tau_f = Fc±·tanh(dq/v0) + Fv·dq (Coulomb level per direction, v0 fitted)",
               "one joint; sign flips at velocity reversals, grows with speed",
               ("coulomb", "coulomb_pos", "coulomb_neg", "viscous", "transition_velocity")),
    EffectInfo("armature", "joint", "tau = Ia·ddq (reflected rotor inertia)",
               "one joint; proportional to its own acceleration", ("inertia",)),
    EffectInfo("actuation_delay", "global", "tau_applied(t) = tau_cmd(t - d)",
               "all joints; residual ≈ d·dtau/dt, largest where torque changes fast",
               ("delay", "beyond_alignment")),
    EffectInfo("torque_saturation", "joint", "tau_applied = clip(tau_cmd, ±tau_max)",
               "one joint; zero except where |tau| exceeds tau_max (near the torque limit)",
               ("limit",)),
    EffectInfo("backlash", "joint",
               "play of width b between encoder and link, crossed as the torque reverses "
               "(motor-side dead band, link-side play behind a motor encoder: "
               "q_meas = q_link + (b/2)·lag_T(tanh(tau/band)) + c·lag_T(tau)) or as the motion "
               "reverses (hysteresis in the measurement: q_meas = q_link - "
               "(b/2)·lag_T(tanh(dq/v_band))); take-up band and time T fitted",
               "one joint (and those it couples to); pulses where its torque or velocity "
               "changes sign", ("width", "form", "take_up_time", "band", "velocity_band",
                                "compliance")),
    EffectInfo("encoder_offset", "joint", "q_meas = q_true + offset",
               "gravity-shaped residual dg/dq_j·offset on the joints loaded by joint j",
               ("offset",)),
    EffectInfo("payload_mass", "global",
               "point mass m at COM c in the last link's frame",
               "all joints below the flange; gravity and acceleration shaped",
               ("mass", "com")),
    EffectInfo("link_mass_error", "link", "m_link -> ratio·m_link (inertia scaled alike)",
               "joints up to the link's parent; gravity shaped", ("ratio", "delta_mass")),
    EffectInfo("joint_elasticity", "joint", "motor-side encoder: q_meas = q_link + lag_T(tau)/k",
               "like an encoder offset that grows with the joint's torque",
               ("stiffness", "compliance", "take_up_time")),
    EffectInfo("base_tilt", "global", "gravity rotated by small angles about x and y",
               "all joints; gravity shaped, independent of any single link",
               ("angle_x", "angle_y", "tilt")),
)

EFFECT_NAMES = tuple(e.name for e in CATALOGUE)
JOINT_LOCAL_EFFECTS = tuple(e.name for e in CATALOGUE if e.scope == "joint")
INFO = {e.name: e for e in CATALOGUE}


def build_candidates(ctx):
    """Every (effect, location) hypothesis for the data in `ctx`."""
    from . import bodies, delay, joint_torque, sensor
    out = []
    for module in (joint_torque, delay, sensor, bodies):
        out.extend(module.candidates(ctx))
    return out

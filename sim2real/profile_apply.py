"""A model's drive profile (`physics_bridge.drive_profile`) applied to a conditioned log.

The diagnosis explains a log with the model as it stands, file and profile together, so that a
model written with its findings (`write_model`) and diagnosed again leaves the gap the first
diagnosis reported. The formulas are the fitted effects' own (effects/), applied exactly
instead of to first order:
  sensor     q_link = q_read - offset - compliance·lag_T(tau) - (b/2)·S(play(...))
  torque     tau_applied = clip(tau(t - delay), ±limit)
  friction   the part the profile describes: Fc+·max(s, 0) + Fc-·min(s, 0), s = tanh(dq/v)
"""

from __future__ import annotations

import numpy as np

from .effects.sensor import BACKLASH_DRIVERS, lagged, play_side, shift_smooth
from .signals import Conditioned, lowpass


def reading_minus_link(profile, names, fine: Conditioned) -> np.ndarray | None:
    """(N_fine, n_logged) deflection of each reading from its link angle, or None."""
    if profile is None:
        return None
    out = np.zeros_like(fine.q)
    for j, name in enumerate(names):
        d = profile.joint(name)
        out[:, j] += d.encoder_offset
        if d.compliance:
            out[:, j] += d.compliance * lagged(fine.tau_light[:, j], d.compliance_lag, fine.rate)
        if d.backlash:
            driver = getattr(fine, BACKLASH_DRIVERS[d.backlash_form])[:, j]
            u = play_side(d.backlash_form, driver, d.backlash_threshold, fine.rate)
            out[:, j] += 0.5 * d.backlash * shift_smooth(u, d.backlash_lead, d.backlash_take_up,
                                                         fine.rate)
    return out if np.any(out) else None


def link_side(fine: Conditioned, deflection: np.ndarray) -> Conditioned:
    """The conditioned log with its positions moved from the readings to the links; the lightly
    filtered velocity too, since the model's dry friction sticks and slips with the link."""
    from dataclasses import replace
    from .signals import LIGHT_CUTOFF, differentiate
    qf = fine.q - lowpass(deflection, fine.cutoff, fine.rate)
    dq, ddq = differentiate(qf, fine.rate)
    light = lowpass(deflection, min(LIGHT_CUTOFF, 0.4 * fine.rate), fine.rate)
    dq_light = None if fine.dq_light is None else (
        fine.dq_light - np.gradient(light, 1.0 / fine.rate, axis=0))
    return replace(fine, q=qf, dq=dq, ddq=ddq, dq_light=dq_light)


def applied_torque(profile, names, fine: Conditioned) -> Conditioned:
    """The conditioned log with its torques clipped at the profile's limits (before the analysis
    filter, as a drive clips the raw command)."""
    if profile is None:
        return fine
    limits = np.array([profile.joint(n).torque_limit for n in names])
    if not np.isfinite(limits).any():
        return fine
    from dataclasses import replace
    raw = np.clip(fine.tau_raw, -limits, limits)
    return replace(fine, tau=lowpass(raw, fine.cutoff, fine.rate), tau_raw=raw)


def profile_friction(profile, names, ctx) -> tuple[np.ndarray, np.ndarray]:
    """(torque the profile's friction law adds on the analysis grid, its mean Coulomb level)
    per fitted joint; the mean is what the model file's friction already counts."""
    torque = np.zeros((ctx.n, len(names)))
    mean = np.zeros(len(names))
    if profile is None:
        return torque, mean
    for j, name in enumerate(names):
        d = profile.joint(name)
        if not (d.friction_coulomb_pos or d.friction_coulomb_neg):
            continue
        s = np.tanh(ctx.fine_signal("dq_light", j) / d.friction_velocity)
        torque[:, j] = ctx.like_data(d.friction_coulomb_pos * np.maximum(s, 0.0)
                                     + d.friction_coulomb_neg * np.minimum(s, 0.0))
        mean[j] = 0.5 * (d.friction_coulomb_pos + d.friction_coulomb_neg)
    return torque, mean

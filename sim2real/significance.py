"""Is a fitted effect real? The noise floor and the tests a finding must pass.

Noise floor. What is left of the residual after a generously flexible nuisance model, scored by
cross-validation over contiguous folds of the log. The nuisance model regresses each joint's
residual on a wide basis of smooth, physically shaped signals: a constant, Coulomb-like and
viscous terms, its acceleration, the rate of its rigid-body torque, the position sensitivities
of the rigid-body torques for every joint, gravity along x and y, and the mass sensitivities of
every link and of a payload. Whatever none of these can predict on data it was not fitted on
is noise: the encoder noise differentiated twice, torque-sensor noise, jitter. This is taken
from the residual itself, so a closed loop whose logged torque is full of controller noise (the
command reacts to every encoder tick) does not inflate it.

The floor is never taken below what the log's torque channel resolves (TORQUE_RESOLUTION).

Tests, on the held-out tail of the log:
  gain share    the candidate removes at least `min_gain` of the weighted residual
  reduction     and at least `min_reduction` of the RMS on the joints it touches
  snr           the RMS it explains is at least `min_snr` x the noise floor left after it
                (1x for an effect that removes `large_reduction` of its joints' residual)
  consistency   what it removes on the tail is at least `min_consistency` of what it removes on
                the part it was fitted on: a fit to noise removes some of the train part and
                nothing (or less than nothing) of the tail
A fit whose parameters rest on a physical bound (a mass at its floor) explains nothing
physical and is rejected too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from .effects import bodies, sensor
from .effects.base import Fit, weighted_sse

FOLDS = 5
BLOCKS = 20      # contiguous blocks, dealt to the folds in turn
RIDGE = 1e-4     # relative ridge of the nuisance regressions
# a prediction whose energy per sample on the fitted part is below this share of the tail's
# does not act on the fitted part (generalisation)
INACTIVE = 1e-3
# The smallest noise floor, as a share of the joint's effort limit: a drive's torque (its
# current sense, or a joint torque sensor) is read over ±effort with 16-17 bits, steps of
# 1.5-3e-5 of the effort and an RMS of 4-9e-6. A noise-free log (a simulator's, with no
# encoder or torque noise) has a floor far below that, down to its integrator's own structure,
# and a fit to that structure passed every relative test: on second-plant iiwa logs with no
# effect and no noise, frictions and armatures of 1e-5 to 1e-4 N·m on the wrists.
TORQUE_RESOLUTION = 1e-5


@dataclass(frozen=True)
class Gate:
    """Thresholds a candidate must pass to become a finding."""

    min_gain: float = 0.02
    min_reduction: float = 0.12
    min_snr: float = 1.5
    min_consistency: float = 0.5
    # an effect that removes this much of its joints' residual needs only SNR 1: the floor
    # is estimated after it, and whatever its model leaves (a play's imperfect take-up) counts
    # as floor there
    large_reduction: float = 0.4


@dataclass
class Verdict:
    """How a fitted candidate fared against the gate, with the numbers behind it."""

    passed: bool
    share: float
    reduction: float
    snr: float
    consistency: float
    before: float
    after: float
    affected: np.ndarray
    floor: np.ndarray
    reasons: list = field(default_factory=list)


def nuisance_basis(ctx) -> list[np.ndarray]:
    """Per fitted joint, the (N, p) regressors of the flexible nuisance model."""
    def build():
        n = ctx.n
        rate_of_id = np.gradient(ctx.base_id(), 1.0 / ctx.data.rate, axis=0)  # delay-shaped
        shared = [bodies.tilt_phi(ctx)[:, :, k] for k in range(2)]
        shared += [bodies.link_mass_phi(ctx, link)[:, :, 0] for link, _ in ctx.links]
        payload, _ = bodies.payload_phi(ctx)
        shared += [payload[:, :, k] for k in range(payload.shape[2])]
        shared += [sensor.shift_regressor(ctx, i, np.ones(n), np.zeros(n), np.zeros(n))
                   for i in range(len(ctx.idx))]
        out = []
        for j in range(len(ctx.idx)):
            v = ctx.fine_signal("dq_light", j)
            # no column of the logged torque itself: r = tau - ID, so tau and the ID-shaped
            # columns together would rebuild the torque noise and hide it
            own = [np.ones(n), ctx.like_data(np.tanh(v / 0.01)), ctx.like_data(np.tanh(v / 0.05)),
                   ctx.data.dq[:, j], ctx.data.ddq[:, j], rate_of_id[:, j]]
            cols = np.column_stack(own + [s[:, j] for s in shared])
            scale = np.linalg.norm(cols, axis=0)
            out.append(cols[:, scale > 1e-12 * max(scale.max(), 1e-300)])
        return out
    return ctx.cached("nuisance_basis", build)


def _fold_operators(ctx):
    """Per joint: the normalised basis and, per fold, the Cholesky factor of the
    ridge-regularised normal equations of the samples outside it, computed once; and the
    contiguous blocks, each as a slice and its fold. A fold is every FOLDS-th of BLOCKS
    contiguous blocks, so that each fit spans the whole log and predicts its fold by
    interpolation, not by extrapolating a poorly excited trajectory."""
    def build():
        n = ctx.n
        block = np.minimum((np.arange(n) * BLOCKS) // n, BLOCKS - 1)
        starts = np.searchsorted(block, np.arange(BLOCKS))
        ends = np.append(starts[1:], n)
        blocks = [(slice(int(a), int(b)), k % FOLDS) for k, (a, b) in enumerate(zip(starts, ends))]
        out = []
        for a in nuisance_basis(ctx):
            a = a / np.linalg.norm(a, axis=0)
            per_fold = []
            for f in range(FOLDS):
                keep = block % FOLDS != f
                gram = a[keep].T @ a[keep]
                gram[np.diag_indices_from(gram)] += RIDGE * np.trace(gram) / len(gram)
                per_fold.append(cho_factor(gram))
            out.append((a, per_fold))
        return out, blocks
    return ctx.cached("nuisance_folds", build)


def noise_floor(r: np.ndarray, ctx) -> np.ndarray:
    """Per fitted joint, the RMS [N·m] of `r` that the nuisance model cannot predict out of
    fold (contiguous folds, each predicted by a fit on the others)."""
    operators, blocks = _fold_operators(ctx)
    out = np.empty(r.shape[1])
    for j, (a, per_fold) in enumerate(operators):
        # aᵀr over the samples outside a fold, summed from contiguous blocks (no copies)
        parts = [(s, f, a[s].T @ r[s, j]) for s, f in blocks]
        total = sum(p for _, _, p in parts)
        coefs = [cho_solve(factor, total - sum(p for _, g, p in parts if g == f))
                 for f, factor in enumerate(per_fold)]
        sq = sum(float(((r[s, j] - a[s] @ coefs[f]) ** 2).sum()) for s, f, _ in parts)
        # a nuisance model can only remove residual: where its out-of-fold predictions are
        # worse than none (a collinear basis on a poor excitation), the residual itself bounds
        # the floor
        out[j] = min(np.sqrt(sq / r.shape[0]), np.sqrt(np.mean(r[:, j] ** 2)))
    return np.maximum(out, 1e-9 if ctx.resolution is None else ctx.resolution)


def affected_joints(pred: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Fitted joints on which a prediction is material (at least 10% of its largest, in units
    of each joint's noise floor)."""
    size = np.sqrt(np.mean(pred ** 2, axis=0) * w)
    return size >= 0.1 * size.max() if size.max() > 0 else np.zeros(len(size), bool)


def generalisation(r, pred, w, train) -> float:
    """Share of the held-out residual removed over the share of the train residual removed.

    A candidate that does not act on the part it was fitted on (a torque limit that only the
    tail's peaks reach: its prediction there is zero) has nothing to overfit there: its
    parameters rest on the fitted part and its prediction on the tail is out of sample by
    construction. The ratio has no power then, and the tail's own tests judge it: 1 if it
    removes some of the tail, else 0."""
    def share(mask):
        base = weighted_sse(r, w, mask)
        return (base - weighted_sse(r - pred, w, mask)) / (base + 1e-300)
    held = share(~train)
    # per-sample weighted energy of the prediction on each part
    on_fit = weighted_sse(pred, w, train) / max(int(train.sum()), 1)
    on_tail = weighted_sse(pred, w, ~train) / max(int((~train).sum()), 1)
    if on_fit <= INACTIVE * on_tail:
        return 1.0 if held > 0 else 0.0
    fitted = share(train)
    return float(held / fitted) if fitted > 0 else 0.0


def _rms(x) -> float:
    return float(np.sqrt(np.mean(x ** 2))) if x.size else 0.0


def judge(r: np.ndarray, fit: Fit, ctx, gate: Gate) -> Verdict:
    """Test a fitted candidate on the held-out tail. Its shares are weighted by the noise
    floor left after it, where that is lower than the search's: a joint whose residual no
    nuisance regressor could predict (a clipped torque) had its floor, and so its weight,
    inflated by the very effect this candidate explains."""
    test = ~ctx.train
    pred = fit.pred
    floor = noise_floor(r - pred, ctx)
    w = 1.0 / np.minimum(1.0 / np.sqrt(ctx.weights), floor) ** 2
    base = weighted_sse(r, w, test)
    share = (base - weighted_sse(r - pred, w, test)) / (base + 1e-300)
    aff = affected_joints(pred, w)
    before = _rms(r[test][:, aff])
    after = _rms((r - pred)[test][:, aff])
    reduction = 1 - after / before if before > 0 else 0.0
    norm_before = np.mean((r[test][:, aff] / floor[aff]) ** 2) if aff.any() else 0.0
    norm_after = np.mean(((r - pred)[test][:, aff] / floor[aff]) ** 2) if aff.any() else 0.0
    snr = float(np.sqrt(max(norm_before - norm_after, 0.0)))
    z = generalisation(r, pred, w, ctx.train)
    reasons = []
    if share < gate.min_gain:
        reasons.append(f"removes {share:.1%} of the residual (< {gate.min_gain:.0%})")
    if reduction < gate.min_reduction:
        reasons.append(f"reduction {reduction:.0%} on its joints (< {gate.min_reduction:.0%})")
    need = 1.0 if reduction >= gate.large_reduction else gate.min_snr
    if snr < need:
        reasons.append(f"explains {snr:.2g}x the noise floor (< {need:g})")
    if z < gate.min_consistency:
        reasons.append(f"does not generalise: removes {z:.0%} as much of the held-out tail as "
                       f"of the part it was fitted on (< {gate.min_consistency:.0%})")
    if fit.bound:
        reasons.append(f"the best physical fit sits at a bound ({fit.bound})")
    return Verdict(not reasons, float(share), float(reduction), snr, z, before, after, aff,
                   floor, reasons)

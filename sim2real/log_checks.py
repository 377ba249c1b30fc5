"""A read log against the robot model: values that are numbers but cannot be right.

Each check names the likely cause so that a wrong unit or a broken sensor is not mistaken for a
physical effect:
  arm joints missing from the log             their angles shape every joint's dynamics
  positions far outside the joint limits     degrees instead of radians, or an offset
  a sample far off, its neighbours agreeing   a glitch of the sensor or the export (replaced
                                             by the line between its neighbours, a warning)
  jumps of about 2π between samples          an encoder wrap-around (unwrapped, with a warning)
  a torque column stuck at one value         a dead sensor or an unfilled column (the joint is
                                             left out of the fit; every joint: an error)
"""

from __future__ import annotations

import numpy as np

from .log_io import LogError, TrajectoryLog

SLACK = 0.05          # [rad] outside a limit by less than this is the controller's overshoot
FAR = 0.5             # [rad] outside by more than this is not a physical position
# A glitch: up to SPIKE_RUN samples that step away by more than SPIKE_RATIO times the column's
# usual step (its 99th percentile, or a thousandth of its range when it mostly stands still)
# and back, to within SPIKE_RETURN of the excursion. Motion, a torque step (backlash taking up)
# or a wrap-around does not come back; noise never steps 20 times its 99th percentile.
SPIKE_RATIO = 20.0
SPIKE_RUN = 3
SPIKE_RETURN = 0.1


def _spikes(x: np.ndarray) -> list[tuple[int, int]]:
    """(first, after) index ranges of the glitches in x (see SPIKE_RATIO)."""
    d = np.abs(np.diff(x))
    if not d.size:
        return []
    threshold = SPIKE_RATIO * max(float(np.percentile(d, 99)), 1e-3 * float(np.ptp(x)), 1e-12)
    spans, k_next = [], 0
    for k in np.flatnonzero(d > threshold):
        start = int(k) + 1            # the first sample of the excursion
        if start < k_next or start < 1:
            continue
        for run in range(1, SPIKE_RUN + 1):
            after = start + run       # the first sample back
            if after >= len(x):
                break
            base = np.linspace(x[start - 1], x[after], run + 2)[1:-1]
            off = x[start:after] - base
            height = float(np.abs(off).min())
            if (height > threshold and (np.all(off > 0) or np.all(off < 0))
                    and abs(x[after] - x[start - 1]) <= SPIKE_RETURN * height):
                spans.append((start, after))
                k_next = after
                break
    return spans


def remove_spikes(traj: TrajectoryLog) -> list[str]:
    """Replace glitches in q, dq and tau in place by the line between the samples beside them;
    warnings naming the column, the count and the first. One wrong sample (an encoder read of
    100 rad, a torque of 5000 N·m) otherwise dominates the filtered derivatives and the noise
    floor, and hid a 2 N·m friction on a 6 s log."""
    notes = []
    for fld in ("q", "dq", "tau"):
        block = getattr(traj, fld)
        if block is None:
            continue
        for i, name in enumerate(traj.joint_names):
            x = block[:, i]
            spans = _spikes(x)
            if not spans:
                continue
            start, after = spans[0]
            first, around = float(x[start]), 0.5 * float(x[start - 1] + x[after])
            for start_, after_ in spans:
                x[start_:after_] = np.linspace(x[start_ - 1], x[after_],
                                               after_ - start_ + 2)[1:-1]
            count = sum(a - s for s, a in spans)
            notes.append(f"{name}.{fld}: {count} sample{'s' if count > 1 else ''} far off "
                         f"{'their' if count > 1 else 'its'} neighbours (first at data row "
                         f"{start + 1}: {first:.4g}, where the samples beside it read "
                         f"{around:.4g}) replaced by the line between them: a glitch of the "
                         "sensor or of the export")
    return notes


def unwrap_jumps(traj: TrajectoryLog, limits: dict) -> list[str]:
    """Undo 2π wrap-arounds in q in place, the whole turn chosen to fit the joint's limits
    (`limits`: name -> (lower, upper)); warnings naming the joints and first rows."""
    notes = []
    for i, name in enumerate(traj.joint_names):
        q = traj.q[:, i]
        jumps = np.flatnonzero(np.abs(np.diff(q)) > np.pi)
        if not len(jumps):
            continue
        size = float(np.abs(np.diff(q))[jumps].mean())
        q = np.unwrap(q)
        lo, hi = limits.get(name, (-np.inf, np.inf))
        if np.isfinite(lo) and np.isfinite(hi):
            # the unwrapped angle keeps the first sample's turn: take the turn that fits
            turns = np.round((0.5 * (lo + hi) - 0.5 * (q.min() + q.max())) / (2 * np.pi))
            q = q + 2 * np.pi * turns
        traj.q[:, i] = q
        notes.append(f"q of {name} jumps by {size:.3g} rad at data row {jumps[0] + 2} "
                     f"({len(jumps)} jumps): an encoder wrap-around at ±π; the column was "
                     "unwrapped")
    return notes


def _cause(q: np.ndarray, lo: float, hi: float) -> str:
    """The likeliest reason positions lie outside [lo, hi]."""
    rad = np.deg2rad(q)
    if np.all((rad >= lo - SLACK) & (rad <= hi + SLACK)) and np.abs(q).max() > np.pi:
        return "the values look like degrees (in radians they fit the limits)"
    if np.ptp(q) <= (hi - lo) + SLACK:
        shift = q.min() - lo if q.min() < lo else q.max() - hi
        return (f"the range fits the limits once shifted by {-shift:.3g} rad: an encoder "
                "offset or a different zero")
    return "the range is wider than the joint allows: a unit, a sign or a mapping error"


def check_against_model(traj: TrajectoryLog, model) -> tuple[list, list]:
    """(warnings, joints whose torque cannot be used) for a log of `model` (a RobotModel).
    Raises LogError for arm joints missing from the log, positions far outside the limits or
    a torque channel that is constant on every joint."""
    joint_names = list(model.joint_names)
    lower, upper = model.lower, model.upper
    missing = [j.name for j in model.joints if j.type in ("revolute", "continuous")
               and j.name not in traj.joint_names]
    if missing:
        # their angles set the inertia and gravity every logged joint sees: holding them at
        # zero in the model while the robot moved them explains nothing and fits anything
        raise LogError(f"the log has no positions for the arm joints {', '.join(missing)}; "
                       "the dynamics of every logged joint depend on them. Log q (and tau) "
                       "for every arm joint; a joint held still still needs its q")
    warnings = remove_spikes(traj)  # before the wrap-arounds: a glitch is no turn
    warnings += unwrap_jumps(traj, {n: (float(lower[k]), float(upper[k]))
                                    for k, n in enumerate(joint_names)})
    problems = []
    for i, name in enumerate(traj.joint_names):
        k = joint_names.index(name)
        lo, hi = float(lower[k]), float(upper[k])
        if not (np.isfinite(lo) and np.isfinite(hi)):
            continue
        q = traj.q[:, i]
        excess = max(lo - q.min(), q.max() - hi, 0.0)
        if excess <= SLACK:
            continue
        where = int(np.argmax(np.maximum(lo - q, q - hi)))
        text = (f"{name}.q leaves its limits [{lo:.3g}, {hi:.3g}] rad by {excess:.3g} rad "
                f"(q={q[where]:.4g} at data row {where + 1}); {_cause(q, lo, hi)}")
        if excess > FAR:
            problems.append(text)
        else:
            warnings.append(text)
    if problems:
        raise LogError("; ".join(problems) + ". Fix the units or offsets of the log; a "
                       "diagnosis of these positions would be meaningless")
    stuck = []
    for i, name in enumerate(traj.joint_names):
        tau = traj.tau[:, i]
        if np.ptp(tau) <= 1e-9 * max(1.0, float(np.abs(tau).max())):
            stuck.append(name)
            warnings.append(f"{name}.tau is constant ({tau[0]:.4g} N·m over the whole log): a "
                            "dead torque sensor or an unfilled column; the joint is left out "
                            "of the fit")
    if len(stuck) == len(traj.joint_names):
        raise LogError(f"tau is constant on every logged joint ({', '.join(stuck)}; e.g. "
                       f"{traj.tau[0, 0]:.4g} N·m): a dead torque sensor or unfilled columns; "
                       "nothing can be identified without torques")
    return warnings, stuck

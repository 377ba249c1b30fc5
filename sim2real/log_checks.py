"""A read log against the robot model: values that are numbers but cannot be right.

Each check names the likely cause so that a wrong unit or a broken sensor is not mistaken for a
physical effect:
  arm joints missing from the log             their angles shape every joint's dynamics
  positions far outside the joint limits     degrees instead of radians, or an offset
  jumps of about 2π between samples          an encoder wrap-around (unwrapped, with a warning)
  a torque column stuck at one value         a dead sensor or an unfilled column (the joint is
                                             left out of the fit; every joint: an error)
"""

from __future__ import annotations

import numpy as np

from .log_io import LogError, TrajectoryLog

SLACK = 0.05          # [rad] outside a limit by less than this is the controller's overshoot
FAR = 0.5             # [rad] outside by more than this is not a physical position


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
    warnings = unwrap_jumps(traj, {n: (float(lower[k]), float(upper[k]))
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

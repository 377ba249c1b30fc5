"""Trajectory logs in CSV: `time`, then per joint `<joint>.q`, optional `<joint>.dq`,
`<joint>.tau`, optional `<joint>.q_des` / `<joint>.dq_des`. Lines starting with `#` are comments.

Reading validates against the robot model and collects every problem: fatal ones raise
`LogError` (listing all of them), the others become warnings that the report carries.
"""

from __future__ import annotations

import csv
import io
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physics_bridge.errors import PhysicsBridgeError

log = logging.getLogger(__name__)

FIELDS = ("q", "dq", "tau", "q_des", "dq_des")
MIN_DURATION = 2.0      # [s] below this no effect can be separated from noise
MIN_SAMPLES = 200


class LogError(PhysicsBridgeError):
    """A trajectory log that cannot be diagnosed; the message lists every problem found."""


@dataclass
class TrajectoryLog:
    """A robot log. time (N,) in [s]; each array (N, n_logged) in logged-joint order;
    dq, q_des, dq_des may be None. `warnings` are non-fatal problems found on reading."""

    time: np.ndarray
    joint_names: tuple[str, ...]
    q: np.ndarray
    tau: np.ndarray
    dq: np.ndarray | None = None
    q_des: np.ndarray | None = None
    dq_des: np.ndarray | None = None
    comments: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0]) if len(self.time) else 0.0

    def __len__(self) -> int:
        return len(self.time)


def write_log(path, trajectory: TrajectoryLog, comments=()) -> Path:
    """Write a log in the CSV format above (comments first, `%.9g` precision)."""
    path = Path(path)
    cols, data = ["time"], [trajectory.time]
    for i, name in enumerate(trajectory.joint_names):
        for f in FIELDS:
            arr = getattr(trajectory, f)
            if arr is not None:
                cols.append(f"{name}.{f}")
                data.append(arr[:, i])
    table = np.column_stack(data)
    with path.open("w", newline="") as fh:
        for c in list(trajectory.comments) + list(comments):
            fh.write(f"# {c}\n")
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, table, delimiter=",", fmt="%.9g")
    return path


def _read_table(path: Path):
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise LogError(f"{path}: cannot read log: {exc}") from None
    comments, body = [], []
    for line in text.splitlines():
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            comments.append(s.lstrip("#").strip())
        else:
            body.append(line)
    if not body:
        raise LogError(f"{path}: the log has no header line and no data")
    reader = csv.reader(io.StringIO("\n".join(body)))
    header = [h.strip() for h in next(reader)]
    rows = list(reader)
    return comments, header, rows


def read_log(path, joint_names, effort_limits=None) -> TrajectoryLog:
    """Read and validate a CSV log for a model with movable joints `joint_names`.

    Raises LogError listing every fatal problem: missing `time`, unknown joint names, a joint
    with q but no tau, NaN or non-numeric values, non-monotonic time, too few samples.
    """
    path = Path(path)
    if not path.is_file():
        raise LogError(f"{path}: log file not found")
    if path.suffix.lower() == ".parquet":
        raise LogError(f"{path}: Parquet logs are not supported; export the log to CSV")
    comments, header, rows = _read_table(path)
    problems, warnings = [], []
    if "time" not in header:
        problems.append(f"no 'time' column (header: {', '.join(header[:8])}...)")
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if header.count(h) > 1})
        problems.append(f"duplicate columns {dup}")
    logged: dict[str, dict[str, int]] = {}
    for i, col in enumerate(header):
        if col == "time":
            continue
        joint, dot, fld = col.rpartition(".")
        if not dot or fld not in FIELDS:
            problems.append(f"column {col!r} is not '<joint>.<{'|'.join(FIELDS)}>'")
            continue
        if joint not in joint_names:
            problems.append(f"unknown joint {joint!r} in column {col!r}; the model's joints "
                            f"are: {', '.join(joint_names)}")
            continue
        logged.setdefault(joint, {})[fld] = i
    for joint, cols in logged.items():
        for need in ("q", "tau"):
            if need not in cols:
                problems.append(f"joint {joint!r} has no '{joint}.{need}' column; "
                                f"the diagnosis needs q and tau for every logged joint")
    if not logged and not problems:
        problems.append("no joint columns found")
    try:
        data = np.array([[float(v) if v.strip() else np.nan for v in r] for r in rows],
                        dtype=float) if rows else np.zeros((0, len(header)))
    except ValueError as exc:
        raise LogError(f"{path}: non-numeric value in the data: {exc}") from None
    if data.ndim != 2 or (len(rows) and data.shape[1] != len(header)):
        raise LogError(f"{path}: rows have a different number of fields than the header "
                       f"({len(header)})")
    if problems:
        raise LogError(f"{path}: " + "; ".join(problems))

    names = tuple(n for n in joint_names if n in logged)
    t = data[:, header.index("time")]
    bad = ~np.isfinite(data)
    if bad.any():
        cols = sorted({header[j] for j in np.flatnonzero(bad.any(axis=0))})
        rows_bad = np.flatnonzero(bad.any(axis=1))
        raise LogError(f"{path}: NaN or empty values in {len(rows_bad)} rows (first at data "
                       f"row {rows_bad[0] + 1}) in columns {', '.join(cols)}; "
                       "drop or interpolate those rows")
    if len(t) < MIN_SAMPLES:
        raise LogError(f"{path}: only {len(t)} samples; at least {MIN_SAMPLES} are needed")
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.flatnonzero(dt <= 0)[0])
        raise LogError(f"{path}: time is not strictly increasing at data row {k + 2} "
                       f"(t={t[k]:.6f} then {t[k + 1]:.6f}); sort the log and remove "
                       "duplicate samples")
    if t[-1] - t[0] < MIN_DURATION:
        raise LogError(f"{path}: the log lasts {t[-1] - t[0]:.2f} s; at least "
                       f"{MIN_DURATION} s are needed to identify an effect")
    med = float(np.median(dt))
    jitter = float(np.std(dt) / med)
    if jitter > 0.05:
        warnings.append(f"time stamps are jittered (std/median of dt = {jitter:.2f}); "
                        "the log is resampled to a uniform grid")
    if dt.max() > 20 * med:
        warnings.append(f"the log has a gap of {dt.max():.3f} s at t={t[int(np.argmax(dt))]:.3f} s")

    def block(fld):
        if not all(fld in logged[n] for n in names):
            return None
        return np.column_stack([data[:, logged[n][fld]] for n in names])

    traj = TrajectoryLog(time=t, joint_names=names, q=block("q"), tau=block("tau"),
                         dq=block("dq"), q_des=block("q_des"), dq_des=block("dq_des"),
                         comments=comments, warnings=warnings)
    absent = [n for n in joint_names if n not in logged]
    if absent:
        warnings.append(f"joints absent from the log are held at zero: {', '.join(absent)}")
    if traj.dq is None:
        warnings.append("no dq columns: velocities are computed from q")
    span = np.ptp(traj.q, axis=0)
    still = [n for n, s in zip(names, span) if s < 0.05]
    if still:
        warnings.append(f"joints that barely move (range < 0.05 rad): {', '.join(still)}; "
                        "effects on them cannot be identified")
    if effort_limits is not None:
        lim = np.asarray(effort_limits, dtype=float)
        over = [n for i, n in enumerate(names)
                if np.isfinite(lim[joint_names.index(n)])
                and np.abs(traj.tau[:, i]).max() > 1.5 * lim[joint_names.index(n)]]
        if over:
            warnings.append(f"tau exceeds 1.5x the model's effort limit on: {', '.join(over)}")
    for w in warnings:
        log.warning("%s: %s", path.name, w)
    return traj

"""Trajectory logs in CSV: `time`, then per joint `<joint>.q`, optional `<joint>.dq`,
`<joint>.tau`, optional `<joint>.q_des` / `<joint>.dq_des`. Lines starting with `#` are comments.

Reading validates the table and collects every problem: fatal ones raise `LogError` (listing
all of them, with the row and column where one is known), the others become warnings that the
report carries. Spreadsheet exports are accepted as they come: a UTF-8 byte-order mark, `;`
separators with decimal commas, a truncated last row, and time stamps in milliseconds,
microseconds or nanoseconds (detected from the column name or the sample rate).

Large logs are parsed in blocks of lines by numpy's C reader, keeping only the columns the
diagnosis uses, so that memory stays near the size of those float arrays.
"""

from __future__ import annotations

import logging
import operator
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physics_bridge.errors import PhysicsBridgeError

log = logging.getLogger(__name__)

FIELDS = ("q", "dq", "tau", "q_des", "dq_des")
READ_FIELDS = ("q", "dq", "tau")   # what the diagnosis uses; the desired values are skipped
MIN_DURATION = 2.0      # [s] below this no effect can be separated from noise
MIN_SAMPLES = 200
MIN_RATE = 50.0         # [Hz] the analysis filter passes 8 Hz; below this nothing is left
BLOCK_BYTES = 4_000_000  # text parsed per block
MAX_RATE = 20_000.0     # [Hz] above this a unit guess is not a robot log
# [rad, rad/s, N·m] no joint of an arm reads more: a larger number is a corrupt cell, and
# squares of 1e300 overflow in the fits
MAX_READING = 1e6
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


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


class _Progress:
    """Progress of a long read on stderr: a line every 10% when stderr is not a terminal (a
    CI log or a pipe), nothing for short files; terminals get the CLI's own progress bar."""

    def __init__(self, path: Path, total: int, callback=None):
        self.path, self.total, self.callback = path, max(total, 1), callback
        self.plain = callback is None and total > 20e6 and not sys.stderr.isatty()
        self.next = 0.1

    def __call__(self, done: int, rows: int) -> None:
        frac = done / self.total
        if self.callback is not None:
            self.callback(frac, rows)
        elif self.plain and frac >= self.next:
            print(f"reading {self.path.name}: {frac:.0%} ({rows} rows)", file=sys.stderr,
                  flush=True)
            self.next = np.floor(frac * 10) / 10 + 0.1


def _shown(name: str, limit: int = 60) -> str:
    """A header name as a message quotes it: a 50 MB name is not echoed whole."""
    return repr(name) if len(name) <= limit else f"{name[:limit]!r}... ({len(name)} characters)"


def _open_text(path: Path):
    """The file as text, with the encoding problems spreadsheets cause turned into errors."""
    try:
        head = path.open("rb").read(4)
    except OSError as exc:
        raise LogError(f"{path}: cannot read log: {exc}") from None
    for magic, kind, undo in ((b"\x1f\x8b", "gzip-compressed", "gunzip it"),
                              (b"PK\x03\x04", "a zip archive (or an .xlsx workbook)",
                               "unzip it, or export the sheet to CSV"),
                              (b"BZh", "bzip2-compressed", "bunzip2 it")):
        if head.startswith(magic):
            raise LogError(f"{path}: the file is {kind}, not CSV text; {undo} and give the "
                           "CSV")
    if head[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise LogError(f"{path}: the file is UTF-16 text (Excel's 'Unicode text'); save it as "
                       "'CSV UTF-8' or plain CSV")
    # utf-8-sig drops the byte-order mark Excel writes before the first header name
    return path.open("r", encoding="utf-8-sig", errors="strict", newline="")


def _header(fh, path: Path):
    """(comments, header names, delimiter, decimal comma, line number of the header)."""
    comments, lineno = [], 0
    for line in fh:
        lineno += 1
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            comments.append(s.lstrip("#").strip())
            continue
        counts = {d: s.count(d) for d in (",", ";", "\t")}
        delim = max(counts, key=counts.get)
        if counts[delim] == 0:
            raise LogError(f"{path}: line {lineno}: the header {s[:60]!r} has a single column; "
                           "columns must be separated by ',' (or ';' / tab)")
        return comments, [h.strip().strip('"') for h in s.split(delim)], delim, lineno
    raise LogError(f"{path}: the log has no header line and no data")


def _time_column(header) -> tuple[int | None, float | None]:
    """Index of the time column and its unit scale from the name (None: unit not stated)."""
    for i, h in enumerate(header):
        m = re.fullmatch(r"(?i)(time|t|timestamp)(?:\s*[\[(_ ]\s*(s|ms|us|µs|ns)\s*[\])]?)?", h)
        if m:
            unit = (m.group(2) or "").lower().replace("µ", "u")
            return i, TIME_UNITS.get(unit) if unit else None
    return None, None


def _parse_block(lines, delim, decimal_comma, ncols, usecols, first_row, path, header,
                 last_block):
    """Parse a block of data lines with numpy's C reader; on failure, find the line and field
    that broke it. Returns (array, warning or None)."""
    if decimal_comma:
        lines = [s.replace(",", ".") for s in lines]
    try:
        arr = np.loadtxt(lines, delimiter=delim, usecols=usecols, ndmin=2, comments="#",
                         dtype=float, quotechar='"')
        # every line with the header's field count (the usual case) needs no per-line filter
        if set(map(operator.methodcaller("count", delim), lines)) != {ncols - 1}:
            widths = {s.count(delim) for s in lines
                      if s.strip() and not s.lstrip().startswith("#")}
            if widths and widths != {ncols - 1}:
                raise ValueError("field count")
        return arr, None
    except ValueError:
        pass
    rows, warning = [], None
    data_row = first_row
    for k, line in enumerate(lines):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        data_row += 1
        parts = s.split(delim)
        if len(parts) != ncols:
            is_last = last_block and all(not x.strip() or x.lstrip().startswith("#")
                                         for x in lines[k + 1:])
            if is_last and len(parts) < ncols:
                warning = (f"data row {data_row} (the last) has {len(parts)} of {ncols} fields: "
                           "the file looks truncated; that row was dropped")
                break
            raise LogError(f"{path}: data row {data_row} has {len(parts)} fields, the header "
                           f"has {ncols}" + (" (a truncated row in the middle of the file?)"
                                             if len(parts) < ncols else
                                             " (a separator inside a value?)"))
        values = []
        for c in usecols:
            v = parts[c].strip().strip('"')
            if not v:
                values.append(np.nan)
                continue
            try:
                values.append(float(v))
            except ValueError:
                hint = (" (a decimal comma? the separator is ',')" if re.fullmatch(
                    r"-?\d+,\d+([eE][-+]?\d+)?", v) else "")
                raise LogError(f"{path}: data row {data_row}, column {header[c]!r}: "
                               f"{v[:30]!r} is not a number{hint}") from None
        rows.append(values)
    return np.array(rows, dtype=float).reshape(-1, len(usecols)), warning


def _read_table(path: Path, wanted, progress=None):
    """(comments, header, {column name: values}, warnings) for the `wanted(header)` columns."""
    total = path.stat().st_size
    warnings = []
    with _open_text(path) as fh:
        try:
            comments, header, delim, header_line = _header(fh, path)
            first = fh.readline()
            while first and (not first.strip() or first.lstrip().startswith("#")):
                first = fh.readline()
            # a comma between digits is a decimal comma wherever it is not the separator (a
            # German Excel writes ';', other exports a tab)
            decimal_comma = delim != "," and bool(re.search(r"\d,\d", first))
            if delim != ",":
                warnings.append(f"columns are separated by {delim!r}" + (
                    " with decimal commas" if decimal_comma else "") + "; read as such")
            cols = wanted(header)
            usecols = sorted(set(cols.values()))
            report = _Progress(path, total, progress)
            blocks, row, done = [], 0, 0
            chunk = ([first] if first else []) + fh.readlines(BLOCK_BYTES)
            while chunk:
                following = fh.readlines(BLOCK_BYTES)  # read ahead: is this the last?
                done += sum(len(s) for s in chunk)
                arr, warning = _parse_block(chunk, delim, decimal_comma, len(header), usecols,
                                            row, path, header, not following)
                if warning:
                    warnings.append(warning)
                blocks.append(arr)
                row += len(arr)
                report(done, row)
                chunk = following
        except UnicodeDecodeError as exc:
            raise LogError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start}); save "
                           "the log as CSV UTF-8") from None
    data = np.concatenate(blocks) if blocks else np.zeros((0, len(usecols)))
    position = {c: k for k, c in enumerate(usecols)}
    return comments, header, {name: data[:, position[i]] for name, i in cols.items()}, warnings


def read_log(path, joint_names, effort_limits=None, progress=None) -> TrajectoryLog:
    """Read and validate a CSV log for a model with movable joints `joint_names`.

    Raises LogError listing every fatal problem: missing `time`, unknown joint names, a joint
    with q but no tau, NaN or non-numeric values (with their row and column), non-monotonic
    time, too few samples, a sample rate that cannot be used. `progress(fraction, rows)` is
    called while a large file is read.
    """
    path = Path(path)
    if path.is_dir():
        raise LogError(f"{path}: is a folder; give the log's CSV file")
    if path.exists() and not path.is_file():
        raise LogError(f"{path}: is not a regular file (a pipe, a socket or a device); save the "
                       "log to a CSV file and give that")
    if not path.is_file():
        raise LogError(f"{path}: log file not found")
    if path.suffix.lower() in (".parquet", ".xlsx", ".xls"):
        raise LogError(f"{path}: {path.suffix} logs are not supported; export the log to CSV")
    joint_names = list(joint_names)
    problems: list[str] = []
    layout: dict = {}

    def wanted(header):
        if len(set(header)) != len(header):
            dup = sorted({h for h in header if header.count(h) > 1})
            problems.append(f"duplicate columns {dup}")
        ti, unit = _time_column(header)
        layout["unit"] = unit
        if ti is None:
            problems.append(f"no 'time' column (header: {', '.join(header[:8])}...)")
        logged: dict[str, dict[str, int]] = {}
        unknown: dict[str, str] = {}
        for i, col in enumerate(header):
            if i == ti:
                continue
            joint, dot, fld = col.rpartition(".")
            if not dot or fld not in FIELDS:
                problems.append(f"column {_shown(col)} is not "
                                f"'<joint>.<{'|'.join(FIELDS)}>'")
                continue
            if joint not in joint_names:
                unknown.setdefault(joint, col)
                continue
            logged.setdefault(joint, {})[fld] = i
        if unknown:
            names = list(unknown)
            shown = ", ".join(f"{_shown(j)} (column {_shown(unknown[j])})" for j in names[:4])
            more = f" and {len(names) - 4} more" if len(names) > 4 else ""
            hint = "; is the log from another robot?" if not logged else ""
            problems.append(f"unknown joint{'s' if len(names) > 1 else ''} {shown}{more}; the "
                            f"model's joints are: {', '.join(joint_names)}{hint}")
        for joint, cols in logged.items():
            for need in ("q", "tau"):
                if need not in cols:
                    problems.append(f"joint {joint!r} has no '{joint}.{need}' column; "
                                    f"the diagnosis needs q and tau for every logged joint")
        if not logged and not problems:
            problems.append("no joint columns found")
        if problems:
            raise LogError(f"{path}: " + "; ".join(problems))
        layout["logged"] = logged
        out = {"time": ti}
        for joint, cols in logged.items():
            for fld, i in cols.items():
                if fld in READ_FIELDS:
                    out[f"{joint}.{fld}"] = i
        return out

    comments, header, columns, warnings = _read_table(path, wanted, progress)
    logged = layout["logged"]
    names = tuple(n for n in joint_names if n in logged)
    t = columns["time"]
    # column by column: a copy of the whole table would double the reader's peak memory
    bad_cols = [k for k, v in columns.items() if not np.isfinite(v).all()]
    if bad_cols:
        bad_rows = np.zeros(len(t), dtype=bool)
        for k in bad_cols:
            bad_rows |= ~np.isfinite(columns[k])
        rows_bad = np.flatnonzero(bad_rows)
        raise LogError(f"{path}: NaN, infinite or empty values in {len(rows_bad)} rows (first "
                       f"at data row {rows_bad[0] + 1}) in columns {', '.join(sorted(bad_cols))}; "
                       "drop or interpolate those rows")
    huge = [k for k, v in columns.items() if k != "time" and np.abs(v).max() > MAX_READING]
    if huge:
        k = huge[0]
        row = int(np.argmax(np.abs(columns[k]) > MAX_READING))
        raise LogError(f"{path}: {columns[k][row]:.4g} in column {k} at data row {row + 1}"
                       f"{f' (and in {len(huge) - 1} more columns)' if len(huge) > 1 else ''}"
                       f" is no reading of an arm joint (more than {MAX_READING:.0e}); fix or "
                       "drop that row")
    if len(t) < MIN_SAMPLES:
        raise LogError(f"{path}: only {len(t)} samples; at least {MIN_SAMPLES} are needed")
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.flatnonzero(dt <= 0)[0])
        raise LogError(f"{path}: time is not strictly increasing at data row {k + 2} "
                       f"(t={t[k]:.6f} then {t[k + 1]:.6f}); sort the log and remove "
                       "duplicate samples")
    t, note = _seconds(t, layout["unit"], path, header)
    if note:
        warnings.append(note)
    dt = np.diff(t)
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
        return np.column_stack([columns[f"{n}.{fld}"] for n in names])

    traj = TrajectoryLog(time=t, joint_names=names, q=block("q"), tau=block("tau"),
                         dq=block("dq"), comments=comments, warnings=warnings)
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


def _seconds(t: np.ndarray, unit: float | None, path: Path, header) -> tuple[np.ndarray, str]:
    """Time in seconds, from a stated unit or, failing that, from a plausible sample rate."""
    med = float(np.median(np.diff(t)))
    if unit is not None:
        return t * unit, ""
    if 1.0 / med >= MIN_RATE:
        return t, ""
    for name, scale in (("ms", 1e-3), ("us", 1e-6), ("ns", 1e-9)):
        rate = 1.0 / (med * scale)
        if MIN_RATE <= rate <= MAX_RATE:
            return ((t - t[0]) * scale,
                    f"time steps of {med:g} give {1 / med:.3g} Hz if read as seconds; read as "
                    f"{name} ({rate:.0f} Hz). Name the column 'time_{name}' to say so")
    raise LogError(f"{path}: the median time step is {med:g} (a {1 / med:.3g} Hz log if the "
                   f"time column is in seconds); the diagnosis needs at least {MIN_RATE:.0f} Hz. "
                   "Give the time in seconds (or name the column time_ms / time_us)")

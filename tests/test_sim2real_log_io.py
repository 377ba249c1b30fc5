"""Log format: round trip, and a clear error or warning for every kind of bad log."""

import numpy as np
import pytest

from sim2real.log_io import LogError, TrajectoryLog, read_log, write_log
from sim2real.signals import condition

JOINTS = ["j1", "j2", "j3"]


def _log(n=3000, dt=1e-3, rng=None):
    t = np.arange(n) * dt
    q = np.column_stack([0.3 * np.sin(2 * np.pi * 0.5 * t + k) for k in range(2)])
    return TrajectoryLog(time=t, joint_names=("j1", "j2"), q=q, tau=2 * q, dq=np.gradient(q, dt, axis=0))


def test_round_trip_keeps_values_to_9_digits(tmp_path):
    traj = _log()
    path = write_log(tmp_path / "a.csv", traj, comments=["made by a test"])
    back = read_log(path, JOINTS)
    assert back.joint_names == ("j1", "j2")
    np.testing.assert_allclose(back.q, traj.q, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(back.tau, traj.tau, rtol=1e-8, atol=1e-9)
    assert back.comments == ["made by a test"]
    assert any("held at zero: j3" in w for w in back.warnings)


def _write(tmp_path, header, rows):
    p = tmp_path / "bad.csv"
    p.write_text("# comment\n" + ",".join(header) + "\n" + "\n".join(",".join(map(str, r)) for r in rows))
    return p


def _rows(n=3000, dt=1e-3):
    return [[k * dt, 0.1 * np.sin(k * dt), 0.5] for k in range(n)]


@pytest.mark.parametrize("header,rows,message", [
    (["time", "elbow.q", "elbow.tau"], _rows(), "unknown joint 'elbow'"),
    (["time", "j1.q", "j1.dq"], _rows(), "has no 'j1.tau' column"),
    (["time", "j1.q", "j1.tau"], _rows()[:50], "at least 200 are needed"),
    (["time", "j1.q", "j1.tau"], _rows(1000), "at least 2.0 s"),
    (["j1.q", "j1.tau", "x"], _rows(), "no 'time' column"),
])
def test_bad_logs_raise_log_error_naming_the_problem(tmp_path, header, rows, message):
    with pytest.raises(LogError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_log(_write(tmp_path, header, rows), JOINTS)


def test_nan_and_non_monotonic_time_are_located(tmp_path):
    rows = _rows()
    rows[100][1] = float("nan")
    with pytest.raises(LogError, match="NaN, infinite or empty values in 1 rows .first at data "
                                       "row 101"):
        read_log(_write(tmp_path, ["time", "j1.q", "j1.tau"], rows), JOINTS)
    rows = _rows()
    rows[100][1] = float("inf")  # an overflowed sensor reading, named as such
    with pytest.raises(LogError, match="infinite"):
        read_log(_write(tmp_path, ["time", "j1.q", "j1.tau"], rows), JOINTS)
    rows = _rows()
    rows[500][0] = rows[498][0]
    with pytest.raises(LogError, match="not strictly increasing at data row 501"):
        read_log(_write(tmp_path, ["time", "j1.q", "j1.tau"], rows), JOINTS)


def test_jitter_and_missing_dq_are_warnings_and_resampling_recovers_derivatives(tmp_path):
    rng = np.random.default_rng(0)
    n = 5000
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, n))
    rows = [[tk, 0.4 * np.sin(2 * np.pi * 0.5 * tk), 1.0] for tk in t]
    traj = read_log(_write(tmp_path, ["time", "j1.q", "j1.tau"], rows), JOINTS)
    assert any("jittered" in w for w in traj.warnings)
    assert any("no dq columns" in w for w in traj.warnings)
    c = condition(traj, cutoff=8.0)
    w = 2 * np.pi * 0.5
    inner = slice(300, -300)
    np.testing.assert_allclose(c.dq[inner, 0], 0.4 * w * np.cos(w * c.t[inner]), atol=2e-3)
    np.testing.assert_allclose(c.ddq[inner, 0], -0.4 * w * w * np.sin(w * c.t[inner]), atol=1e-2)


def _write_text(tmp_path, text, name="log.csv", encoding="utf-8"):
    p = tmp_path / name
    p.write_bytes(text.encode(encoding))
    return p


def _csv_lines(n=3000, dt=1e-3, sep=",", decimal="."):
    rows = []
    for k in range(n):
        vals = [f"{k * dt:.6f}", f"{0.1 * np.sin(k * dt):.6f}", "0.5"]
        rows.append(sep.join(v.replace(".", decimal) for v in vals))
    return rows


def test_excel_byte_order_mark_is_accepted(tmp_path):
    text = "time,j1.q,j1.tau\n" + "\n".join(_csv_lines())
    traj = read_log(_write_text(tmp_path, text, encoding="utf-8-sig"), JOINTS)
    assert traj.joint_names == ("j1",)
    assert traj.time[1] == pytest.approx(1e-3)


@pytest.mark.parametrize("sep", [";", "\t"], ids=["semicolons", "tabs"])
def test_separators_with_decimal_commas_are_read_and_noted(tmp_path, sep):
    """Tab-separated values with decimal commas were refused ("'5,6e-06' is not a number",
    without the decimal-comma hint): decimal commas were recognised beside ';' only."""
    text = f"time{sep}j1.q{sep}j1.tau\n" + "\n".join(_csv_lines(sep=sep, decimal=","))
    traj = read_log(_write_text(tmp_path, text), JOINTS)
    assert traj.tau[0, 0] == pytest.approx(0.5)
    assert traj.q[1000, 0] == pytest.approx(0.1 * np.sin(1.0), abs=1e-6)
    assert any(repr(sep) in w and "decimal commas" in w for w in traj.warnings)


def test_a_truncated_last_row_is_dropped_with_a_warning_naming_it(tmp_path):
    lines = _csv_lines()
    lines[-1] = lines[-1][:5]          # the logger was killed while writing
    traj = read_log(_write_text(tmp_path, "time,j1.q,j1.tau\n" + "\n".join(lines)), JOINTS)
    assert len(traj) == 2999
    assert any("data row 3000 (the last)" in w and "truncated" in w for w in traj.warnings)


def test_a_short_row_inside_the_file_is_an_error_naming_it(tmp_path):
    lines = _csv_lines()
    lines[1234] = "1.234,0.1"
    with pytest.raises(LogError, match=r"data row 1235 has 2 fields, the header has 3"):
        read_log(_write_text(tmp_path, "time,j1.q,j1.tau\n" + "\n".join(lines)), JOINTS)


def test_a_non_numeric_value_is_located_by_row_and_column(tmp_path):
    lines = _csv_lines()
    lines[99] = "0.099000,abc,0.5"
    with pytest.raises(LogError, match=r"data row 100, column 'j1.q': 'abc' is not a number"):
        read_log(_write_text(tmp_path, "time,j1.q,j1.tau\n" + "\n".join(lines)), JOINTS)


def test_utf16_export_is_refused_with_what_to_do(tmp_path):
    text = "time,j1.q,j1.tau\n" + "\n".join(_csv_lines(300))
    with pytest.raises(LogError, match="UTF-16.*CSV UTF-8"):
        read_log(_write_text(tmp_path, "\ufeff" + text, encoding="utf-16-le"), JOINTS)


@pytest.mark.parametrize("header,scale,unit", [
    ("time", 1e3, "ms"),        # no unit in the name: detected from the 1000 Hz rate
    ("time_ms", 1e3, None),     # stated in the name
    ("time", 1e6, "us"),
])
def test_time_units_are_detected_or_read_from_the_name(tmp_path, header, scale, unit):
    rows = [f"{k * 1e-3 * scale:.3f},{0.1 * np.sin(k * 1e-3):.6f},0.5" for k in range(3000)]
    traj = read_log(_write_text(tmp_path, f"{header},j1.q,j1.tau\n" + "\n".join(rows)), JOINTS)
    assert np.median(np.diff(traj.time)) == pytest.approx(1e-3, rel=1e-6)
    assert traj.duration == pytest.approx(2.999, rel=1e-6)
    if unit:
        assert any(f"read as {unit}" in w for w in traj.warnings)


def test_a_sample_rate_that_fits_no_unit_is_an_error(tmp_path):
    # 33 Hz in seconds, 33 kHz in milliseconds: neither is a robot log the filter can use
    rows = [f"{k * 0.03:.3f},{0.1 * np.sin(k * 0.03):.6f},0.5" for k in range(300)]
    with pytest.raises(LogError, match="needs at least 50 Hz"):
        read_log(_write_text(tmp_path, "time,j1.q,j1.tau\n" + "\n".join(rows)), JOINTS)


def test_reading_keeps_memory_near_the_used_columns(tmp_path):
    """100k rows x 16 columns, of which the diagnosis uses 10: the peak allocation while reading
    stays within the float arrays it keeps (twice, while the blocks are joined) plus one block of
    text. Reading the whole file into Python rows, as before, takes over 100 MB here."""
    import tracemalloc
    n = 100_000
    t = np.arange(n) * 1e-3
    q = np.column_stack([0.3 * np.sin(2 * np.pi * 0.5 * t + k) for k in range(3)])
    traj = TrajectoryLog(time=t, joint_names=("j1", "j2", "j3"), q=q, tau=2 * q, dq=q,
                         q_des=q, dq_des=q)
    path = write_log(tmp_path / "big.csv", traj)
    tracemalloc.start()
    back = read_log(path, JOINTS)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    kept = 8 * n * 10          # time + q, dq, tau of 3 joints
    assert back.q.shape == (n, 3) and back.q_des is None
    assert peak < 2.5 * kept + 25e6, f"peak {peak / 1e6:.1f} MB for {kept / 1e6:.1f} MB of data"

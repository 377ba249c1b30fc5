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
    with pytest.raises(LogError, match="NaN or empty values in 1 rows .first at data row 101"):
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

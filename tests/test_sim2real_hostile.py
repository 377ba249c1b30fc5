"""Hostile logs: each way a log can be wrong gives a clear error or warning, never a confident
wrong finding. Real MuJoCo engine, logs from the hardware proxy."""

import copy
import gzip
import os

import numpy as np
import pytest

from commands.cli import main
from sim2real.benchmark import robot_path
from sim2real.diagnose import diagnose, diagnose_log
from sim2real.log_io import LogError, write_log
from sim2real.proxy import HiddenEffect, run_proxy
from tests.hostile import pybullet_data_copy

PANDA = robot_path("panda")

PHYSICAL = {  # parameter: (lowest, highest) a physical finding may report
    "mass": (1e-3, 50.0), "ratio": (0.05, 21.0), "coulomb": (0.0, np.inf),
    "viscous": (0.0, np.inf), "delay": (0.0, 0.05), "inertia": (0.0, np.inf),
    "width": (0.0, 0.5), "limit": (0.0, np.inf), "compliance": (0.0, np.inf),
}


def assert_physical(findings):
    for f in findings:
        for key, (lo, hi) in PHYSICAL.items():
            if key in f["params"]:  # a payload's inertia is its three principal moments
                value = np.atleast_1d(f["params"][key])
                assert np.all((lo <= value) & (value <= hi)), (f["effect"], key, value)
        if f["effect"] == "payload_mass":
            assert max(abs(c) for c in f["params"]["com"]) <= 0.4


@pytest.fixture(scope="module")
def clean():
    return run_proxy(PANDA, [], duration=6.0, seed=21)


@pytest.fixture(scope="module")
def payload():
    return run_proxy(PANDA, [HiddenEffect("payload_mass", params={"mass": 1.0,
                                                                   "com": [0.0, 0.0, 0.12]})],
                     duration=6.0, seed=22)


def test_a_dead_torque_sensor_is_an_error_not_a_negative_mass(clean, tmp_path, capsys):
    dead = copy.deepcopy(clean)
    dead.tau[:] = 0.0
    with pytest.raises(LogError, match="tau is constant on every logged joint.*dead torque"):
        diagnose_log(PANDA, dead)
    assert main(["diagnose", PANDA, str(write_log(tmp_path / "dead.csv", dead))]) == 2
    err = capsys.readouterr().err
    assert "dead torque sensor" in err and "Traceback" not in err
    assert f"{tmp_path / 'dead.csv'}: tau is constant" in err  # the message names the log


def test_a_torque_channel_stuck_at_a_constant_is_warned_and_left_out(payload):
    stuck = copy.deepcopy(payload)
    stuck.tau[:, 3] = 1.25
    d = diagnose_log(PANDA, stuck)
    assert any("panda_joint4.tau is constant (1.25 N·m" in w for w in d.warnings)
    assert "panda_joint4" not in d.gap["per_joint"]
    assert all(f["joint"] != "panda_joint4" for f in d.findings)
    assert_physical(d.findings)
    # the payload still shows on the six other joints
    assert [f["effect"] for f in d.findings][:1] == ["payload_mass"]


def test_a_one_joint_log_is_an_error_not_an_empty_finding(payload, tmp_path, capsys):
    """Only panda_joint2 logged: where the other six joints were decides every torque it saw,
    so the log cannot be diagnosed (it used to give a zero-mass payload 'removing 81%', and an
    encoder offset of -0.75 rad once the payload fit was bounded)."""
    one = copy.deepcopy(payload)
    one.joint_names = ("panda_joint2",)
    one.q, one.tau, one.dq = one.q[:, [1]], one.tau[:, [1]], one.dq[:, [1]]
    with pytest.raises(LogError, match="no positions for the arm joints panda_joint1, "
                                       "panda_joint3, .*panda_joint7"):
        diagnose_log(PANDA, one)
    assert main(["diagnose", PANDA, str(write_log(tmp_path / "one.csv", one))]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_findings_stay_physical_on_a_log_with_a_real_gap(payload):
    d = diagnose_log(PANDA, payload)
    assert [f["effect"] for f in d.findings] == ["payload_mass"]
    assert d.findings[0]["params"]["mass"] == pytest.approx(1.0, rel=0.1)
    assert_physical(d.findings)


def test_positions_in_degrees_are_an_error_that_says_degrees(clean, tmp_path, capsys):
    deg = copy.deepcopy(clean)
    deg.q = np.rad2deg(deg.q)
    with pytest.raises(LogError, match="look like degrees"):
        diagnose_log(PANDA, deg)
    assert main(["diagnose", PANDA, str(write_log(tmp_path / "deg.csv", deg))]) == 2
    err = capsys.readouterr().err
    assert "panda_joint4.q leaves its limits" in err and "Traceback" not in err
    assert str(tmp_path / "deg.csv") in err


def test_an_encoder_wrap_around_is_unwrapped_with_a_warning(clean):
    """panda_joint6 read by an encoder whose ±π seam falls inside the motion: the log jumps by
    2π; unwrapped, it diagnoses like the original (no finding on a clean log)."""
    wrapped = copy.deepcopy(clean)
    seam = float(np.median(wrapped.q[:, 5]))         # put the seam in the middle of the motion
    q = wrapped.q[:, 5] - seam + np.pi
    wrapped.q[:, 5] = (q + np.pi) % (2 * np.pi) - np.pi + seam - np.pi
    assert np.abs(np.diff(wrapped.q[:, 5])).max() > 6.0
    d = diagnose_log(PANDA, wrapped)
    assert any("panda_joint6 jumps by 6.28 rad" in w and "wrap-around" in w for w in d.warnings)
    assert d.findings == []


def test_isolated_glitches_are_replaced_with_a_warning_and_the_effect_still_found(payload):
    """One sample of panda_joint4.q at -0.5 rad (inside its limits) and one of panda_joint2.tau
    at 5000 N·m, each with sane neighbours: on such a log a 2 N·m friction gave "no finding"
    with exit 0. Each glitch is named by column and row and replaced; the payload is found as
    on the log without them."""
    glitched = copy.deepcopy(payload)
    glitched.q[3000, 3] = -0.5
    glitched.tau[4000, 1] = 5000.0
    d = diagnose_log(PANDA, glitched)
    for column, row in (("panda_joint4.q", 3001), ("panda_joint2.tau", 4001)):
        assert any(w.startswith(f"{column}: 1 sample far off") and f"data row {row}" in w
                   for w in d.warnings), d.warnings
    assert [f["effect"] for f in d.findings] == ["payload_mass"]
    assert d.findings[0]["params"]["mass"] == pytest.approx(1.0, rel=0.1)


def test_no_glitch_is_seen_on_clean_or_effect_logs(clean, payload):
    """The glitch rule never fires on the proxy's logs (nor, measured, on the 276 benchmark
    logs of seeds 78 and 2020 on both plants)."""
    from sim2real.log_checks import remove_spikes

    for trajectory in (clean, payload):
        assert remove_spikes(copy.deepcopy(trajectory)) == []


@pytest.mark.hostile("traceback")
def test_a_huge_reading_is_an_error_naming_its_row_and_column(clean, tmp_path):
    """1e300 N·m in one cell passed the finite check and failed the fit (exit 3, "bounds must
    be finite scalars")."""
    huge = copy.deepcopy(clean)
    huge.tau[10, 0] = 1e300
    path = write_log(tmp_path / "huge.csv", huge)
    with pytest.raises(LogError, match="1e.300 in column panda_joint1.tau at data row 11"):
        diagnose(PANDA, path)


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("make,says", [
    (lambda p: p.write_bytes(gzip.compress(b"time,panda_joint1.q\n")), "gzip-compressed"),
    (lambda p: p.mkdir(), "is a folder"),
    (lambda p: os.mkfifo(p), "not a regular file"),
], ids=["gzip", "folder", "fifo"])
def test_a_log_that_is_no_csv_file_says_what_it_is(make, says, tmp_path):
    """A gzip log was "not UTF-8 text", and a folder or a named pipe "log file not found"."""
    path = tmp_path / "log.csv"
    make(path)
    with pytest.raises(LogError, match=f"log.csv: .*{says}"):
        diagnose(PANDA, path)


def test_a_drive_profile_beside_the_model_is_named_as_applied(clean, tmp_path):
    """The profile changes every figure of the diagnosis, and nothing said it was read."""
    model = pybullet_data_copy(tmp_path, "franka_panda/panda.urdf")
    (tmp_path / "panda.drive.json").write_text('{"version": 1, "delay": 0.004, "joints": '
                                               '{"panda_joint2": {"encoder_offset": 0.02}}}')
    d = diagnose_log(model, clean)
    assert any("drive profile beside the model is applied" in w and "panda.drive.json" in w
               and "delay 4 ms; panda_joint2: encoder_offset" in w for w in d.warnings)


def test_time_in_milliseconds_is_detected_and_diagnoses_like_seconds(payload, tmp_path, capsys):
    ms = copy.deepcopy(payload)
    ms.time = ms.time * 1e3
    path = write_log(tmp_path / "ms.csv", ms)
    assert main(["diagnose", PANDA, str(path), "--json", str(tmp_path / "d.json")]) == 1
    out = capsys.readouterr()
    assert "read as ms" in out.out and "Traceback" not in out.err
    assert "1. payload_mass at panda_link7" in out.out


def test_an_unexplained_gap_is_reported_and_exits_1(clean, tmp_path, capsys):
    """Torque logged with the wrong sign on one joint: no physical effect explains it, and the
    command says so instead of 'no unmodelled effect'."""
    flipped = copy.deepcopy(clean)
    flipped.tau[:, 1] *= -1
    assert main(["diagnose", PANDA, str(write_log(tmp_path / "flip.csv", flipped))]) == 1
    out = capsys.readouterr().out
    assert "no physical effect of the catalogue explains the gap on panda_joint2" in out
    assert "no unmodelled effect is significant" not in out
    hint = out.split("closest hypotheses (")[-1].split(")")[0].split(", ")
    assert len(hint) == len(set(hint)), hint  # each rejected hypothesis named once
    assert "panda_joint2.tau fits the model's torque with its sign flipped" in out


@pytest.mark.hostile("silent_wrong")
def test_torque_of_the_opposite_sign_on_every_joint_is_an_error(clean):
    """Every tau negated gave 5 findings (a 40 N·m Coulomb level, a stiffness of 24 N·m/rad on
    panda_joint1) beside the generic misfit warning."""
    flipped = copy.deepcopy(clean)
    flipped.tau *= -1
    with pytest.raises(LogError, match="opposite sign on every joint .*panda_joint1.*Negate"):
        diagnose_log(PANDA, flipped)


def test_no_finding_beside_an_unexplained_gap_is_not_called_insignificant():
    """A gap that no physical effect explains, with nothing found (the second plant's large
    rotor-side backlash does this): the summary said "no unmodelled effect is significant"
    above the warning that a 0.5 N·m residual is unexplained."""
    from sim2real.diagnose import Diagnosis
    from sim2real.report import summary_lines

    gap = {"metric": "rms", "total": 0.27, "total_after": 0.27}
    unexplained = summary_lines(Diagnosis(gap, [], [], 1.0, misfit=True))
    clean = summary_lines(Diagnosis(gap, [], [], 1.0, misfit=False))
    assert "findings: none that is physical (see the warning on the unexplained gap)" in unexplained
    assert "findings: none (no unmodelled effect is significant)" in clean


def test_readings_a_little_past_a_joint_limit_are_diagnosed(payload, tmp_path):
    """A measured angle just past a stop (encoder noise or an offset at the limit) is a normal
    log: the diagnosis must not stop on the engine's refusal to reset outside the limits.
    The model's limit is moved to 3 mrad inside the logged range of panda_joint4."""
    import xml.etree.ElementTree as ET

    tree = ET.parse(PANDA)
    for link in tree.iter("link"):   # the copy lives elsewhere; dynamics need no meshes
        for shape in link.findall("visual") + link.findall("collision"):
            link.remove(shape)
    joint = next(j for j in tree.iter("joint") if j.get("name") == "panda_joint4")
    low = float(payload.q[:, payload.joint_names.index("panda_joint4")].min()) + 3e-3
    joint.find("limit").set("lower", f"{low:.6f}")
    model = tmp_path / "panda_tight.urdf"
    tree.write(model)
    d = diagnose_log(str(model), payload)
    assert [f["effect"] for f in d.findings] == ["payload_mass"]
    assert d.findings[0]["params"]["mass"] == pytest.approx(1.0, rel=0.1)


def test_a_drive_profile_for_another_model_is_an_error_naming_it(clean, tmp_path, capsys):
    """A profile beside the model naming a joint the model lacks was applied in part, the
    joints it names silently ignored; it is refused before any fit, naming the profile."""
    model = pybullet_data_copy(tmp_path, "franka_panda/panda.urdf")
    (tmp_path / "panda.drive.json").write_text(
        '{"version": 1, "delay": 0.004, "joints": {"lbr_iiwa_joint_2": {"encoder_offset": 0.02}}}')
    log = write_log(tmp_path / "clean.csv", clean)
    assert main(["diagnose", str(model), str(log)]) == 2
    err = capsys.readouterr().err
    assert "panda.drive.json" in err and "lbr_iiwa_joint_2" in err and "panda_joint1" in err
    assert "Traceback" not in err

"""Hostile output paths for diagnose, s2r-benchmark, check and demo, and the output rules
themselves (physics_bridge.outputs): a log, a model or a robot file given as an output, folders
given for files, unwritable places, and manifests edited to point outside their folder. Each
case asserts the exit code, the message, and that every input is byte-identical afterwards."""

from __future__ import annotations

import json
import os
import stat

import pytest

from commands.cli import main
from physics_bridge.errors import OutputError
from physics_bridge.outputs import MANIFEST, OutputFolder, output_file, replacing, write_file
from tests.hostile import PENDULUM, assert_error, cli, tree, unwritable


def _never(*args, **kwargs):
    raise AssertionError("the work started although an output path was bad")


@pytest.fixture
def inputs(tmp_path):
    """A model and a log in a folder of their own (the log needs not be valid: output paths
    are checked before it is read)."""
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "robot.urdf").write_text(PENDULUM)
    (folder / "log.csv").write_text("time,hinge.q,hinge.tau\n0,0,0\n")
    return folder


@pytest.fixture
def no_diagnosis(monkeypatch):
    import sim2real.diagnose

    monkeypatch.setattr(sim2real.diagnose, "diagnose", _never)


DIAGNOSE_OUTPUTS = {
    "json_is_the_log": (["--json", "{in}/log.csv"], ["--json", "is an input"], "data_loss"),
    "json_is_the_model": (["--json", "{in}/robot.urdf"], ["is an input"], "data_loss"),
    "report_is_the_log": (["--report", "{in}/log.csv"], ["--report", "is an input"],
                          "data_loss"),
    "json_is_the_report": (["--json", "{out}/r.md", "--report", "{out}/r.md"], ["same file"],
                           "data_loss"),
    "json_is_a_report_plot": (["--json", "{out}/r_gap.png", "--report", "{out}/r.md"],
                              ["same file", "r_gap.png"], "data_loss"),
    "json_is_a_folder": (["--json", "{out}"], ["--json", "is a folder"], "traceback"),
    "report_under_a_file": (["--report", "{in}/log.csv/r.md"], ["is a file, not a folder"],
                            "traceback"),
    "write_model_is_the_model": (["--write-model", "{in}/robot.urdf"],
                                 ["--write-model", "input model"], "data_loss"),
    "write_model_in_another_format": (["--write-model", "{out}/robot.xml"],
                                      ["--write-model", "format", "*.urdf"], "traceback"),
    "write_model_is_the_json": (["--json", "{out}/m.urdf", "--write-model", "{out}/m.urdf"],
                                ["same file"], "data_loss"),
}


@pytest.mark.parametrize("case", [pytest.param(k, marks=pytest.mark.hostile(v[-1]), id=k)
                                  for k, v in sorted(DIAGNOSE_OUTPUTS.items())])
def test_diagnose_outputs_are_checked_before_the_log_is_read(case, inputs, tmp_path, capsys,
                                                             no_diagnosis):
    """`diagnose MODEL log.csv --json log.csv` overwrote the log; `--json <folder>` failed only
    after the whole diagnosis."""
    argv, names, _cls = DIAGNOSE_OUTPUTS[case]
    out = tmp_path / "out"
    out.mkdir()
    argv = [a.format(**{"in": inputs, "out": out}) for a in argv]
    before = tree(tmp_path)
    outcome = cli(main, ["diagnose", inputs / "robot.urdf", inputs / "log.csv", *argv], capsys)
    assert_error(outcome, *names)
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("argv,theirs", [
    (["--report", "{out}/r.md"], "r_gap.png"),
    (["--write-model", "{out}/m.urdf"], "m.drive.json")], ids=["report_plot", "drive_profile"])
def test_diagnose_never_replaces_a_file_beside_its_output_it_did_not_write(
        argv, theirs, inputs, tmp_path, capsys, no_diagnosis):
    """`--write-model m.urdf` replaced the user's m.drive.json, and `--report r.md` their
    r_gap.png: files whose names diagnose derives, not ones the user named."""
    out = tmp_path / "out"
    out.mkdir()
    (out / theirs).write_text("the user's own")
    argv = [a.format(out=out) for a in argv]
    before = tree(tmp_path)
    outcome = cli(main, ["diagnose", inputs / "robot.urdf", inputs / "log.csv", *argv], capsys)
    assert_error(outcome, str(out / theirs), "not written by diagnose", "Nothing was written")
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
def test_diagnose_unwritable_report_fails_before_the_work(inputs, tmp_path, capsys,
                                                          no_diagnosis):
    with unwritable(tmp_path / "locked") as locked:
        before = tree(tmp_path)
        outcome = cli(main, ["diagnose", inputs / "robot.urdf", inputs / "log.csv", "--report",
                             locked / "r.md"], capsys)
        assert_error(outcome, "--report", "no permission")
        assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("argv,names", [
    (["{in}/robot.urdf", "{in}/nope.csv"], ["nope.csv", "not found"]),
    (["{in}/nope.urdf", "{in}/log.csv"], ["nope.urdf", "not found"]),
    (["{in}/robot.urdf", "{in}/log.csv", "--holdout", "2"], ["holdout"]),
    (["{in}/robot.urdf", "{in}/log.csv", "--holdout", "nan"], ["holdout"]),
    (["{in}/robot.urdf", "{in}/wrong.csv"], ["elbow", "hinge"]),
], ids=["log_missing", "model_missing", "holdout_out_of_range", "holdout_nan",
        "log_unknown_joint"])
def test_diagnose_bad_input_exits_2(argv, names, inputs, tmp_path, capsys):
    (inputs / "wrong.csv").write_text("time,elbow.q,elbow.tau\n" +
                                      "".join(f"{i / 100},0,0\n" for i in range(300)))
    before = tree(tmp_path)
    outcome = cli(main, ["diagnose", *[a.format(**{"in": inputs}) for a in argv]], capsys)
    assert_error(outcome, *names)
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
def test_s2r_benchmark_output_is_checked_before_the_cases(tmp_path, capsys, monkeypatch):
    import sim2real.benchmark

    monkeypatch.setattr(sim2real.benchmark, "run_benchmark", _never)
    assert_error(cli(main, ["s2r-benchmark", "--cases", "1", "--json", tmp_path], capsys),
                 "--json", "is a folder")


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("target", ["the_robot", "a_folder"])
def test_check_json_is_checked_before_the_battery(target, inputs, tmp_path, capsys,
                                                  monkeypatch):
    import commands.check

    monkeypatch.setattr(commands.check, "run_check", _never)
    robot = inputs / "robot.urdf"
    json_path = robot if target == "the_robot" else tmp_path
    before = tree(tmp_path)
    outcome = cli(main, ["check", robot, "--json", json_path], capsys)
    assert_error(outcome, "--json", "is an input" if target == "the_robot" else "is a folder")
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("target", ["foreign_folder", "a_file"])
def test_demo_output_is_checked_before_any_stage(target, tmp_path, capsys, monkeypatch):
    import commands.demo

    monkeypatch.setattr(commands.demo, "_run_stages", _never)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "paper.pdf").write_bytes(b"%PDF")
    out = mine if target == "foreign_folder" else mine / "paper.pdf"
    before = tree(tmp_path)
    outcome = cli(main, ["demo", "--out", out], capsys)
    assert_error(outcome, "--out", "--force" if target == "foreign_folder" else "is a file")
    assert tree(tmp_path) == before


@pytest.mark.hostile("traceback")
def test_an_internal_error_in_a_command_exits_3(tmp_path, capsys, monkeypatch):
    """physics-bridge had no last line of defence: a bug printed a traceback (exit 1), or, in
    urdf-fix, passed for bad input (exit 2)."""
    import commands.check

    def broken(*args, **kwargs):
        raise ZeroDivisionError("injected")

    monkeypatch.setattr(commands.check, "run_check", broken)
    outcome = cli(main, ["check", "panda"], capsys)
    assert outcome.rc == 3 and "Traceback" not in outcome.err
    assert outcome.err.startswith("internal error: ZeroDivisionError: injected")


# ----- the rules, through the module every command uses ---------------------------------------
@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("link", ["hardlink", "symlink", "same_path_spelled_otherwise"])
def test_an_input_is_recognised_however_it_is_named(link, tmp_path):
    src = tmp_path / "data.csv"
    src.write_text("precious")
    alias = tmp_path / "alias.json"
    if link == "hardlink":
        os.link(src, alias)
    elif link == "symlink":
        alias.symlink_to(src)
    else:
        alias = tmp_path / "sub" / ".." / "data.csv"
        (tmp_path / "sub").mkdir()
    with pytest.raises(OutputError, match="is an input"):
        output_file(alias, [src], "--json")
    assert src.read_text() == "precious"


@pytest.mark.hostile("data_loss")
def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "result.json"
    path.write_text("old")
    path.chmod(0o640)
    with pytest.raises(KeyboardInterrupt):
        with replacing(path) as tmp:
            tmp.write_text("half of the n")
            raise KeyboardInterrupt
    assert path.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == \
        ["result.json"]
    write_file(path, "new")
    assert path.read_text() == "new" and stat.S_IMODE(path.stat().st_mode) == 0o640


@pytest.mark.hostile("data_loss")
def test_an_edited_manifest_cannot_make_a_refresh_delete_outside_its_folder(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    out = tmp_path / "out"
    staged = OutputFolder(out, "urdf-fix")
    folder = staged.stage()
    (folder / "a.txt").write_text("ours")
    staged.commit(folder)
    record = json.loads((out / MANIFEST).read_text())
    import hashlib
    digest = hashlib.sha256(b"precious").hexdigest()
    record["files"].update({"../victim.txt": digest, str(victim): digest})
    (out / MANIFEST).write_text(json.dumps(record))
    again = OutputFolder(out, "urdf-fix")
    folder = again.stage()
    (folder / "b.txt").write_text("ours too")
    again.commit(folder)
    assert victim.read_text() == "precious"
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "b.txt"]


@pytest.mark.hostile("data_loss")
def test_another_commands_folder_is_not_its_own(tmp_path):
    """A urdf-fix output is not a train output: train may not refresh it without --force."""
    out = tmp_path / "out"
    staged = OutputFolder(out, "urdf-fix")
    folder = staged.stage()
    (folder / "robot.urdf").write_text("x")
    staged.commit(folder)
    with pytest.raises(OutputError, match="not written by train"):
        OutputFolder(out, "train")


# --force writes beside a user's files and never over them, in every command that takes it
# (urdf-fix has its own test in test_hostile_urdf). view's name clash is known only once its
# frames are staged, so it renders first; demo and train know theirs before any work.
FORCED = {
    "demo": (["demo", "--out", "{out}", "--force"], "report.md", "--out"),
    "view": (["view", "panda", "--backend", "pybullet", "--seconds", "0.04", "--width", "64",
              "--height", "48", "--offscreen", "{out}", "--force"], "frame_00001.png",
             "--offscreen"),
    "train": (["train", "Reach", "--backend", "mujoco", "--steps", "64", "--n-envs", "1",
               "--vec", "dummy", "--no-progress", "--out", "{out}", "--force"], "actor.pt",
              "--out"),
}


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("command", sorted(FORCED))
def test_force_never_replaces_a_users_file(command, tmp_path, capsys, monkeypatch):
    import commands.demo
    import training.train

    monkeypatch.setattr(commands.demo, "_run_stages", _never)
    monkeypatch.setattr(training.train, "_run_ppo", _never)
    if command == "train":
        pytest.importorskip("stable_baselines3", reason="train needs the rl extra")
    argv, clash, option = FORCED[command]
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / clash).write_bytes(b"the user's own")
    (mine / "thesis.tex").write_text("years of work")
    before = tree(tmp_path)
    outcome = cli(main, [str(mine) if a == "{out}" else a for a in argv], capsys)
    assert_error(outcome, option, str(mine), clash, "never replaces", "Nothing was written")
    assert "thesis.tex" not in outcome.err  # not a clash: --force may write beside it
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
@pytest.mark.parametrize("force", [False, True])
def test_a_users_file_in_a_commands_own_folder_is_never_replaced(force, tmp_path):
    """A folder the command wrote, then a file of the user's with the name of an output the
    first run did not write: a refresh refuses it, with --force or without."""
    out = tmp_path / "out"
    first = OutputFolder(out, "urdf-fix")
    staged = first.stage()
    (staged / "robot.urdf").write_text("ours")
    first.commit(staged)
    (out / "picture.png").write_bytes(b"the user's own")
    before = tree(tmp_path)
    again = OutputFolder(out, "urdf-fix", force=force)
    staged = again.stage()
    for name in ("robot.urdf", "picture.png"):
        (staged / name).write_text("ours again")
    with pytest.raises(OutputError, match="picture.png exists and was not written by urdf-fix"):
        again.commit(staged)
    assert tree(tmp_path) == before


@pytest.mark.hostile("data_loss")
def test_force_never_replaces_another_commands_manifest(tmp_path):
    """view --offscreen --force into a urdf-fix output would have written its manifest over
    urdf-fix's, and urdf-fix would no longer know its files."""
    out = tmp_path / "out"
    first = OutputFolder(out, "urdf-fix")
    staged = first.stage()
    (staged / "robot.urdf").write_text("ours")
    first.commit(staged)
    before = tree(tmp_path)
    with pytest.raises(OutputError, match=f"already holds {MANIFEST}"):
        OutputFolder(out, "view", force=True)
    assert tree(tmp_path) == before


@pytest.mark.slow
@pytest.mark.hostile("data_loss")
def test_diagnose_replaces_its_outputs_whole(tmp_path, capsys):
    """A real diagnosis over earlier outputs: each file is replaced by a rename (keeping its
    mode), the log is untouched, and no temporary file is left."""
    from sim2real.benchmark import robot_path
    from sim2real.proxy import run_proxy

    model = robot_path("panda")
    log = tmp_path / "log.csv"
    run_proxy(model, [], duration=4.0, seed=5, out=log)
    out = tmp_path / "out"
    argv = ["diagnose", model, log, "--json", out / "d.json", "--report", out / "r.md"]
    assert cli(main, argv, capsys).rc == 0  # the plots beside the report are then its own
    for name in ("d.json", "r.md", "r_residual.png", "r_gap.png"):
        if not name.endswith(".png"):
            (out / name).write_text("old")
        (out / name).chmod(0o640)
    before = tree(tmp_path)["log.csv"]
    outcome = cli(main, argv, capsys)
    assert outcome.rc == 0, outcome.err
    assert tree(tmp_path)["log.csv"] == before
    assert sorted(p.name for p in out.iterdir()) == ["d.json", "r.md", "r_gap.png",
                                                     "r_residual.png"]
    for p in out.iterdir():
        assert p.read_bytes() != b"old" and stat.S_IMODE(p.stat().st_mode) == 0o640
    assert json.loads((out / "d.json").read_text())["gap"]["total"] >= 0


# ----- streams and devices given as outputs --------------------------------------------------
@pytest.mark.hostile("data_loss")
def test_a_device_or_socket_given_as_an_output_is_refused_before_the_work(tmp_path):
    """`diagnose ... --json /dev/full` replaced the device node /dev/full with a regular file
    holding the JSON (the output was renamed over it). A socket stands in for any device that
    is not a stream: refused, named, and left as it was."""
    import socket

    path = tmp_path / "s.sock"
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    try:
        with pytest.raises(OutputError, match="--json .*s.sock is a device or special file"):
            output_file(path, what="--json")
        assert [p.name for p in tmp_path.iterdir()] == ["s.sock"]
        assert stat.S_ISSOCK(os.lstat(path).st_mode)
    finally:
        server.close()


@pytest.mark.hostile("data_loss")
def test_a_link_to_the_null_device_is_written_into_not_replaced(tmp_path):
    """`--json /dev/stdout` renamed a regular file over /dev/stdout's link; a link in the test's
    folder to /dev/null plays it here, so that a regression replaces only that link."""
    link = tmp_path / "discard.json"
    link.symlink_to(os.devnull)
    assert output_file(link, what="--json") == link
    write_file(link, "{}\n")
    assert os.readlink(link) == os.devnull and stat.S_ISCHR(os.stat(link).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["discard.json"]


@pytest.mark.hostile("data_loss")
def test_check_writes_its_json_into_a_pipe(tmp_path, capsys):
    """A named pipe (what `--json >(jq .)` or /dev/stdout in a pipeline is) gets the whole JSON
    and stays a pipe; nothing is left beside it."""
    import threading

    model = tmp_path / "in" / "robot.urdf"
    model.parent.mkdir()
    model.write_text(PENDULUM)
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()))
    reader.start()
    outcome = cli(main, ["check", model, "--json", fifo], capsys)
    reader.join(timeout=120)
    assert outcome.rc in (0, 1), outcome.err
    assert json.loads(received[0])["robot"] and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in", "out.json"]


@pytest.mark.hostile("traceback")
@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux's /proc")
def test_a_folder_that_refuses_new_files_is_found_before_the_work():
    """`--json /proc/version`: os.access allows it for root, and the write failed after the
    whole diagnosis naming a temporary file. A probe file finds it first."""
    with pytest.raises(OutputError, match="--json /proc/out.json: cannot create a file in /proc"):
        output_file("/proc/out.json", what="--json")

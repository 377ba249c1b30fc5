"""The installation: data found as package data, profiles by name or path, `--version`,
`doctor`, and a damaged copy that names the lost file and the fix."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import mujoco
import pytest

import physics_bridge as pb
from commands.cli import main
from physics_bridge.installation import install_origin, installed_version
from physics_bridge.robots import bundled_robot
from urdf_tools.profiles import bundled_profiles, load_profile, resolve_profile

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("physics_bridge", "urdf_tools", "envs", "training", "sim2real", "commands")


def test_bundled_profile_is_package_data_found_by_name_or_by_path(tmp_path):
    assert "panda" in bundled_profiles()
    path = resolve_profile("panda")
    assert path == ROOT / "urdf_tools" / "data" / "profiles" / "panda.yaml"
    by_name = load_profile("panda")
    assert by_name.joints["panda_joint2"] == {"damping": 1.0, "frictionloss": 0.0,
                                              "armature": 0.1}
    copy = tmp_path / "mine.yaml"
    copy.write_text(path.read_text().replace("damping: 1.0", "damping: 3.0"))
    assert load_profile(copy).joints["panda_joint2"]["damping"] == 3.0
    assert load_profile(str(copy)).joints == load_profile(copy).joints


def test_unknown_profile_name_lists_the_bundled_ones_and_a_missing_file_is_named(tmp_path):
    with pytest.raises(pb.ModelLoadError, match=r"pandas: neither a profile file nor a "
                       r"bundled profile\. Bundled profiles: .*panda"):
        load_profile("pandas")
    with pytest.raises(pb.ModelLoadError, match=r"nope\.yaml: cannot read profile"):
        load_profile(tmp_path / "nope.yaml")


def test_urdf_fix_takes_the_bundled_profile_by_name(tmp_path, panda):
    from urdf_tools.cli import main as urdf_fix

    assert urdf_fix([str(panda.path), "-o", str(tmp_path / "o"), "--profile", "panda"]) == 0
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "o" / "panda.xml"))
    dof = m.joint("panda_joint4").dofadr[0]
    assert m.dof_armature[dof] == pytest.approx(0.1)
    assert m.dof_damping[dof] == pytest.approx(1.0)


def test_version_names_the_package_and_the_engines(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"physics-bridge {pb.__version__} (")
    assert f"mujoco {mujoco.__version__}" in out
    assert f"pybullet {installed_version('pybullet')}" in out


def test_doctor_reports_engines_rendering_extras_and_data(capsys):
    assert main(["doctor", "--json"]) == 0
    checks = {(c["area"], c["name"]): c for c in json.loads(capsys.readouterr().out)}
    assert checks[("engines", "mujoco")]["status"] == "ok"
    assert checks[("engines", "mujoco")]["detail"].startswith(f"mujoco {mujoco.__version__}")
    assert checks[("engines", "pybullet")]["status"] == "ok"
    # .ci/run installs Mesa's EGL, and the engines' render() tests rely on it too
    assert checks[("rendering", "mujoco egl")]["status"] == "ok"
    assert checks[("rendering", "pybullet tiny")]["status"] == "ok"
    assert checks[("viewer", "display")]["status"] in ("ok", "info", "warn")
    for extra in ("rl", "dev"):
        assert checks[("extras", extra)]["status"] == "ok", checks[("extras", extra)]
    for name in ("policy reach_pybullet", "policy reach_mujoco", "profile panda",
                 "robot panda"):
        assert checks[("data", name)]["status"] == "ok", checks[("data", name)]
    assert bundled_robot("panda").shipped_path.as_posix() in checks[("data", "robot panda")][
        "detail"]


@pytest.fixture(scope="module")
def installed_copy(tmp_path_factory) -> Path:
    """`pip install .` (not editable) into a folder of its own, from a copy of the checkout so
    that the build's egg-info and build/ folders stay out of it."""
    source = tmp_path_factory.mktemp("source")
    for name in PACKAGES:
        shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md", "MANIFEST.in"):
        shutil.copy(ROOT / name, source / name)
    target = tmp_path_factory.mktemp("site")
    run = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                          "--no-compile", "--target", str(target), str(source)],
                         text=True, capture_output=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    return source, target


def _run(site: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, env=env, text=True,
                          capture_output=True, timeout=300)


def test_an_installed_copy_finds_its_data_and_names_a_lost_file_with_the_fix(
        installed_copy, tmp_path, panda):
    """From an empty folder, the installed copy runs doctor clean; with a profile and a policy
    file deleted, each command that needs one stops with exit 2, naming the file and the
    reinstall command, without a traceback, and doctor reports both."""
    source, site = installed_copy
    run = _run(site, tmp_path, "commands.cli", "doctor")
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"installed in {site} from {source}" in run.stdout
    assert "every file in RECORD is present and matches its hash" in run.stdout

    profile = site / "urdf_tools" / "data" / "profiles" / "panda.yaml"
    actor = site / "training" / "policies" / "reach_pybullet" / "actor.pt"
    profile.unlink()
    actor.unlink()
    fix = f"-m pip install --force-reinstall --no-deps {source}"

    run = _run(site, tmp_path, "urdf_tools.cli", str(panda.path), "--check", "--profile",
               "panda")
    assert run.returncode == 2, run.stderr
    assert f"{profile}: missing from physics-bridge {pb.__version__}" in run.stderr
    assert fix in run.stderr and "Traceback" not in run.stderr

    run = _run(site, tmp_path, "commands.cli", "validate", "reach_pybullet", "--env", "Reach",
               "--episodes", "1")
    assert run.returncode == 2, run.stderr
    assert f"{actor}: missing from physics-bridge {pb.__version__}" in run.stderr
    assert fix in run.stderr and "Traceback" not in run.stderr

    run = _run(site, tmp_path, "commands.cli", "doctor")
    assert run.returncode == 1
    for lost in (profile, actor):
        assert f"{lost} missing: Reinstall it" in run.stdout, run.stdout


@pytest.mark.parametrize("direct_url,expected", [
    ({"url": "file:///tmp/d/physics_bridge-0.1.0-py3-none-any.whl", "archive_info": {}},
     (False, "/tmp/d/physics_bridge-0.1.0-py3-none-any.whl")),
    ({"url": "file:///src/physics%20bridge", "dir_info": {"editable": True}},
     (True, "/src/physics bridge")),
    ({"url": "https://example.org/physics_bridge-0.1.0.tar.gz", "archive_info": {}},
     (False, "https://example.org/physics_bridge-0.1.0.tar.gz")),
    (None, (False, None)),  # from an index: pip writes no direct_url.json
])
def test_where_pip_installed_it_from_is_read_from_direct_url(tmp_path, direct_url, expected):
    info = tmp_path / "physics_bridge-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: physics-bridge\n"
                                   "Version: 0.1.0\n")
    if direct_url is not None:
        (info / "direct_url.json").write_text(json.dumps(direct_url))
    assert install_origin(metadata.PathDistribution(info)) == expected

"""package:// resolution on the layouts robot-description packages ship, and the rule reported."""

from __future__ import annotations

import sysconfig
from pathlib import Path

import pytest

from physics_bridge.model.resources import PackageResolver

MESH = "meshes/link.stl"


def make_package(folder: Path, xml_name: str | None = None) -> Path:
    (folder / "meshes").mkdir(parents=True)
    (folder / MESH).write_bytes(b"solid")
    if xml_name:
        (folder / "package.xml").write_text(f"<package><name>{xml_name}</name></package>")
    return folder


def resolve(urdf_dir: Path, name: str, packages=None):
    resolver = PackageResolver(urdf_dir, packages)
    path = resolver.resolve(f"package://{name}/{MESH}")
    return path, resolver.found[name]


@pytest.fixture(autouse=True)
def no_ros_env(monkeypatch):
    for var in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        monkeypatch.delenv(var, raising=False)


def test_ancestor_four_levels_up_whose_manifest_names_another_package(tmp_path):
    # example-robot-data: share/example-robot-data/robots/x_description/urdf/x.urdf, and its
    # package.xml says example_robot_descriptions
    pkg = make_package(tmp_path / "share" / "example-robot-data", "example_robot_descriptions")
    urdf_dir = pkg / "robots" / "x_description" / "urdf"
    urdf_dir.mkdir(parents=True)
    path, found = resolve(urdf_dir, "example-robot-data")
    assert path == (pkg / MESH).resolve() and found.rule.startswith("ancestor folder")


def test_manifest_name_differs_from_the_folder(tmp_path):
    pkg = make_package(tmp_path / "some_checkout", "my_arm_description")
    (pkg / "urdf").mkdir()
    path, found = resolve(pkg / "urdf", "my_arm_description")
    assert path == (pkg / MESH).resolve() and "package.xml" in found.rule


def test_ros_package_path_root_or_crawl(tmp_path, monkeypatch):
    ws = tmp_path / "ws" / "src"
    pkg = make_package(ws / "vendor" / "arm", "arm_description")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ws))
    path, found = resolve(elsewhere, "arm_description")
    assert path == (pkg / MESH).resolve() and found.rule == "ROS_PACKAGE_PATH"


def test_ament_prefix_share(tmp_path, monkeypatch):
    prefix = tmp_path / "install"
    pkg = make_package(prefix / "share" / "arm_description")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    path, found = resolve(elsewhere, "arm_description")
    assert path == (pkg / MESH).resolve() and found.rule.startswith("install prefix")


def test_installed_cmeel_prefix_for_a_copied_urdf(tmp_path):
    erd = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data"
    if not erd.is_dir():
        pytest.skip("example-robot-data is not installed (pip install example-robot-data)")
    resolver = PackageResolver(tmp_path)  # a URDF copied out of the package tree
    sub = "robots/ur_description/meshes/ur5/collision/base.stl"
    assert resolver.resolve(f"package://example-robot-data/{sub}") == (erd / sub).resolve()
    assert resolver.found["example-robot-data"].rule.startswith("install prefix")


def test_package_name_without_folder_or_manifest_probes_ancestors(tmp_path):
    # rtb-data: package://kuka_lbr_iiwa_support/meshes/... lives in kuka_description/kuka_lbr_iiwa
    pkg = make_package(tmp_path / "kuka_description" / "kuka_lbr_iiwa")
    (pkg / "urdf").mkdir()
    path, found = resolve(pkg / "urdf", "kuka_lbr_iiwa_support")
    assert path == (pkg / MESH).resolve() and found.rule.startswith("nearest ancestor")


def test_explicit_package_wins_and_a_namesake_without_the_mesh_loses(tmp_path):
    decoy = tmp_path / "arm" / "urdf"
    decoy.mkdir(parents=True)           # folder named like the package, but no meshes in it
    real = make_package(tmp_path / "real")
    path, found = resolve(decoy, "arm", {"arm": str(real)})
    assert path == (real / MESH).resolve() and found.rule == "--package"
    path, found = resolve(decoy, "arm")
    assert not path.exists() and found.folder is None

"""mjcf-urdf-simple-converter against physics_bridge's converter, on the same MJCF robots, through
the same engines: the original MJCF in MuJoCo against each converter's URDF in PyBullet.

    PYTHONPATH=. python bench/mjcf_simple_converter.py [NAME ...]

The package is fetched with `pip download --no-deps` into the cache and imported from there (it
needs only mujoco, numpy and scipy). Printed per robot and converter: how many <collision>
elements and movable joints the URDF has, and g(q), M(q) and inverse dynamics at 20 random
poses, relative to MuJoCo (the target is 1e-6). An error is printed in place of the numbers.
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import physics_bridge as pb  # noqa: E402
from physics_bridge import agreement  # noqa: E402
from physics_bridge.model.mjcf_twin import converted  # noqa: E402
from tests.mjcf_corpus import BY_NAME, _unpacked  # noqa: E402

SIMPLE = "mjcf-urdf-simple-converter==0.7.3"


def simple_converter():
    root = _unpacked(SIMPLE, "mjcf_urdf_simple_converter/")
    sys.path.insert(0, str(root))
    from mjcf_urdf_simple_converter import convert
    return convert


def urdf_counts(path: Path) -> tuple[int, int]:
    root = ET.parse(path).getroot()
    movable = [j for j in root.findall("joint") if j.get("type") != "fixed"]
    return len(root.findall(".//collision")), len(movable)


def measure(mjcf: Path, urdf: Path) -> str:
    with pb.make_engine("mujoco", mjcf, ground=False) as mj:
        try:
            with pb.make_engine("pybullet", urdf, ground=False) as bullet:
                if bullet.joint_names != mj.joint_names:
                    return (f"joints differ: {len(bullet.joint_names)} movable in the URDF, "
                            f"{len(mj.joint_names)} in the MJCF")
                d = agreement.compare_dynamics(mj, bullet, n_configs=20)
        except Exception as exc:  # a broken URDF is a finding of this benchmark
            return f"{type(exc).__name__}: {str(exc).splitlines()[0][:90]}"
    return f"g {d.gravity:.1e}  M {d.mass_matrix:.1e}  ID {d.inverse_dynamics:.1e}"


def main(names) -> None:
    convert = simple_converter()
    for name in names or list(BY_NAME):
        mjcf = BY_NAME[name].path()
        ours = converted(mjcf).urdf
        with tempfile.TemporaryDirectory() as tmp:
            theirs = Path(tmp) / "robot.urdf"
            with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # it prints per joint and warns on gimbal lock
                convert(str(mjcf), str(theirs))
            for label, urdf in (("physics_bridge", ours), ("simple-converter", theirs)):
                collisions, movable = urdf_counts(urdf)
                print(f"{name:36s} {label:17s} collisions {collisions:3d}  movable joints "
                      f"{movable:2d}  {measure(mjcf, urdf)}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])

"""Property test: urdf-fix on mutated URDFs never raises, never hangs, never touches its input,
and whatever it writes loads in both raw engines."""

import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import pybullet as p
import pybullet_data
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from urdf_tools.cli import main

FIX = Path(__file__).parent / "fixtures" / "urdf"
PANDA = Path(pybullet_data.getDataPath()) / "franka_panda"
BASE = (FIX / "clean.urdf").read_text().replace(
    '<link name="link2">', '<link name="link2"><visual><geometry><mesh filename="'
    + str(FIX / "meshes" / "box.stl") + '"/></geometry></visual>', 1)
GARBAGE = ["", "abc", "nan", "-1", "0", "1e400", "-0.0", "1 2", "inf", "package://x/y.stl",
           "nope", "1e-30", "  "]


def mutate(text: str, ops: list[tuple[int, int, int]]) -> str:
    """Apply (kind, a, b) edits: delete an element, garble an attribute, break a reference,
    point a mesh at a missing file, duplicate an element, or truncate the text."""
    root = ET.fromstring(text)
    for kind, a, b in ops:
        elems = list(root.iter())[1:]
        if not elems:
            break
        target = elems[a % len(elems)]
        if kind == 0:
            parent = next(e for e in root.iter() if target in list(e))
            parent.remove(target)
        elif kind == 1 and target.attrib:
            key = sorted(target.attrib)[b % len(target.attrib)]
            target.set(key, GARBAGE[b % len(GARBAGE)])
        elif kind == 2:
            for ref in root.iter():
                if ref.tag in ("parent", "child") and b % 3 == 0:
                    ref.set("link", "ghost")
                    break
        elif kind == 3:
            for mesh in root.iter("mesh"):
                mesh.set("filename", "missing/file.stl")
        elif kind == 4:
            root.append(ET.fromstring(ET.tostring(target)))
        elif kind == 5:
            out = ET.tostring(root, encoding="unicode")
            return out[: max(1, len(out) * (b % 100) // 100)]
    return ET.tostring(root, encoding="unicode")


OPS = st.lists(st.tuples(st.integers(0, 5), st.integers(0, 500), st.integers(0, 500)),
               min_size=1, max_size=4)


def loads_in_both(urdf: Path) -> None:
    mujoco.MjModel.from_xml_path(str(urdf))
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(urdf), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                          physicsClientId=client)
        assert body >= 0
    finally:
        p.disconnect(client)


def run_case(tmp: Path, text: str, extra=()):
    src = tmp / "in.urdf"
    src.write_text(text)
    before = (hashlib.sha256(src.read_bytes()).hexdigest(), src.stat().st_mtime_ns)
    out = tmp / "out"
    rc = main([str(src), "-o", str(out), "--json", *extra])
    assert (hashlib.sha256(src.read_bytes()).hexdigest(), src.stat().st_mtime_ns) == before
    assert rc in (0, 2)
    if rc == 0:
        urdfs = list(out.glob("*.urdf"))
        assert len(urdfs) == 1 and (out / "report.json").is_file()
        loads_in_both(urdfs[0])
        mujoco.MjModel.from_xml_path(str(urdfs[0].with_suffix(".xml")))
    else:
        assert not out.exists()
    return rc


@settings(max_examples=500, deadline=None, suppress_health_check=list(HealthCheck))
@given(ops=OPS)
def test_mutated_small_urdf(ops, tmp_path_factory, capsys):
    tmp = tmp_path_factory.mktemp("m")
    # the picture is covered by the fixtures and the Panda cases; 500 of them would cost minutes
    rc = run_case(tmp, mutate(BASE, ops), ("--no-picture",))
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if rc == 2:
        assert err.startswith("error: ")


@settings(max_examples=6, deadline=None, suppress_health_check=list(HealthCheck))
@given(ops=OPS)
def test_mutated_panda(ops, tmp_path_factory, capsys):
    tmp = tmp_path_factory.mktemp("panda")
    text = mutate((PANDA / "panda.urdf").read_text(), ops)
    run_case(tmp, text, ("--package", f"meshes={PANDA / 'meshes'}"))
    assert "Traceback" not in capsys.readouterr().err

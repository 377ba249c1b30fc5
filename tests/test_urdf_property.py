"""Property test: urdf-fix on mutated URDFs never raises, never hangs, never fails internally
(exit 3), never touches its input, and whatever it writes loads in both raw engines."""

import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import pybullet as p
import pybullet_data
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from physics_bridge.exit_codes import EXIT_INTERNAL, INTERNAL_PREFIX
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


def run_case(tmp: Path, text: str, capsys, extra=()):
    """One urdf-fix run: exit 0 or 1 (outputs written and loadable) or 2 (a one-line error,
    nothing written); an internal error (exit 3) fails the property."""
    src = tmp / "in.urdf"
    src.write_text(text)
    before = (hashlib.sha256(src.read_bytes()).hexdigest(), src.stat().st_mtime_ns)
    out = tmp / "out"
    rc = main([str(src), "-o", str(out), "--json", *extra])
    err = capsys.readouterr().err
    assert (hashlib.sha256(src.read_bytes()).hexdigest(), src.stat().st_mtime_ns) == before
    assert "Traceback" not in err
    assert rc != EXIT_INTERNAL and INTERNAL_PREFIX not in err, err
    assert rc in (0, 1, 2)
    if rc in (0, 1):
        urdfs = list(out.glob("*.urdf"))
        assert len(urdfs) == 1 and (out / "report.json").is_file()
        loads_in_both(urdfs[0])
        mujoco.MjModel.from_xml_path(str(urdfs[0].with_suffix(".xml")))
    else:
        assert err.startswith("error: ")
        assert not out.exists()
    assert sorted(p.name for p in tmp.iterdir()) == sorted(["in.urdf"] + (["out"] if rc < 2
                                                                          else []))
    return rc


@settings(max_examples=500, deadline=None, suppress_health_check=list(HealthCheck))
@given(ops=OPS)
def test_mutated_small_urdf(ops, tmp_path_factory, capsys):
    # the picture is covered by the fixtures and the Panda cases; 500 of them would cost minutes
    run_case(tmp_path_factory.mktemp("m"), mutate(BASE, ops), capsys, ("--no-picture",))


@settings(max_examples=6, deadline=None, suppress_health_check=list(HealthCheck))
@given(ops=OPS)
def test_mutated_panda(ops, tmp_path_factory, capsys):
    text = mutate((PANDA / "panda.urdf").read_text(), ops)
    run_case(tmp_path_factory.mktemp("panda"), text, capsys,
             ("--package", f"meshes={PANDA / 'meshes'}"))


def test_an_internal_error_fails_the_property(tmp_path, capsys, monkeypatch):
    """The catch-all once answered exit 2 with "error:", so a bug looked like bad input and this
    property could not fail; an injected KeyError must now be caught by it."""
    import urdf_tools.pipeline

    def broken(loaded):
        raise KeyError("injected")

    monkeypatch.setattr(urdf_tools.pipeline, "check", broken)
    with pytest.raises(AssertionError, match="internal error: KeyError"):
        run_case(tmp_path, BASE, capsys)

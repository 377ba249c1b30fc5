"""Write stage: the fixed URDF with its meshes copied beside it, and MJCF built with MjSpec.

Meshes go to `meshes/visual/` and `meshes/collision/` under the output folder, referenced by
relative paths, so the folder can be moved. Visual and collision meshes often share file names
(the Panda's `link5.obj`), hence the two subfolders. Formats MuJoCo cannot read (DAE, PLY, GLB)
are converted with trimesh; OBJ files whose faces mix textured and untextured vertices (which
MuJoCo warns about) are rewritten without texture coordinates.
"""

from __future__ import annotations

import dataclasses
import logging
import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from physics_bridge.model import load_robot_model
from physics_bridge.model.meshes import convert_mesh, is_ascii_stl
from physics_bridge.model.mujoco_spec import (DEFAULT_TIMESTEP, URDF_COMPILER,
                                              add_home_keyframe, add_torque_actuators,
                                              apply_joint_properties,
                                              exclude_self_collision_pairs)

from .checks import READABLE_MESH
from .repairs import RepairResult

log = logging.getLogger(__name__)

__all__ = ["MjcfInfo", "write_urdf", "to_mjcf", "with_full_precision"]
_EE_NAMES = re.compile(r"(grasp|tcp|tool|ee|end_?effector|flange)", re.I)


@dataclass(frozen=True)
class MjcfInfo:
    """What was added to the MJCF on top of MuJoCo's URDF import."""

    path: Path
    actuators: tuple[str, ...]
    excluded_pairs: tuple[tuple[str, str], ...]
    ee_link: str | None
    equalities: int
    home: tuple[float, ...]


def _obj_mixed_texcoords(path: Path) -> bool:
    """True when some faces carry texture indices and others do not (MuJoCo warns)."""
    with_vt = without_vt = False
    with open(path, "r", errors="replace") as fh:
        for line in fh:
            if not line.startswith("f "):
                continue
            for token in line.split()[1:]:
                parts = token.split("/")
                if len(parts) >= 2 and parts[1]:
                    with_vt = True
                else:
                    without_vt = True
            if with_vt and without_vt:
                return True
    return False


def _inside(name: str) -> bool:
    """A companion file name that stays inside the folder it is copied to: a name such as
    `../../../home/user/.bashrc` in an OBJ or MTL would otherwise be written outside it."""
    path = Path(name)
    return not path.is_absolute() and ".." not in path.parts and name.strip() != ""


def _copy_obj_companions(src: Path, dst_dir: Path):
    """Copy the .mtl files an OBJ names, and the textures those name (names that would leave
    the output folder are skipped)."""
    try:
        text = src.read_text(errors="replace")
    except OSError:
        return
    for mtl in re.findall(r"^mtllib\s+(.+?)\s*$", text, re.M):
        mpath = src.parent / mtl
        if not _inside(mtl):
            log.warning("%s: material file %r points outside the mesh folder; not copied", src,
                        mtl)
            continue
        if not mpath.is_file():
            continue
        (dst_dir / mtl).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(mpath, dst_dir / mtl)
        for tex in re.findall(r"^\s*map_\w+\s+(?:-\S+\s+\S+\s+)*(.+?)\s*$",
                              mpath.read_text(errors="replace"), re.M):
            tpath = mpath.parent / tex
            if not _inside(tex):
                log.warning("%s: texture %r points outside the mesh folder; not copied", mpath,
                            tex)
                continue
            if tpath.is_file():
                (dst_dir / tex).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(tpath, dst_dir / tex)


def _strip_texcoords(src: Path, dst: Path):
    """Copy an OBJ without texture coordinates (`vt` lines dropped, `a/b/c` -> `a//c`)."""
    out = []
    with open(src, "r", errors="replace") as fh:
        for line in fh:
            if line.startswith("vt "):
                continue  # MuJoCo still warns when unused texture coordinates remain
            if line.startswith("f "):
                tokens = []
                for token in line.split()[1:]:
                    parts = token.split("/")
                    tokens.append(parts[0] + (f"//{parts[2]}" if len(parts) > 2 and parts[2]
                                              else ""))
                line = "f " + " ".join(tokens) + "\n"
            out.append(line)
    dst.write_text("".join(out))


def _export_mesh(src: Path, dst: Path, mode: str):
    if mode == "convert":
        convert_mesh(src, dst)
        return
    if mode == "strip_texcoords":
        _strip_texcoords(src, dst)
    else:
        shutil.copyfile(src, dst)
    if src.suffix.lower() == ".obj":
        _copy_obj_companions(src, dst.parent)


def write_urdf(repaired: RepairResult, outdir, name: str) -> tuple[Path, list[dict]]:
    """Write `<name>.urdf` and `meshes/` into outdir; returns the path and the mesh file moves."""
    outdir = Path(outdir)
    root = repaired.loaded.root
    dest_for: dict[tuple[str, Path], str] = {}
    used: set[str] = set()
    moves = []
    for m in repaired.loaded.meshes:
        src = m.path
        key = (m.role, src)
        if key not in dest_for:
            fmt = src.suffix.lower().lstrip(".")
            # ASCII STL: MuJoCo refuses it and PyBullet drops its collision shape
            ascii_stl = fmt == "stl" and is_ascii_stl(src)
            convert = fmt not in READABLE_MESH or ascii_stl
            mode = "convert" if convert else "copy"
            if not convert and fmt == "obj" and _obj_mixed_texcoords(src):
                mode = "strip_texcoords"
            ext = (".stl" if m.role == "collision" or ascii_stl else ".obj") if convert \
                else src.suffix
            stem = re.sub(r"[^A-Za-z0-9_.-]", "_", src.stem)
            rel = f"meshes/{m.role}/{stem}{ext}"
            i = 2
            while rel in used:
                rel = f"meshes/{m.role}/{stem}_{i}{ext}"
                i += 1
            used.add(rel)
            dst = outdir / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            _export_mesh(src, dst, mode)
            dest_for[key] = rel
            moves.append({"from": str(src), "to": rel, "mode": mode})
        m.element.set("filename", dest_for[key])
    for old in root.findall("mujoco"):
        root.remove(old)
    mj = ET.Element("mujoco")
    ET.SubElement(mj, "compiler", URDF_COMPILER)
    mj.tail = "\n  "
    root.insert(0, mj)
    ET.indent(root, space="  ")
    path = outdir / f"{name}.urdf"
    path.write_text('<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    return path, moves


def _ee_link(root) -> str | None:
    parent_of = {j.find("child").get("link"): j.find("parent").get("link")
                 for j in root.findall("joint")}
    links = [el.get("name") for el in root.findall("link")]

    def depth(n):
        d = 0
        while n in parent_of:
            n = parent_of[n]
            d += 1
        return d
    if not links:
        return None
    named = [n for n in links if _EE_NAMES.search(n)]
    pool = named or links
    return max(pool, key=depth)


def _text(values) -> str:
    return " ".join("0" if float(v) == 0.0 else repr(float(v)) for v in np.ravel(values))


def with_full_precision(xml: str, spec) -> str:
    """MuJoCo's XML writer keeps 6 significant digits, which moves a link by ~1e-6 of its size
    and its inertia by as much; the frames, inertials, joint axes and geom sizes are written
    again here from the spec's doubles (only attributes the writer wrote, so defaults stay
    implicit). Geoms are matched to the spec's in body order, bodies and joints by name."""
    root = ET.fromstring(xml)

    def put(el, attr, values):
        # an unset spec value is NaN (fullinertia, fromto): the writer's text stays
        if el is not None and el.get(attr) is not None and np.all(np.isfinite(values)):
            el.set(attr, _text(values))

    for el in root.iter("body"):
        body = spec.body(el.get("name") or "")
        if body is None:
            continue
        put(el, "pos", body.pos)
        put(el, "quat", body.quat)
        inertial = el.find("inertial")
        if inertial is not None:
            put(inertial, "pos", body.ipos)
            put(inertial, "quat", body.iquat)
            put(inertial, "mass", [body.mass])
            put(inertial, "diaginertia", body.fullinertia[:3] if not np.any(body.inertia)
                and np.all(np.isfinite(body.fullinertia)) else body.inertia)
            put(inertial, "fullinertia", body.fullinertia)
        for joint_el in el.findall("joint"):
            joint = spec.joint(joint_el.get("name") or "")
            if joint is not None:
                put(joint_el, "pos", joint.pos)
                put(joint_el, "axis", joint.axis)
                put(joint_el, "range", joint.range)
        geoms = el.findall("geom")
        if len(geoms) == len(body.geoms):
            for geom_el, geom in zip(geoms, body.geoms):
                put(geom_el, "pos", geom.pos)
                put(geom_el, "quat", geom.quat)
                put(geom_el, "size", geom.size[:len(geom_el.get("size", "").split())])
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def to_mjcf(urdf_path, xml_path, armature: Mapping[str, float] | None = None) -> MjcfInfo:
    """Convert the fixed URDF to MJCF by the engine's own rules (`model.mujoco_spec`): joint
    dynamics, limits and effort, a motor per driven joint, self-collision exclusions and a home
    keyframe; plus default classes for visual and collision geoms and an end-effector site."""
    import mujoco

    urdf_path, xml_path = Path(urdf_path), Path(xml_path)
    model = load_robot_model(urdf_path)
    if armature:
        model = dataclasses.replace(model, joints=tuple(
            dataclasses.replace(j, armature=float(armature.get(j.name, j.armature)))
            for j in model.joints))
    root = ET.parse(urdf_path).getroot()
    spec = mujoco.MjSpec.from_file(str(urdf_path))
    spec.modelname = root.get("name") or urdf_path.stem

    vis = spec.add_default("visual", spec.default)
    vis.geom.contype, vis.geom.conaffinity, vis.geom.group = 0, 0, 1
    col = spec.add_default("collision", spec.default)
    col.geom.group = 0
    mesh_role = {}
    for mesh in spec.meshes:
        role = "visual" if "/visual/" in mesh.file.replace("\\", "/") else "collision"
        mesh_role[mesh.name] = f"{role}_{Path(mesh.file).stem}"
    for geom in spec.geoms:
        is_visual = geom.contype == 0 and geom.conaffinity == 0
        geom.classname = vis if is_visual else col
        if geom.meshname in mesh_role:
            geom.meshname = mesh_role[geom.meshname]
    for mesh in spec.meshes:
        mesh.name = mesh_role.get(mesh.name, mesh.name)

    apply_joint_properties(spec, model, DEFAULT_TIMESTEP)
    actuators = add_torque_actuators(spec, model)
    excluded = exclude_self_collision_pairs(spec, model)
    ee = _ee_link(root)
    if ee is not None and spec.body(ee) is not None:
        spec.body(ee).add_site(name="end_effector", pos=[0, 0, 0], size=[0.005, 0.005, 0.005],
                               group=3)
    qpos = add_home_keyframe(spec, model)
    spec.compile()
    xml_path.write_text(with_full_precision(spec.to_xml(), spec))
    return MjcfInfo(xml_path, tuple(actuators), tuple(excluded), ee, len(spec.equalities),
                    tuple(qpos.tolist()))

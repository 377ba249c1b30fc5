"""Write stage: the fixed URDF with its meshes copied beside it, and MJCF built with MjSpec.

Meshes go to `meshes/visual/` and `meshes/collision/` under the output folder, referenced by
relative paths, so the folder can be moved. Visual and collision meshes often share file names
(the Panda's `link5.obj`), hence the two subfolders. Formats MuJoCo cannot read (DAE, PLY, GLB)
are converted with trimesh; OBJ files whose faces mix textured and untextured vertices (which
MuJoCo warns about) are rewritten without texture coordinates.
"""

from __future__ import annotations

import logging
import re
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np

from .checks import MOVABLE, READABLE_MESH
from .repairs import RepairResult

log = logging.getLogger(__name__)

__all__ = ["MjcfInfo", "write_urdf", "to_mjcf", "MUJOCO_COMPILER"]

# Honoured by MuJoCo's URDF importer when present in the file (not when set after parsing).
MUJOCO_COMPILER = {"discardvisual": "false", "fusestatic": "false", "strippath": "false",
                   "balanceinertia": "false"}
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


def _copy_obj_companions(src: Path, dst_dir: Path):
    """Copy the .mtl files an OBJ names, and the textures those name."""
    try:
        text = src.read_text(errors="replace")
    except OSError:
        return
    for mtl in re.findall(r"^mtllib\s+(.+?)\s*$", text, re.M):
        mpath = src.parent / mtl
        if not mpath.is_file():
            continue
        (dst_dir / mtl).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(mpath, dst_dir / mtl)
        for tex in re.findall(r"^\s*map_\w+\s+(?:-\S+\s+\S+\s+)*(.+?)\s*$",
                              mpath.read_text(errors="replace"), re.M):
            tpath = mpath.parent / tex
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
        from physics_bridge.model.inertia import load_mesh
        load_mesh(src).export(dst)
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
            convert = fmt not in READABLE_MESH
            mode = "convert" if convert else "copy"
            if not convert and fmt == "obj" and _obj_mixed_texcoords(src):
                mode = "strip_texcoords"
            ext = (".stl" if m.role == "collision" else ".obj") if convert else src.suffix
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
    ET.SubElement(mj, "compiler", MUJOCO_COMPILER)
    mj.tail = "\n  "
    root.insert(0, mj)
    ET.indent(root, space="  ")
    path = outdir / f"{name}.urdf"
    path.write_text('<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    return path, moves


def _tree(root):
    parent_of, jtype, mimic = {}, {}, {}
    for j in root.findall("joint"):
        p, c = j.find("parent").get("link"), j.find("child").get("link")
        parent_of[c] = (p, j.get("name"))
        jtype[j.get("name")] = j.get("type")
        if j.find("mimic") is not None:
            mimic[j.get("name")] = j.find("mimic")
    return parent_of, jtype, mimic


def _ee_link(root, parent_of) -> str | None:
    links = [el.get("name") for el in root.findall("link")]

    def depth(n):
        d = 0
        while n in parent_of:
            n = parent_of[n][0]
            d += 1
        return d
    if not links:
        return None
    named = [n for n in links if _EE_NAMES.search(n)]
    pool = named or links
    return max(pool, key=depth)


def to_mjcf(urdf_path, xml_path, armature: Mapping[str, float] | None = None) -> MjcfInfo:
    """Convert the fixed URDF to MJCF with actuators, classes, keyframe, exclusions and a site."""
    import mujoco

    urdf_path, xml_path = Path(urdf_path), Path(xml_path)
    root = ET.parse(urdf_path).getroot()
    parent_of, jtype, mimic = _tree(root)
    geometric = {el.get("name") for el in root.findall("link")
                 if el.find("collision") is not None}
    spec = mujoco.MjSpec.from_file(str(urdf_path))
    spec.modelname = root.get("name") or urdf_path.stem

    vis = spec.add_default("visual", spec.default)
    vis.geom.contype, vis.geom.conaffinity, vis.geom.group = 0, 0, 1
    col = spec.add_default("collision", spec.default)
    col.geom.group = 0
    mesh_role = {}
    for mesh in spec.meshes:
        role = "visual" if "/visual/" in mesh.file.replace("\\", "/") else "collision"
        new = f"{role}_{Path(mesh.file).stem}"
        mesh_role[mesh.name] = new
    for geom in spec.geoms:
        is_visual = geom.contype == 0 and geom.conaffinity == 0
        geom.classname = vis if is_visual else col
        if geom.meshname in mesh_role:
            geom.meshname = mesh_role[geom.meshname]
    for mesh in spec.meshes:
        mesh.name = mesh_role.get(mesh.name, mesh.name)

    armature = dict(armature or {})
    for joint in spec.joints:
        if joint.name in armature:
            joint.armature = armature[joint.name]

    actuators = []
    for jelem in root.findall("joint"):
        name = jelem.get("name")
        if jtype.get(name) not in MOVABLE or name in mimic:
            continue  # a mimic follower is driven by its equality, not a motor
        limit = jelem.find("limit")
        effort = float(limit.get("effort", 0) or 0) if limit is not None else 0.0
        act = spec.add_actuator()
        act.name = f"{name}_motor"
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        if np.isfinite(effort) and effort > 0:
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-effort, effort]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-effort, effort]
        actuators.append(act.name)

    excluded = set()
    for child, (parent, _j) in parent_of.items():
        anc = parent
        while anc not in geometric and anc in parent_of:
            anc = parent_of[anc][0]
        for other in {parent, anc}:
            if other != child:
                excluded.add((other, child))
    for a, b in sorted(excluded):
        spec.add_exclude(name=f"exclude_{a}_{b}", bodyname1=a, bodyname2=b)

    ee = _ee_link(root, parent_of)
    if ee is not None:
        body = spec.body(ee)
        if body is not None:
            body.add_site(name="end_effector", pos=[0, 0, 0], size=[0.005, 0.005, 0.005],
                          group=3)

    model = spec.compile()
    qpos = np.zeros(model.nq)
    for j in range(model.njnt):
        adr = model.jnt_qposadr[j]
        if model.jnt_limited[j]:
            lo, hi = model.jnt_range[j]
            qpos[adr] = np.clip(0.0, lo, hi)
    for name, m in mimic.items():
        leader = m.get("joint")
        try:
            jf, jl = model.joint(name), model.joint(leader)
        except KeyError:
            continue
        value = float(m.get("multiplier", 1)) * qpos[jl.qposadr[0]] + float(m.get("offset", 0))
        qpos[jf.qposadr[0]] = value
    spec.add_key(name="home", qpos=qpos.tolist())
    spec.compile()
    xml_path.write_text(spec.to_xml())
    return MjcfInfo(xml_path, tuple(actuators), tuple(sorted(excluded)), ee,
                    len(spec.equalities), tuple(qpos.tolist()))

"""Mesh files each engine reads safely, and the conversion of the others, once per content.

Measured on MuJoCo 4.0.1 and PyBullet 3.2.7, one fresh process per file:
- MuJoCo decodes binary STL and OBJ; COLLADA (.dae), PLY and GLB fail with "no decoder found",
  and an ASCII STL with "number of faces should be between 1 and 200000".
- PyBullet loads OBJ, binary STL and COLLADA (all 286 .dae files of example-robot-data, no
  crash); PLY, GLB and OFF are refused with a clean error; an ASCII STL loads with its
  collision shape silently missing.

Meshes outside an engine's formats are converted with trimesh to OBJ (ASCII STL to binary STL)
in the cache, keyed by the file's content, so each file is converted once per machine.
Converted OBJs get their own material and texture file names: trimesh's defaults
(`material.mtl`, `material_0.png`) would make every mesh in a folder share the last one written.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from ..cache import cache_root, content_key

__all__ = ["MUJOCO_FORMATS", "PYBULLET_FORMATS", "is_ascii_stl", "convert_mesh",
           "readable_mesh", "with_readable_meshes"]

MUJOCO_FORMATS = frozenset({"obj", "stl"})
PYBULLET_FORMATS = frozenset({"obj", "stl", "dae"})
_CONVERSION = "v1"  # bump when the conversion changes, so old cache entries are not reused


def is_ascii_stl(path) -> bool:
    """An STL whose size is not the binary layout's 84 + 50 bytes per face."""
    path = Path(path)
    if path.suffix.lower() != ".stl":
        return False
    size = path.stat().st_size
    if size < 84:
        return True
    with open(path, "rb") as fh:
        header = fh.read(84)
    return size != 84 + 50 * int.from_bytes(header[80:84], "little")


def convert_mesh(src, dst) -> list[Path]:
    """Write `src` as `dst` (.obj or .stl, by its suffix); returns every file written (an OBJ's
    material and textures, named after dst's stem)."""
    import trimesh.exchange.obj as obj_io

    from .inertia import load_mesh

    src, dst = Path(src), Path(dst)
    mesh = load_mesh(src)
    if dst.suffix.lower() == ".stl":
        mesh.export(dst, file_type="stl")
        return [dst]
    mtl = f"{dst.stem}.mtl"
    text, files = obj_io.export_obj(mesh, mtl_name=mtl, return_texture=True)
    renamed = {name: name if name == mtl else f"{dst.stem}_{name}" for name in files}
    written = [dst]
    for name, data in files.items():
        if name == mtl:
            data = data.decode(errors="replace")
            for old, new in renamed.items():
                if old != mtl:
                    data = data.replace(old, new)
            data = data.encode()
        (dst.parent / renamed[name]).write_bytes(data)
        written.append(dst.parent / renamed[name])
    dst.write_text(text)
    return written


def readable_mesh(path, formats) -> Path:
    """`path` if the engine reads it safely, else its converted copy in the cache."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    ascii_stl = fmt == "stl" and is_ascii_stl(path)
    if fmt in formats and not ascii_stl:
        return path
    folder = cache_root("meshes") / content_key(path.read_bytes(), _CONVERSION)
    out = folder / (path.stem + (".stl" if ascii_stl else ".obj"))
    if out.is_file():
        return out
    tmp = folder.with_name(folder.name + f".tmp{os.getpid()}")
    tmp.mkdir(parents=True, exist_ok=True)
    convert_mesh(path, tmp / out.name)
    try:
        tmp.rename(folder)
    except OSError:  # another process finished first; its copy is the same
        import shutil
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def with_readable_meshes(root: ET.Element, formats) -> None:
    """Point every <mesh> of a URDF tree (absolute filenames) at a file the engine reads."""
    for mesh in root.iter("mesh"):
        name = mesh.get("filename")
        if name and Path(name).is_file():
            mesh.set("filename", str(readable_mesh(name, formats)))

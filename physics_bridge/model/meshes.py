"""Mesh files each engine reads safely, and the conversion of the others, once per content.

Measured on MuJoCo 4.0.1 and PyBullet 3.2.7, one fresh process per file:
- MuJoCo decodes binary STL and OBJ; COLLADA (.dae), PLY and GLB fail with "no decoder found",
  and an ASCII STL with "number of faces should be between 1 and 200000".
- PyBullet loads OBJ, binary STL and COLLADA (all 286 .dae files of example-robot-data, no
  crash); PLY, GLB and OFF are refused with a clean error; an ASCII STL loads with its
  collision shape silently missing.

Meshes outside an engine's formats are converted with trimesh to OBJ (ASCII STL to binary STL)
in the cache, keyed by the file's content, so each file is converted once per machine.

Files no conversion can save (empty, not an STL or OBJ at all, no faces, every vertex in one
plane) are judged by `mesh_problem`: MuJoCo refuses them, PyBullet loads them and simulates the
link without that shape or with a degenerate one. The reader reports them (MESH_UNREADABLE), so
that `make_engine` refuses them in every backend and `urdf-fix` names them. The check reads the
file's structure without building a mesh: the face count and, until four vertices span a
volume, the vertices.
Converted OBJs get their own material and texture file names: trimesh's defaults
(`material.mtl`, `material_0.png`) would make every mesh in a folder share the last one written.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..cache import cache_root, content_key

__all__ = ["MUJOCO_FORMATS", "PYBULLET_FORMATS", "is_ascii_stl", "convert_mesh",
           "readable_mesh", "with_readable_meshes", "mesh_problem"]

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


def with_readable_meshes(root: ET.Element, formats, source=None) -> None:
    """Point every <mesh> of a URDF tree (absolute filenames) at a file the engine reads; a
    mesh no conversion can read is a ModelLoadError naming `source`, the link and the file."""
    from ..errors import ModelLoadError, describe

    for link in root.iter("link"):
        for mesh in link.iter("mesh"):
            name = mesh.get("filename")
            if not (name and Path(name).is_file()):
                continue
            try:
                mesh.set("filename", str(readable_mesh(name, formats)))
            except Exception as exc:  # trimesh raises many types on a file it cannot parse
                raise ModelLoadError(source or name, f"cannot read the mesh {name} "
                                     f"({describe(exc)})", f"link[{link.get('name')}]",
                                     "Re-export the mesh as STL or OBJ") from None


# ----- files no conversion can save -------------------------------------------------
CHECKED_FORMATS = ("stl", "obj")
# formats trimesh reads as a triangle mesh, which readable_mesh converts for the engines
CONVERTED_FORMATS = frozenset({"dae", "zae", "ply", "off", "glb", "gltf", "3mf", "3dxml"})
_OBJ_VERTEX = re.compile(rb"^v[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", re.M)
_STL_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", re.I)
_BLOCK = 256  # vertices parsed at a time until they span a volume
_FLAT = 1e-9  # relative size of the smallest principal extent that counts as flat


def mesh_problem(path) -> str | None:
    """Why neither engine can use this mesh file as a solid, or None: an STL or OBJ that holds
    no solid, or a file in no format the engines read or `convert_mesh` converts (other
    formats' contents and unreadable paths are not judged here: a missing file is its own
    finding)."""
    p = Path(path)
    fmt = p.suffix.lower().lstrip(".")
    if fmt not in CHECKED_FORMATS:
        if fmt in CONVERTED_FORMATS:
            return None
        return (f"is not a mesh file ({'no extension' if not fmt else f'extension .{fmt}'}); "
                "the engines read STL and OBJ, and DAE, PLY, OFF, glTF and 3MF are converted "
                "for them: re-export it in one of those")
    try:
        st = p.stat()
    except OSError:
        return None
    return _cached(str(p), st.st_mtime_ns, st.st_size, fmt)


@lru_cache(maxsize=512)
def _cached(path: str, _mtime_ns: int, _size: int, fmt: str) -> str | None:
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if not data.strip():
        return "is empty"
    return _stl(data) if fmt == "stl" else _obj(data)


def _flat(vertices: np.ndarray) -> bool:
    """True when the points span no volume (all in one plane, on a line or one point)."""
    if len(vertices) < 4:
        return True
    centred = vertices - vertices.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    return not s[0] > 0 or s[2] <= _FLAT * s[0]


_FLAT_MESSAGE = ("has all its vertices in one plane, so it encloses no volume: MuJoCo refuses it "
                 "and PyBullet keeps a degenerate shape; give it thickness or use a thin "
                 "<box>")


def _stl(data: bytes) -> str | None:
    if len(data) >= 84:
        n = int.from_bytes(data[80:84], "little")
        if n >= 1 and len(data) == 84 + 50 * n:
            records = np.frombuffer(data, dtype=np.dtype([("normal", "<f4", 3),
                                                          ("v", "<f4", (3, 3)),
                                                          ("attr", "<u2")]), offset=84)
            vertices = records["v"].reshape(-1, 3).astype(float)
            if not np.isfinite(vertices).all():
                return "has NaN or infinite vertex coordinates; re-export it"
            return _FLAT_MESSAGE if _flat(vertices) else None
    head = data[:512].lstrip().lower()
    if head.startswith(b"solid"):  # ASCII: converted to binary for the engines, if it is a mesh
        try:
            rows = [[float(x) for x in m.groups()] for m in _STL_VERTEX.finditer(data)]
        except ValueError:
            return "has a vertex that is not three numbers; re-export it"
        if not rows:
            return "holds no triangles (an ASCII STL without 'vertex' lines)"
        vertices = np.asarray(rows)
        if not np.isfinite(vertices).all():
            return "has NaN or infinite vertex coordinates; re-export it"
        return _FLAT_MESSAGE if _flat(vertices) else None
    if len(data) >= 84 and int.from_bytes(data[80:84], "little") == 0:
        return "holds no triangles (a binary STL with a face count of 0)"
    return (f"is not an STL file (its {len(data)} bytes are neither a binary STL, whose size "
            "follows from its face count, nor ASCII); re-export it")


def _obj(data: bytes) -> str | None:
    if not (data.startswith(b"f ") or b"\nf " in data or b"\nf\t" in data):
        return "holds no faces (no 'f' lines): it is not a mesh; re-export it as OBJ or STL"
    rows: list = []
    try:
        for match in _OBJ_VERTEX.finditer(data):
            rows.append([float(x) for x in match.groups()])
            if len(rows) % _BLOCK == 0 and not _flat(np.asarray(rows)):
                return None
    except ValueError:
        return "has a vertex ('v' line) that is not three numbers; re-export it"
    vertices = np.asarray(rows, dtype=float).reshape(-1, 3)
    if len(vertices) < 3:
        return f"has {len(vertices)} vertices; a mesh needs at least 4 that span a volume"
    if not np.isfinite(vertices).all():
        return "has NaN or infinite vertex coordinates; re-export it"
    return _FLAT_MESSAGE if _flat(vertices) else None

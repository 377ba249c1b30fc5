"""A structural check of mesh files, so that both engines refuse what one of them cannot use.

MuJoCo refuses an STL or OBJ that holds no triangles, an ASCII STL, or a mesh whose vertices
all lie in one plane (no volume, no hull); PyBullet loads the same files, prints a warning at
most, and simulates the link without that shape or with a degenerate one. The reader reports
these files (MESH_UNREADABLE), so that `make_engine` refuses them in every backend and
`urdf-fix` names them. The check reads the file's structure without building a mesh: the
vertex count, the face count and, until four vertices span a volume, the vertices.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

import numpy as np

__all__ = ["mesh_problem", "CHECKED_FORMATS"]

CHECKED_FORMATS = ("stl", "obj")
_OBJ_VERTEX = re.compile(rb"^v[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", re.M)
_BLOCK = 256  # vertices parsed at a time until they span a volume
_FLAT = 1e-9  # relative size of the smallest principal extent that counts as flat


def mesh_problem(path) -> str | None:
    """Why neither engine can use this STL or OBJ file as a solid, or None (other formats and
    unreadable paths are not judged here: a missing file is its own finding)."""
    p = Path(path)
    fmt = p.suffix.lower().lstrip(".")
    if fmt not in CHECKED_FORMATS:
        return None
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
    if head.startswith(b"solid") and b"facet" in data[:4096].lower():
        return ("is an ASCII STL: MuJoCo reads only binary STL and PyBullet drops the shape "
                "without an error; re-export it as binary STL")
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

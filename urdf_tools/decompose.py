"""Convex decomposition of non-convex collision meshes with CoACD, cached by mesh hash.

Opt-in (`--decompose`): CoACD takes tens of seconds per mesh. The parts are written as OBJ files
under ~/.cache/physics_bridge/coacd/<sha256 of the mesh file and settings>/ (override with
PHYSICS_BRIDGE_CACHE), so a second run costs only file copies.
"""

from __future__ import annotations

import copy
import logging
import os
from pathlib import Path

from physics_bridge.cache import cache_root, content_key
from physics_bridge.progress import progress as progress_bar

from .changes import Change, named_element

log = logging.getLogger(__name__)

__all__ = ["cache_dir", "decompose_mesh", "decompose_collisions"]

THRESHOLD = 0.08       # CoACD concavity threshold; its default is 0.05, coarser is faster
MAX_HULLS = 16


def cache_dir() -> Path:
    return cache_root("coacd")


def _key(path: Path) -> str:
    return content_key(path.read_bytes(), f"threshold={THRESHOLD};max_hulls={MAX_HULLS}")


def decompose_mesh(path) -> list[Path]:
    """OBJ files of the convex parts of one mesh, computed once per content hash."""
    path = Path(path)
    folder = cache_dir() / _key(path)
    done = folder / "DONE"
    if done.is_file():
        return sorted(folder.glob("*.obj"))
    import coacd
    import numpy as np
    import trimesh
    from physics_bridge.model.inertia import load_mesh
    mesh = load_mesh(path)
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
                            threshold=THRESHOLD, max_convex_hull=MAX_HULLS)
    tmp = folder.with_name(folder.name + f".tmp{os.getpid()}")
    tmp.mkdir(parents=True, exist_ok=True)
    for i, (verts, faces) in enumerate(parts):
        trimesh.Trimesh(verts, faces).export(tmp / f"{path.stem}_c{i:02d}.obj")
    (tmp / "DONE").write_text(str(path))
    try:
        tmp.rename(folder)
    except OSError:  # another process finished first
        pass
    return sorted(folder.glob("*.obj"))


def decompose_collisions(work, result, changes, progress: bool = False):
    """Replace each non-convex collision mesh flagged by the check with its convex parts."""
    targets = [f for f in result.findings if f.code == "COLLISION_NONCONVEX"]
    if not targets:
        return
    with progress_bar(len(targets), "convex decomposition", progress) as tick:
        for f in targets:
            link = named_element(work.root, "link", f.name)
            index = int(f.element.rsplit("[", 1)[1].rstrip("]"))
            cols = link.findall("collision")
            col = cols[index]
            mesh = col.find("geometry/mesh")
            src = Path(mesh.get("filename"))
            parts = decompose_mesh(src)
            position = list(link).index(col)
            link.remove(col)
            for k, part in enumerate(parts):
                new = copy.deepcopy(col)
                new.find("geometry/mesh").set("filename", str(part))
                link.insert(position + k, new)
            changes.append(Change(f.code, f.element, f"replaced by {len(parts)} convex parts "
                                  "(CoACD)", str(src), len(parts)))
            tick()

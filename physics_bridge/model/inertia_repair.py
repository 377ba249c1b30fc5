"""A loadable copy of a description whose only defect is non-physical inertia tensors.

Both engines refuse such a file (MuJoCo's compiler rejects it, PyBullet zeroes the inertia), as
they do pybullet_data's xArm6. The copy replaces each bad tensor by the nearest valid one
(`inertia.nearest_valid_inertia`, the repair `urdf-fix` makes) and gives every mesh reference an
absolute path, so that it can live in the cache, keyed by the file's content.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from ..cache import cache_root, content_key
from .inertia import is_physical, nearest_valid_inertia
from .resources import PackageResolver
from .source import read_source
from .urdf import read_urdf, write_inertial

__all__ = ["physical_copy"]


def physical_copy(path) -> Path:
    """`path` itself if its inertias are physical, else the repaired copy in the cache."""
    path = Path(path).resolve()
    out = cache_root("robots") / content_key(path.read_bytes(), "physical-v1") / path.name
    if out.is_file():
        return out
    source = read_source(path)
    description = read_urdf(source, PackageResolver(path.parent))
    bad = [name for name, link in description.links.items() if link.inertial is not None
           and not is_physical(link.mass, link.tensor)]
    if not bad:
        return path
    for name in bad:
        link = description.links[name]
        write_inertial(link.element, link.mass, link.com, nearest_valid_inertia(link.tensor))
    for mesh in description.meshes:
        if mesh.exists:
            mesh.element.set("filename", str(mesh.path))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + f".tmp{os.getpid()}")
    tmp.write_text(ET.tostring(source.root, encoding="unicode"))
    tmp.replace(out)
    return out

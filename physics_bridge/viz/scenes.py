"""Scene variants for pictures: the same URDF with its collision geometry drawn as visuals, and
with inertia ellipsoids added, written as files any backend loads.

Both engines draw a URDF's `<visual>` elements, so showing collision shapes or inertias as
visuals gives the same picture in MuJoCo and PyBullet without touching either renderer.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InvalidArgument
from ..model.inertia import Inertial

__all__ = ["PALETTE", "Ellipsoid", "inertia_ellipsoid", "collision_view", "ellipsoid_view",
           "write_unit_sphere", "write_scene"]

# one colour per link, cycled, so that neighbouring collision shapes can be told apart
PALETTE = ((0.90, 0.45, 0.10), (0.15, 0.50, 0.85), (0.30, 0.70, 0.30), (0.80, 0.25, 0.55),
           (0.95, 0.75, 0.15), (0.45, 0.35, 0.80))
SPHERE_FILE = "unit_sphere.obj"


@dataclass(frozen=True)
class Ellipsoid:
    """The uniform solid ellipsoid with a link's mass and inertia: centre [m] and rotation
    (columns are its axes) in the link frame, semi-axes [m]."""

    link: str
    centre: tuple
    rotation: tuple
    semi_axes: tuple


def inertia_ellipsoid(link: str, inertial: Inertial) -> Ellipsoid | None:
    """The equivalent-inertia ellipsoid of `inertial`, or None when it has none (zero mass, or
    principal moments that no solid body has: not positive or breaking A + B >= C).

    A solid ellipsoid of mass m and semi-axes (a, b, c) has I_a = m (b² + c²) / 5, so
    a² = 5 (I_b + I_c - I_a) / (2 m), and likewise for b and c.
    """
    if inertial.mass <= 0:
        return None
    moments, axes = np.linalg.eigh(0.5 * (inertial.matrix + inertial.matrix.T))
    total = moments.sum()
    squares = 5.0 * (total - 2.0 * moments) / (2.0 * inertial.mass)
    if moments.min() <= 0 or squares.min() <= 0:
        return None
    if np.linalg.det(axes) < 0:  # a proper rotation, as URDF's rpy can express only those
        axes[:, 0] = -axes[:, 0]
    return Ellipsoid(link, tuple(inertial.com), tuple(map(tuple, axes.tolist())),
                     tuple(np.sqrt(squares).tolist()))


def _rpy(rotation) -> tuple:
    """URDF roll-pitch-yaw (fixed x, y, z axes) of a rotation matrix."""
    r = np.asarray(rotation, dtype=float)
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(np.cos(pitch)) > 1e-9:
        roll = float(np.arctan2(r[2, 1], r[2, 2]))
        yaw = float(np.arctan2(r[1, 0], r[0, 0]))
    else:  # gimbal lock: fold the roll into the yaw
        roll, yaw = 0.0, float(np.arctan2(-r[0, 1], r[1, 1]))
    return roll, pitch, yaw


def _material(rgba, name: str) -> ET.Element:
    mat = ET.Element("material", name=name)
    ET.SubElement(mat, "color", rgba=" ".join(f"{v:.3g}" for v in rgba))
    return mat


def _parse(urdf_text: str) -> ET.Element:
    try:
        return ET.fromstring(urdf_text)
    except ET.ParseError as exc:
        raise InvalidArgument(f"expected URDF text: {exc}") from None


def link_colors(root: ET.Element) -> dict[str, tuple]:
    """Each link's palette colour (RGB), in file order: the same in every view of a robot."""
    return {link.get("name"): PALETTE[k % len(PALETTE)]
            for k, link in enumerate(root.findall("link"))}


def collision_view(urdf_text: str) -> ET.Element:
    """The URDF with every link's collision shapes turned into its visuals, one palette colour
    per link, and no collision left: a scene to draw, whose loading builds no collision
    shapes (hulls in MuJoCo, shapes in PyBullet). Mesh paths must already be absolute
    (RobotModel.source_text)."""
    root = _parse(urdf_text)
    colors = link_colors(root)
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
        for collision in link.findall("collision"):
            link.remove(collision)
            visual = ET.SubElement(link, "visual")
            for child in collision:
                if child.tag in ("origin", "geometry"):
                    visual.append(copy.deepcopy(child))
            visual.append(_material((*colors[link.get("name")], 1.0), f"c_{link.get('name')}"))
    return root


def ellipsoid_view(urdf_text: str, ellipsoids, sphere_mesh: Path) -> ET.Element:
    """The URDF's kinematic tree with no geometry but the given ellipsoids, each drawn as
    `sphere_mesh` (a unit sphere) scaled by its semi-axes, in its link's palette colour."""
    root = _parse(urdf_text)
    colors = link_colors(root)
    links = {link.get("name"): link for link in root.findall("link")}
    for link in links.values():
        for item in link.findall("visual") + link.findall("collision"):
            link.remove(item)
    for e in ellipsoids:
        if e.link not in links:
            raise InvalidArgument(f"no link {e.link!r} for an inertia ellipsoid; links: "
                                  f"{', '.join(links)}")
        visual = ET.SubElement(links[e.link], "visual")
        ET.SubElement(visual, "origin", xyz=" ".join(f"{v:.6g}" for v in e.centre),
                      rpy=" ".join(f"{v:.6g}" for v in _rpy(e.rotation)))
        geometry = ET.SubElement(visual, "geometry")
        ET.SubElement(geometry, "mesh", filename=str(sphere_mesh),
                      scale=" ".join(f"{v:.6g}" for v in e.semi_axes))
        visual.append(_material((*colors[e.link], 1.0), f"inertia_{e.link}"))
    return root


def write_unit_sphere(folder: Path) -> Path:
    """An icosphere of radius 1 as OBJ in `folder` (both engines scale a mesh per axis)."""
    import trimesh

    path = Path(folder) / SPHERE_FILE
    if not path.exists():
        trimesh.creation.icosphere(subdivisions=2, radius=1.0).export(path)
    return path


def write_scene(root: ET.Element, folder: Path, name: str) -> Path:
    """Write the scene URDF to `folder`/`name`.urdf for make_engine to load."""
    path = Path(folder) / f"{name}.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path

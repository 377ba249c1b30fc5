"""MJCF geoms as URDF visuals and collisions, from the compiled MjModel.

Rules (each is exact unless said otherwise):

- box, sphere, cylinder: the URDF primitive of the same size.
- capsule: by default a cylinder plus two spheres, which is exactly the capsule, stays standard
  URDF and collides through analytic primitives in both engines; `"mesh"` writes a tessellated
  capsule (approximate), `"capsule_tag"` writes `<capsule>`, which PyBullet and MuJoCo read and
  ROS does not.
- ellipsoid: a 642-vertex icosphere scaled to the semi-axes (approximate; recorded).
- mesh: the compiled vertices and faces (already scaled and re-centred by MuJoCo) written once
  per mesh as OBJ, placed with the geom's pos and quat; a flat mesh (a display, a decal: all
  vertices in one plane, which an MJCF may compile as a shell and a URDF cannot) is written as a
  closed slab 0.1 mm thick (recorded).
- plane, height field, SDF: dropped and recorded (URDF has no such shape).
- a geom with contype | conaffinity != 0 is a <collision>; a geom in a visible group with
  alpha > 0 is a <visual>, except a colliding geom in a body that also has visual-only geoms
  (robosuite's group-0 collision meshes are not drawn over its visual meshes).
- colour: the material's rgba unless the geom sets a non-default one (MuJoCo's rule); textures
  are dropped.
- PyBullet's per-link <contact> friction: lateral = the largest sliding friction of the link's
  collision geoms (MuJoCo combines a pair by max), spinning and rolling only where condim >= 4
  and 6.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from .mjcf import body_name

__all__ = ["CAPSULE_MODES", "GeometryWriter", "transform", "quat_matrix", "fmt", "vec",
           "thickened", "FLAT_THICKNESS"]

CAPSULE_MODES = ("primitives", "mesh", "capsule_tag")
FLAT = 1e-9              # relative size of the smallest principal extent of a flat mesh
FLAT_THICKNESS = 1e-4    # [m] given to a flat mesh (a display, a decal) so that it has a volume
_G = mujoco.mjtGeom
_DEFAULT_RGBA = (0.5, 0.5, 0.5, 1.0)


def fmt(x: float) -> str:
    """The shortest text that reads back as the same double (no digits lost)."""
    x = float(x)
    return "0" if x == 0.0 else repr(x)


def vec(values) -> str:
    return " ".join(fmt(x) for x in values)


def quat_matrix(quat) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def transform(rot=None, pos=None) -> np.ndarray:
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    if pos is not None:
        t[:3, 3] = pos
    return t


def thickened(verts: np.ndarray, faces: np.ndarray, thickness: float):
    """A flat triangle mesh (all vertices in one plane) as a closed slab of `thickness` [m]
    centred on its plane, faces oriented outwards; None when the mesh is not flat."""
    centred = verts - verts.mean(axis=0)
    _, spread, axes = np.linalg.svd(centred, full_matrices=False)
    if len(verts) >= 4 and spread[0] > 0 and spread[2] > FLAT * spread[0]:
        return None
    normal = axes[2]
    tri = verts[faces]
    up = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) @ normal >= 0
    top = np.where(up[:, None], faces, faces[:, ::-1])    # every face's normal along +normal
    n = len(verts)
    edges = np.concatenate([top[:, [0, 1]], top[:, [1, 2]], top[:, [2, 0]]])
    keys, counts = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
    single = {tuple(k) for k, c in zip(keys, counts) if c == 1}
    rim = np.array([e for e in edges if tuple(sorted(e)) in single]).reshape(-1, 2)
    a, b = rim[:, 0], rim[:, 1]
    walls = np.concatenate([np.stack([b, a, a + n], 1), np.stack([b, a + n, b + n], 1)])
    half = 0.5 * thickness * normal
    return (np.concatenate([verts + half, verts - half]),
            np.concatenate([top, top[:, ::-1] + n, walls]))


def _sanitize(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


class GeometryWriter:
    """Writes the geoms of one model into URDF links and the meshes into `out/meshes/`.
    `note(property, element, action)` records what URDF cannot hold."""

    def __init__(self, m: mujoco.MjModel, out: Path, origin: Callable, note: Callable,
                 capsule: str, visual_groups, mesh_inertia: dict[str, str]):
        self.m, self.out, self.origin, self.note = m, out, origin, note
        self.capsule = capsule
        self.visual_groups = set(visual_groups)
        self.mesh_inertia = mesh_inertia
        self.meshes: dict[tuple, Path] = {}
        self.contact: dict[str, dict] = {}     # collision geom -> its MuJoCo contact values
        self.mesh_modes: dict[str, str] = {}   # written mesh stem -> MuJoCo inertia mode

    def geom_label(self, g: int) -> str:
        name = mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_GEOM, g)
        body = body_name(self.m, int(self.m.geom_bodyid[g]))
        return f"geom '{name}' (body '{body}')" if name else f"geom #{g} (body '{body}')"

    # ----- meshes -------------------------------------------------------------------------
    def _mesh_file(self, key: tuple, build) -> str:
        if key not in self.meshes:
            stem = _sanitize(key[1])
            rel = Path("meshes") / f"{stem}.obj"
            i = 2
            while (self.out / rel) in self.meshes.values():
                rel = Path("meshes") / f"{stem}_{i}.obj"
                i += 1
            verts, faces = build()
            dst = self.out / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            # one object per file: PyBullet hulls each OBJ object for collision, as MuJoCo
            # hulls each mesh; 9 significant digits hold MuJoCo's float32 vertices exactly
            lines = [f"o {stem}\n"]
            lines += [f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in verts]
            lines += [f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces]
            dst.write_text("".join(lines))
            self.meshes[key] = dst
        return self.meshes[key].relative_to(self.out).as_posix()

    def _compiled_mesh(self, mid: int, label: str):
        m = self.m
        va, vn = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
        fa, fn = m.mesh_faceadr[mid], m.mesh_facenum[mid]
        verts, faces = m.mesh_vert[va:va + vn].astype(float), m.mesh_face[fa:fa + fn]
        thick = thickened(verts, faces, FLAT_THICKNESS)
        if thick is None:
            return verts, faces
        self.note("flat mesh", label, f"all its vertices lie in one plane (an MJCF can call it a "
                  f"shell, a URDF cannot, and neither engine loads it from a URDF): given "
                  f"{FLAT_THICKNESS * 1e3:g} mm of thickness")
        return thick

    # ----- shapes -------------------------------------------------------------------------
    def shapes(self, g: int) -> list[tuple[np.ndarray, ET.Element]]:
        """URDF <geometry> elements for geom g, each with its pose in the geom frame."""
        m = self.m
        kind, size = int(m.geom_type[g]), m.geom_size[g]

        def geometry(tag, **attrs):
            el = ET.Element("geometry")
            ET.SubElement(el, tag, {k: v if isinstance(v, str) else fmt(v)
                                    for k, v in attrs.items()})
            return el

        if kind == _G.mjGEOM_BOX:
            return [(np.eye(4), geometry("box", size=vec(2 * size)))]
        if kind == _G.mjGEOM_SPHERE:
            return [(np.eye(4), geometry("sphere", radius=size[0]))]
        if kind == _G.mjGEOM_CYLINDER:
            return [(np.eye(4), geometry("cylinder", radius=size[0], length=2 * size[1]))]
        if kind == _G.mjGEOM_CAPSULE:
            r, half = size[0], size[1]
            if self.capsule == "primitives":
                return [(np.eye(4), geometry("cylinder", radius=r, length=2 * half)),
                        (transform(pos=[0, 0, half]), geometry("sphere", radius=r)),
                        (transform(pos=[0, 0, -half]), geometry("sphere", radius=r))]
            if self.capsule == "capsule_tag":
                return [(np.eye(4), geometry("capsule", radius=r, length=2 * half))]
            import trimesh
            tm = trimesh.creation.capsule(height=2 * half, radius=r, count=[24, 24])
            rel = self._mesh_file(("capsule", f"capsule_{r:.6g}_{half:.6g}"),
                                  lambda: (tm.vertices, tm.faces))
            self.note("capsule", self.geom_label(g), "written as a tessellated mesh "
                      "(capsule='mesh'; approximate)")
            return [(np.eye(4), geometry("mesh", filename=rel))]
        if kind == _G.mjGEOM_ELLIPSOID:
            import trimesh
            tm = trimesh.creation.icosphere(subdivisions=3)
            rel = self._mesh_file(("ellipsoid", "ellipsoid_" + "_".join(f"{s:.6g}" for s in size)),
                                  lambda: (tm.vertices * size, tm.faces))
            self.note("ellipsoid", self.geom_label(g), f"written as a {len(tm.vertices)}-vertex "
                      "mesh (URDF has no ellipsoid; approximate)")
            return [(np.eye(4), geometry("mesh", filename=rel))]
        if kind == _G.mjGEOM_MESH:
            mid = int(m.geom_dataid[g])
            mname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, mid) or f"mesh{mid}"
            rel = self._mesh_file(("mesh", mname),
                                  lambda: self._compiled_mesh(mid, f"mesh '{mname}'"))
            mode, stem = self.mesh_inertia.get(mname), Path(rel).stem
            if mode and stem not in self.mesh_modes:
                self.mesh_modes[stem] = mode
                self.note("mesh inertia mode", f"mesh '{mname}'", f"inertia='{mode}' has no URDF "
                          "form; the link's <inertial> is written from the compiled body, so it "
                          "decides only where MuJoCo re-centres the mesh")
            return [(np.eye(4), geometry("mesh", filename=rel))]
        what = "an infinite plane" if kind == _G.mjGEOM_PLANE else \
            f"a {mujoco.mjtGeom(kind).name.replace('mjGEOM_', '').lower()}"
        self.note("geom type", self.geom_label(g), f"dropped: URDF has no {what}")
        return []

    def rgba(self, g: int) -> np.ndarray:
        m = self.m
        own = np.array(m.geom_rgba[g], dtype=float)
        mat = int(m.geom_matid[g])
        if mat >= 0 and np.allclose(own, _DEFAULT_RGBA):
            return np.array(m.mat_rgba[mat], dtype=float)
        return own

    # ----- links --------------------------------------------------------------------------
    def add_geoms(self, link: ET.Element, b: int) -> None:
        m = self.m
        gids = list(range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b]))
        collide = {g: bool(m.geom_contype[g] or m.geom_conaffinity[g]) for g in gids}
        visible = {g: int(m.geom_group[g]) in self.visual_groups and self.rgba(g)[3] > 0
                   for g in gids}
        has_visual_only = any(visible[g] and not collide[g] for g in gids)
        for g in gids:
            as_visual = visible[g] and (not collide[g] or not has_visual_only)
            as_collision = collide[g]
            if not (as_visual or as_collision):
                continue
            pose = transform(quat_matrix(m.geom_quat[g]), m.geom_pos[g])
            pieces = self.shapes(g)
            gname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
            for k, (local, geometry) in enumerate(pieces):
                suffix = "" if len(pieces) == 1 else f"_{k}"
                if as_visual:
                    visual = ET.SubElement(link, "visual", {
                        "name": f"{gname}{suffix}" + ("_visual" if as_collision else "")})
                    self.origin(visual, pose @ local)
                    visual.append(geometry)
                    rgba = self.rgba(g)
                    # one material per colour: MuJoCo's importer refuses a name reused with
                    # another colour
                    name = "rgba_" + "_".join(f"{int(round(c * 255)):02x}" for c in rgba)
                    material = ET.SubElement(visual, "material", {"name": name})
                    ET.SubElement(material, "color", {"rgba": vec(rgba)})
                if as_collision:
                    collision = ET.SubElement(link, "collision", {"name": f"{gname}{suffix}"})
                    self.origin(collision, pose @ local)
                    collision.append(ET.fromstring(ET.tostring(geometry)))
            if as_collision and pieces:
                self.contact[gname] = {
                    "body": body_name(m, b), "friction": m.geom_friction[g].tolist(),
                    "condim": int(m.geom_condim[g]), "solref": m.geom_solref[g].tolist(),
                    "solimp": m.geom_solimp[g].tolist(), "margin": float(m.geom_margin[g]),
                    "gap": float(m.geom_gap[g]), "priority": int(m.geom_priority[g]),
                    "contype": int(m.geom_contype[g]),
                    "conaffinity": int(m.geom_conaffinity[g])}
        self._contact_tag(link, [g for g in gids if collide[g]])

    def _contact_tag(self, link: ET.Element, gids: list[int]) -> None:
        if not gids:
            return
        m = self.m
        lateral = max(float(m.geom_friction[g, 0]) for g in gids)
        spinning = max(float(m.geom_friction[g, 1]) if m.geom_condim[g] >= 4 else 0.0
                       for g in gids)
        rolling = max(float(m.geom_friction[g, 2]) if m.geom_condim[g] == 6 else 0.0
                      for g in gids)
        contact = ET.SubElement(link, "contact")
        ET.SubElement(contact, "lateral_friction", {"value": fmt(lateral)})
        ET.SubElement(contact, "spinning_friction", {"value": fmt(spinning)})
        ET.SubElement(contact, "rolling_friction", {"value": fmt(rolling)})

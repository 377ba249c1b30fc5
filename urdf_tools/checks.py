"""Check stage: a catalogue of coded findings about a loaded URDF. Findings are data.

Each finding names the element (`link[panda_link7]/inertial`), its source line, the value found
and a message saying what is expected. The reader (`physics_bridge.model.urdf`) reports what
cannot be read or is structurally broken; this catalogue adds judgements on the values read:
implausible inertials, non-convex collision, millimetre meshes, missing limits. `FATAL_CODES`
are the ones no repair can fix (the input is wrong in a way only its author can decide); the
CLI exits 2 on them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from physics_bridge.errors import describe
from physics_bridge.model.findings import SEVERITIES, Finding
from physics_bridge.model.inertia import (geometry_inertial, geometry_solids, load_mesh,
                                          principal_moments, triangle_margin)
from physics_bridge.model.meshes import MUJOCO_FORMATS, is_ascii_stl
from physics_bridge.model.urdf import LOAD_FATAL, MOVABLE_TYPES, UrdfJoint, UrdfLink

from .load import LoadedURDF

log = logging.getLogger(__name__)

__all__ = ["Finding", "CheckResult", "check", "FATAL_CODES", "SEVERITIES", "MOVABLE",
           "READABLE_MESH"]

MOVABLE = MOVABLE_TYPES
READABLE_MESH = tuple(sorted(MUJOCO_FORMATS))  # what both engines read
# A mesh scale no unit mix-up explains is a defect only the author can fix (MESH_SCALE).
FATAL_CODES = LOAD_FATAL | {"MESH_SCALE"}
# An inertia whose trace differs from the one of the link's geometry (at the same mass) by more
# than this factor is taken for a placeholder.
PLAUSIBLE_INERTIA_FACTOR = 4.0
PLAUSIBLE_DENSITY = (50.0, 25000.0)   # [kg/m³] for mass / hull volume
NONCONVEX_INFLATION = 0.10            # hull volume / mesh volume - 1 above which we report
MESH_UNITS_EXTENT = 5.0               # [m]; a link mesh wider than this is likely in mm


@dataclass(frozen=True)
class CheckResult:
    findings: tuple[Finding, ...]
    links: dict = field(default_factory=dict, repr=False)     # name -> UrdfLink
    joints: dict = field(default_factory=dict, repr=False)    # name -> UrdfJoint
    root_link: str | None = None

    @property
    def errors(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.severity == "error")

    @property
    def fatal(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.code in FATAL_CODES)

    def codes(self) -> set[str]:
        return {f.code for f in self.findings}


def _parts(geometries) -> list:
    return [g.as_part() for g in geometries]


# ---- the catalogue ---------------------------------------------------------------------------

def _check_meshes(loaded: LoadedURDF, add):
    for m in loaded.meshes:
        where = f"link[{m.link}]/{m.role}[{m.index}]/mesh"
        if m.ref.strip() and m.exists and m.format not in READABLE_MESH:
            add("MESH_FORMAT", "warning", where, f"{m.format.upper()} is not read by MuJoCo "
                "(and poorly by PyBullet); it will be converted to OBJ", m.ref, m.element,
                m.link)
        elif m.ref.strip() and m.exists and is_ascii_stl(m.path):
            add("MESH_FORMAT", "warning", where, "ASCII STL: MuJoCo refuses it and PyBullet "
                "loads it without its collision shape; it will be converted to binary STL",
                m.ref, m.element, m.link)


def _mesh_units(info: UrdfLink, loaded, add):
    # Visual meshes are often large; only read them when they stand in for collision.
    for role in ("collision",) if info.collision else ("visual",):
        for i, geometry in enumerate(getattr(info, role)):
            if geometry.kind != "mesh":
                continue
            path, scale = geometry.data
            try:
                mesh = load_mesh(path)
            except Exception as exc:  # trimesh raises many types on bad files
                add("MESH_UNREADABLE", "error", f"link[{info.name}]/{role}[{i}]/mesh",
                    f"cannot read {path} ({describe(exc)}); re-export the mesh as STL or OBJ",
                    path, None, info.name)
                continue
            extent = float(np.max(mesh.extents * np.asarray(scale)))
            if extent > 1000.0 * MESH_UNITS_EXTENT:
                # still wider than a robot cell when read as millimetres: scaling by 0.001
                # would hand both engines a link kilometres across with exit 0
                add("MESH_SCALE", "error", f"link[{info.name}]/{role}[{i}]/mesh",
                    f"mesh is {extent:.3g} m across with scale {' '.join(f'{v:g}' for v in scale)}; "
                    f"even read as millimetres it is {extent / 1000.0:.3g} m. Fix the mesh's "
                    "scale attribute (or re-export the mesh in metres)", extent, None,
                    info.name)
            elif extent > MESH_UNITS_EXTENT:
                add("MESH_UNITS", "warning", f"link[{info.name}]/{role}[{i}]/mesh",
                    f"mesh is {extent:.1f} m across; it looks like millimetres, expected metres "
                    "(scale 0.001 will be applied)", extent, None, info.name)


def _check_inertial(info: UrdfLink, is_root: bool, movable_parent: bool, add):
    where = f"link[{info.name}]/inertial"
    elem = info.inertial_element
    solids = None
    if info.collision:
        try:
            solids = geometry_solids(_parts(info.collision))
        except Exception as exc:  # unreadable meshes are reported by _mesh_units
            log.debug("no solids for %s: %s", info.name, exc)
    if elem is None:
        if info.has_geometry or movable_parent:
            add("INERTIAL_MISSING", "error", where, "no <inertial>: MuJoCo infers one from the "
                "meshes at 1000 kg/m³ and PyBullet uses mass 1, inertia 1; expected an explicit "
                "inertial", None, info.element, info.name)
        else:
            add("INERTIAL_MISSING", "info", where, "frame link without <inertial>; PyBullet "
                "warns about it, an explicit zero inertial will be written", None, info.element,
                info.name)
        return
    if info.mass is None or info.tensor is None:
        return  # reported as MASS_INVALID / INERTIA_INVALID by survey()
    needs_mass = movable_parent or info.has_geometry
    if info.mass < 0 or (info.mass == 0 and needs_mass and not is_root):
        add("MASS_INVALID", "error", where + "/mass", f"mass is {info.mass} kg; expected > 0 "
            "for a link that moves or has geometry", info.mass, elem, info.name)
        return
    moments = principal_moments(info.tensor)
    if info.mass == 0:
        if np.any(np.abs(info.tensor) > 0) and not is_root:
            add("INERTIA_MASSLESS", "error", where + "/inertia", f"massless link carries "
                f"inertia {moments.round(6).tolist()} kg·m², which both engines add to its "
                "parent; expected zero", info.tensor.tolist(), elem, info.name)
        return
    if moments[0] <= 0:
        add("INERTIA_NOT_PD", "error", where + "/inertia", f"principal moments "
            f"{moments.tolist()} are not all > 0; expected a positive definite tensor",
            info.tensor.tolist(), elem, info.name)
        return
    margin = triangle_margin(moments)
    if margin < -1e-12 * moments.sum():
        a, b, c = moments
        add("INERTIA_TRIANGLE", "error", where + "/inertia", f"principal moments fail the "
            f"triangle inequality: {a:.5g} + {b:.5g} < {c:.5g}; MuJoCo refuses the model and "
            "PyBullet zeroes the inertia", moments.tolist(), elem, info.name)
    if solids:
        ref = geometry_inertial(solids, mass=info.mass)
        volume = float(sum(s.volume for s in solids))
        ratio = float(np.trace(info.tensor) / np.trace(ref.matrix))
        if not (1 / PLAUSIBLE_INERTIA_FACTOR <= ratio <= PLAUSIBLE_INERTIA_FACTOR):
            add("INERTIA_IMPLAUSIBLE", "error", where + "/inertia", f"inertia trace is "
                f"{ratio:.3g} x the one of the link's collision geometry at the same mass "
                f"(principal moments {moments.round(6).tolist()} vs "
                f"{principal_moments(ref.matrix).round(6).tolist()}); likely a placeholder",
                info.tensor.tolist(), elem, info.name)
        implied = info.mass / volume
        if not (PLAUSIBLE_DENSITY[0] <= implied <= PLAUSIBLE_DENSITY[1]):
            add("MASS_IMPLAUSIBLE", "warning", where + "/mass", f"mass {info.mass} kg over "
                f"{volume * 1e3:.4g} L of geometry is {implied:.4g} kg/m³; expected "
                f"{PLAUSIBLE_DENSITY[0]:.0f}..{PLAUSIBLE_DENSITY[1]:.0f}", info.mass, elem,
                info.name)
        lo = np.min([s.bounds[0] for s in solids], axis=0)
        hi = np.max([s.bounds[1] for s in solids], axis=0)
        pad = 0.25 * (hi - lo) + 0.01
        if np.any(info.com < lo - pad) or np.any(info.com > hi + pad):
            add("COM_OUTSIDE", "warning", where + "/origin", f"COM {info.com.round(4).tolist()} "
                f"is outside the geometry bounds {lo.round(3).tolist()}..{hi.round(3).tolist()}",
                info.com.tolist(), elem, info.name)


def _check_collision(info: UrdfLink, add):
    where = f"link[{info.name}]"
    if info.visual and not info.collision:
        add("COLLISION_MISSING", "warning", where, "link has a <visual> but no <collision>; "
            "the visual geometry will be used for collision", None, info.element, info.name)
    for i, geometry in enumerate(info.collision):
        if geometry.kind != "mesh":
            continue
        try:
            mesh = load_mesh(geometry.mesh)
        except Exception:
            continue
        if not mesh.is_volume or mesh.volume <= 0:
            continue
        hull = mesh.convex_hull.volume
        inflation = hull / mesh.volume - 1.0
        if inflation > NONCONVEX_INFLATION:
            add("COLLISION_NONCONVEX", "warning", f"{where}/collision[{i}]", f"non-convex "
                f"collision mesh: both engines collide with its hull, {inflation:+.0%} in "
                "volume; use --decompose", round(inflation, 4), None, info.name)


def _check_joint(j: UrdfJoint, add):
    where = f"joint[{j.name}]"
    elem = j.element
    if j.type == "continuous":
        add("JOINT_CONTINUOUS", "info", where, "continuous joint: no position limit in either "
            "engine", None, elem, j.name)
    limit = elem.find("limit")
    if j.type in ("revolute", "prismatic") and limit is None:
        add("LIMIT_MISSING", "error", where + "/limit", f"{j.type} joint has no <limit>; the "
            "URDF spec requires lower, upper, effort and velocity", None, elem, j.name)
    if limit is not None and j.movable:
        for attr in ("effort", "velocity"):
            v = getattr(j, attr)
            if v is None or v <= 0:
                add(f"{attr.upper()}_MISSING", "warning", where + "/limit", f"{attr} limit "
                    f"is {v}; expected > 0 (the MJCF actuator will be unlimited)", v, limit,
                    j.name)
    elif j.movable:
        add("EFFORT_MISSING", "warning", where, "no effort limit; expected > 0", None, elem,
            j.name)
    if j.movable:
        dyn = elem.find("dynamics")
        missing = [a for a in ("damping", "friction") if dyn is None or dyn.get(a) is None]
        if missing:
            add("DYNAMICS_MISSING", "info", where, f"no {' or '.join(missing)} (and URDF has no "
                "armature); both engines assume 0", missing, elem, j.name)
    if j.mimic is not None:
        mimic = elem.find("mimic")
        add("MIMIC_JOINT", "info", where + "/mimic", f"mimics {j.mimic[0]!r}: an "
            "equality in MJCF; PyBullet ignores it and needs a JOINT_GEAR constraint",
            j.mimic[0], mimic, j.name)


def check(loaded: LoadedURDF) -> CheckResult:
    """The reader's findings plus the whole catalogue; never raises on a bad model, every
    problem is a Finding."""
    description = loaded.description
    findings: list[Finding] = list(description.findings)

    def add(code, severity, element, message, before=None, elem=None, name=None):
        findings.append(Finding(code, severity, element, message, before,
                                loaded.line_of(elem) if elem is not None else None, name))

    _check_meshes(loaded, add)
    links, joints, root_link = description.links, description.joints, description.root_link
    for tag, code in (("gazebo", "GAZEBO_TAG"), ("transmission", "TRANSMISSION_TAG")):
        elems = loaded.root.findall(tag)
        if elems:
            add(code, "info", f"robot/{tag}", f"{len(elems)} <{tag}> element(s); engines ignore "
                "them, they will be removed", len(elems), elems[0])
    for j in joints.values():
        _check_joint(j, add)
    first = loaded.root.find("link")
    if root_link and first is not None and first.get("name") != root_link:
        add("LINK_ORDER", "warning", f"link[{root_link}]", f"the root link {root_link!r} is not "
            "the first <link> of the file; PyBullet 3.2.7 corrupts its memory loading such a "
            "file with URDF_MAINTAIN_LINK_ORDER (the written URDF lists it first)", root_link,
            links[root_link].element, root_link)
    # links whose meshes the reader could not use are not read again (one finding each)
    missing_mesh = {f.name for f in findings
                    if f.code in ("MESH_MISSING", "MESH_UNREADABLE", "GEOMETRY_INVALID")}
    for info in links.values():
        if info.name in missing_mesh:
            continue
        _mesh_units(info, loaded, add)
    unreadable = {f.name for f in findings if f.code in ("MESH_UNREADABLE", "MESH_UNITS")}
    for info in links.values():
        if info.name in missing_mesh or info.name in unreadable:
            continue
        pj = joints.get(info.parent_joint) if info.parent_joint else None
        movable = pj is not None and pj.movable
        _check_inertial(info, info.name == root_link, movable, add)
        _check_collision(info, add)
    order = {s: i for i, s in enumerate(SEVERITIES)}
    findings.sort(key=lambda f: (order[f.severity], f.line or 0))
    return CheckResult(tuple(findings), links, joints, root_link)

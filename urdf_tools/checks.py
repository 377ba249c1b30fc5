"""Check stage: a catalogue of coded findings about a loaded URDF. Findings are data.

Each finding names the element (`link[panda_link7]/inertial`), its source line, the value found
and a message saying what is expected. `FATAL_CODES` are the ones no repair can fix (the input
is wrong in a way only its author can decide); the CLI exits 2 on them.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from physics_bridge.model.inertia import geometry_inertial, geometry_solids, principal_moments, triangle_margin
from .load import LoadedURDF

log = logging.getLogger(__name__)

__all__ = ["Finding", "CheckResult", "check", "FATAL_CODES", "SEVERITIES", "LinkInfo",
           "JointInfo", "survey"]

SEVERITIES = ("error", "warning", "info")
MOVABLE = ("revolute", "continuous", "prismatic")
JOINT_TYPES = MOVABLE + ("fixed",)
UNSUPPORTED_MESH = ("dae", "ply", "glb", "gltf", "off")
READABLE_MESH = ("obj", "stl")
FATAL_CODES = frozenset({
    "TREE_NO_LINKS", "TREE_MULTIPLE_ROOTS", "TREE_CYCLE", "NAME_DUPLICATE", "NAME_MISSING",
    "JOINT_DANGLING", "JOINT_INCOMPLETE", "JOINT_TYPE_INVALID", "JOINT_AXIS_ZERO",
    "MESH_MISSING", "MESH_UNREADABLE", "GEOMETRY_INVALID", "ORIGIN_INVALID",
})
# An inertia whose trace differs from the one of the link's geometry (at the same mass) by more
# than this factor is taken for a placeholder.
PLAUSIBLE_INERTIA_FACTOR = 4.0
PLAUSIBLE_DENSITY = (50.0, 25000.0)   # [kg/m³] for mass / hull volume
NONCONVEX_INFLATION = 0.10            # hull volume / mesh volume - 1 above which we report
MESH_UNITS_EXTENT = 5.0               # [m]; a link mesh wider than this is likely in mm


@dataclass(frozen=True)
class Finding:
    """One problem (or noteworthy fact) about the model."""

    code: str
    severity: str
    element: str
    message: str
    before: Any = None
    line: int | None = None
    name: str | None = None            # link or joint the finding is about

    def __post_init__(self):
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity must be one of {SEVERITIES}, got {self.severity!r}")

    @property
    def fatal(self) -> bool:
        return self.code in FATAL_CODES

    def to_dict(self) -> dict:
        return {"code": self.code, "severity": self.severity, "element": self.element,
                "line": self.line, "message": self.message, "before": _jsonable(self.before)}


@dataclass(frozen=True)
class CheckResult:
    findings: tuple[Finding, ...]
    links: dict = field(default_factory=dict, repr=False)     # name -> LinkInfo
    joints: dict = field(default_factory=dict, repr=False)    # name -> JointInfo
    root_link: str | None = None

    @property
    def errors(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.severity == "error")

    @property
    def fatal(self) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.fatal)

    def codes(self) -> set[str]:
        return {f.code for f in self.findings}


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


# ---- parsed view of the tree ---------------------------------------------------------------

class _Bad(Exception):
    """A numeric attribute that does not parse; carries the raw text."""


def floats(elem, attr: str, n: int, default=None):
    raw = elem.get(attr) if elem is not None else None
    if raw is None:
        if default is None:
            raise _Bad(f"missing attribute {attr}")
        return np.asarray(default, dtype=float)
    try:
        vals = np.array([float(x) for x in raw.split()], dtype=float)
    except ValueError:
        raise _Bad(f"{attr}={raw!r} is not {n} number(s)") from None
    if vals.size != n or not np.all(np.isfinite(vals)):
        raise _Bad(f"{attr}={raw!r} is not {n} finite number(s)")
    return vals


def rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def origin_transform(elem) -> np.ndarray:
    origin = elem.find("origin") if elem is not None else None
    xyz = floats(origin, "xyz", 3, (0, 0, 0)) if origin is not None else np.zeros(3)
    rpy = floats(origin, "rpy", 3, (0, 0, 0)) if origin is not None else np.zeros(3)
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(rpy)
    t[:3, 3] = xyz
    return t


@dataclass
class LinkInfo:
    name: str
    element: Any
    inertial: Any = None          # <inertial> element or None
    mass: float | None = None     # None when missing or unreadable
    com: np.ndarray | None = None
    tensor: np.ndarray | None = None   # in link axes
    collision: list = field(default_factory=list)   # (kind, data, transform)
    visual: list = field(default_factory=list)
    parent_joint: str | None = None

    @property
    def has_geometry(self) -> bool:
        return bool(self.collision or self.visual)


@dataclass
class JointInfo:
    name: str
    element: Any
    type: str
    parent: str | None
    child: str | None


def _geometry(item, loaded: LoadedURDF):
    """(kind, data, transform) for a <visual>/<collision>; raises _Bad on unreadable values."""
    geom = item.find("geometry")
    transform = origin_transform(item)
    shape = None if geom is None else next(iter(geom), None)
    if shape is None:
        raise _Bad("<geometry> is missing or empty")
    if shape.tag == "mesh":
        scale = floats(shape, "scale", 3, (1, 1, 1))
        path = loaded.resolver.resolve(shape.get("filename") or "")
        return ("mesh", (str(path), tuple(scale)), transform)
    if shape.tag == "box":
        size = floats(shape, "size", 3)
    elif shape.tag == "cylinder":
        size = np.array([floats(shape, "radius", 1)[0], floats(shape, "length", 1)[0]])
    elif shape.tag == "sphere":
        size = floats(shape, "radius", 1)
    else:
        raise _Bad(f"unknown geometry <{shape.tag}>")
    if np.any(size <= 0):
        raise _Bad(f"<{shape.tag}> dimensions must be > 0, got {size.tolist()}")
    return (shape.tag, tuple(size), transform)


def survey(loaded: LoadedURDF, out: list) -> tuple[dict, dict, str | None]:
    """Parse links and joints into LinkInfo/JointInfo, appending findings to `out`."""
    root = loaded.root
    line = loaded.line_of

    def add(code, severity, element, message, before=None, elem=None, name=None):
        out.append(Finding(code, severity, element, message, before,
                           line(elem) if elem is not None else None, name))

    links: dict[str, LinkInfo] = {}
    link_elems = root.findall("link")
    if not link_elems:
        add("TREE_NO_LINKS", "error", "robot", "the robot has no <link>; expected at least one",
            elem=root)
    names = [e.get("name") for e in link_elems]
    for name, count in Counter(n for n in names if n).items():
        if count > 1:
            dup = [e for e in link_elems if e.get("name") == name][-1]
            add("NAME_DUPLICATE", "error", f"link[{name}]",
                f"{count} links are named {name!r}; names must be unique", count, dup, name)
    for elem in link_elems:
        name = elem.get("name")
        if not name:
            add("NAME_MISSING", "error", "link", "a <link> has no name attribute", elem=elem)
            continue
        info = LinkInfo(name, elem)
        links.setdefault(name, info)
        info = links[name]
        inertial = elem.find("inertial")
        info.inertial = inertial
        if inertial is not None:
            where = f"link[{name}]/inertial"
            try:
                mass_e = inertial.find("mass")
                if mass_e is None:
                    raise _Bad("<mass> is missing")
                info.mass = float(floats(mass_e, "value", 1)[0])
            except _Bad as exc:
                add("MASS_INVALID", "error", where + "/mass", f"mass: {exc}; expected a number "
                    "> 0 in kg", None if mass_e is None else mass_e.get("value"),
                    inertial if mass_e is None else mass_e, name)
            try:
                frame = origin_transform(inertial)
                info.com = frame[:3, 3]
                ie = inertial.find("inertia")
                if ie is None:
                    raise _Bad("<inertia> is missing")
                vals = {k: float(floats(ie, k, 1, (0.0,))[0])
                        for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
                t = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]],
                              [vals["ixy"], vals["iyy"], vals["iyz"]],
                              [vals["ixz"], vals["iyz"], vals["izz"]]])
                r = frame[:3, :3]
                info.tensor = r @ t @ r.T
            except _Bad as exc:
                add("INERTIA_INVALID", "error", where, f"{exc}; expected six finite numbers "
                    "ixx..izz in kg·m²", None, inertial, name)
        for role in ("collision", "visual"):
            for i, item in enumerate(elem.findall(role)):
                try:
                    getattr(info, role).append(_geometry(item, loaded))
                except _Bad as exc:
                    add("GEOMETRY_INVALID", "error", f"link[{name}]/{role}[{i}]",
                        f"{exc}; fix or delete this <{role}>", None, item, name)

    joints: dict[str, JointInfo] = {}
    jnames = [e.get("name") for e in root.findall("joint")]
    for name, count in Counter(n for n in jnames if n).items():
        if count > 1:
            dup = [e for e in root.findall("joint") if e.get("name") == name][-1]
            add("NAME_DUPLICATE", "error", f"joint[{name}]",
                f"{count} joints are named {name!r}; names must be unique", count, dup, name)
    parents_of: dict[str, list[str]] = {}
    joint_elems: dict[str, object] = {}
    for elem in root.findall("joint"):
        name = elem.get("name")
        jtype = elem.get("type")
        where = f"joint[{name}]"
        parent = elem.find("parent")
        child = elem.find("child")
        parent = parent.get("link") if parent is not None else None
        child = child.get("link") if child is not None else None
        if not name or not jtype or not parent or not child:
            add("JOINT_INCOMPLETE", "error", where, "a joint needs name, type, <parent link> and "
                "<child link>", {"name": name, "type": jtype, "parent": parent, "child": child},
                elem, name)
            continue
        if jtype not in JOINT_TYPES:
            add("JOINT_TYPE_INVALID", "error", where, f"type {jtype!r} is not supported; expected "
                f"one of {', '.join(JOINT_TYPES)}", jtype, elem, name)
        for ref in (parent, child):
            if ref not in links:
                add("JOINT_DANGLING", "error", where, f"references unknown link {ref!r}; valid "
                    f"links: {', '.join(sorted(links)[:12])}", ref, elem, name)
        try:
            origin_transform(elem)
            if jtype in MOVABLE:
                axis = floats(elem.find("axis"), "xyz", 3, (1, 0, 0))
                if np.linalg.norm(axis) < 1e-9:
                    add("JOINT_AXIS_ZERO", "error", where + "/axis", "axis is zero; expected a "
                        "unit vector such as '0 0 1'", axis.tolist(), elem, name)
        except _Bad as exc:
            add("ORIGIN_INVALID", "error", where, f"{exc}; fix the <origin>/<axis>", None, elem,
                name)
        joints.setdefault(name, JointInfo(name, elem, jtype, parent, child))
        parents_of.setdefault(child, []).append(name)
        joint_elems[name] = elem
        if child in links:
            links[child].parent_joint = name
    for child, js in parents_of.items():
        if len(js) > 1:
            add("TREE_CYCLE", "error", f"link[{child}]", f"link {child!r} is the child of "
                f"{len(js)} joints ({', '.join(js)}); a URDF must be a tree", js,
                joint_elems.get(js[-1]), child)
    roots = [n for n in links if n not in parents_of]
    root_link = roots[0] if len(roots) == 1 else None
    if links and len(roots) > 1:
        add("TREE_MULTIPLE_ROOTS", "error", "robot", f"{len(roots)} links have no parent joint "
            f"({', '.join(roots[:8])}); connect them with joints so that one root remains", roots,
            links[roots[-1]].element)
    elif links and not roots:
        add("TREE_CYCLE", "error", "robot", "every link has a parent: the joints form a cycle",
            None)
    elif root_link:
        # Every link must be reachable from the root, else there is a cycle elsewhere.
        children = {}
        for j in joints.values():
            children.setdefault(j.parent, []).append(j.child)
        seen, stack = set(), [root_link]
        while stack:
            n = stack.pop()
            if n in seen:
                continue
            seen.add(n)
            stack.extend(children.get(n, ()))
        lost = [n for n in links if n not in seen]
        if lost:
            add("TREE_CYCLE", "error", f"link[{lost[0]}]", f"links {lost[:6]} are not reachable "
                f"from the root {root_link!r}: their joints form a cycle", lost,
                links[lost[0]].element, lost[0])
    return links, joints, root_link


# ---- the catalogue ---------------------------------------------------------------------------

def _check_meshes(loaded: LoadedURDF, add):
    for m in loaded.meshes:
        where = f"link[{m.link}]/{m.role}[{m.index}]/mesh"
        if not m.ref.strip():
            add("MESH_MISSING", "error", where, "<mesh> has no filename; expected a path or a "
                "package:// URI", m.ref, m.element, m.link)
        elif not m.exists:
            add("MESH_MISSING", "error", where, f"mesh {m.ref!r} not found (looked at {m.path}); "
                "pass --package NAME=DIR or fix the path", m.ref, m.element, m.link)
        elif m.format not in READABLE_MESH:
            add("MESH_FORMAT", "warning", where, f"{m.format.upper()} is not read by MuJoCo "
                "(and poorly by PyBullet); it will be converted to OBJ", m.ref, m.element,
                m.link)


def _mesh_units(info: LinkInfo, loaded, add):
    from physics_bridge.model.inertia import load_mesh
    # Visual meshes are often large; only read them when they stand in for collision.
    for role in ("collision",) if info.collision else ("visual",):
        for i, (kind, data, _t) in enumerate(getattr(info, role)):
            if kind != "mesh":
                continue
            path, scale = data
            try:
                mesh = load_mesh(path)
            except Exception as exc:  # trimesh raises many types on bad files
                add("MESH_UNREADABLE", "error", f"link[{info.name}]/{role}[{i}]/mesh",
                    f"cannot read {path}: {exc}; re-export the mesh as STL or OBJ", path, None,
                    info.name)
                continue
            extent = float(np.max(mesh.extents * np.asarray(scale)))
            if extent > MESH_UNITS_EXTENT:
                add("MESH_UNITS", "warning", f"link[{info.name}]/{role}[{i}]/mesh",
                    f"mesh is {extent:.1f} m across; it looks like millimetres, expected metres "
                    "(scale 0.001 will be applied)", extent, None, info.name)


def _check_inertial(info: LinkInfo, is_root: bool, movable_parent: bool, density: float,
                    add, line):
    where = f"link[{info.name}]/inertial"
    elem = info.inertial
    solids = None
    if info.collision:
        try:
            solids = geometry_solids(info.collision)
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


def _check_collision(info: LinkInfo, add):
    where = f"link[{info.name}]"
    if info.visual and not info.collision:
        add("COLLISION_MISSING", "warning", where, "link has a <visual> but no <collision>; "
            "the visual geometry will be used for collision", None, info.element, info.name)
    from physics_bridge.model.inertia import load_mesh
    for i, (kind, data, _t) in enumerate(info.collision):
        if kind != "mesh":
            continue
        try:
            mesh = load_mesh(data[0])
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


def _check_joint(j: JointInfo, add):
    where = f"joint[{j.name}]"
    elem = j.element
    if j.type == "continuous":
        add("JOINT_CONTINUOUS", "info", where, "continuous joint: no position limit in either "
            "engine", None, elem, j.name)
    limit = elem.find("limit")
    if j.type in ("revolute", "prismatic") and limit is None:
        add("LIMIT_MISSING", "error", where + "/limit", f"{j.type} joint has no <limit>; the "
            "URDF spec requires lower, upper, effort and velocity", None, elem, j.name)
    if limit is not None:
        values = {}
        for attr in ("lower", "upper", "effort", "velocity"):
            try:
                values[attr] = float(floats(limit, attr, 1, (math.nan,))[0]) \
                    if limit.get(attr) is not None else None
            except _Bad as exc:
                add("LIMIT_INVALID", "error", where + "/limit", f"{exc}; expected a number",
                    limit.get(attr), limit, j.name)
                values[attr] = None
        lo, hi = values.get("lower"), values.get("upper")
        if j.type in ("revolute", "prismatic") and lo is not None and hi is not None and lo > hi:
            add("LIMIT_INVERTED", "error", where + "/limit", f"lower={lo} > upper={hi}",
                [lo, hi], limit, j.name)
        if j.type in MOVABLE:
            for attr in ("effort", "velocity"):
                v = values.get(attr)
                if v is None or v <= 0:
                    add(f"{attr.upper()}_MISSING", "warning", where + "/limit", f"{attr} limit "
                        f"is {v}; expected > 0 (the MJCF actuator will be unlimited)", v, limit,
                        j.name)
    elif j.type in MOVABLE:
        add("EFFORT_MISSING", "warning", where, "no effort limit; expected > 0", None, elem,
            j.name)
    if j.type in MOVABLE:
        dyn = elem.find("dynamics")
        missing = [a for a in ("damping", "friction") if dyn is None or dyn.get(a) is None]
        bad = []
        if dyn is not None:
            for a in ("damping", "friction"):
                if dyn.get(a) is None:
                    continue
                try:
                    v = float(floats(dyn, a, 1)[0])
                    if v < 0:
                        bad.append(a)
                except _Bad:
                    bad.append(a)
        if bad:
            add("DYNAMICS_INVALID", "error", where + "/dynamics", f"{', '.join(bad)} must be "
                "finite numbers >= 0", {a: dyn.get(a) for a in bad}, dyn, j.name)
        if missing:
            add("DYNAMICS_MISSING", "info", where, f"no {' or '.join(missing)} (and URDF has no "
                "armature); both engines assume 0", missing, elem, j.name)
    mimic = elem.find("mimic")
    if mimic is not None:
        add("MIMIC_JOINT", "info", where + "/mimic", f"mimics {mimic.get('joint')!r}: an "
            "equality in MJCF; PyBullet ignores it and needs a JOINT_GEAR constraint",
            mimic.get("joint"), mimic, j.name)


def check(loaded: LoadedURDF, density: float = 1000.0) -> CheckResult:
    """Run the whole catalogue; never raises on a bad model, every problem is a Finding."""
    findings: list[Finding] = []

    def add(code, severity, element, message, before=None, elem=None, name=None):
        findings.append(Finding(code, severity, element, message, before,
                                loaded.line_of(elem) if elem is not None else None, name))

    _check_meshes(loaded, add)
    links, joints, root_link = survey(loaded, findings)
    for tag, code in (("gazebo", "GAZEBO_TAG"), ("transmission", "TRANSMISSION_TAG")):
        elems = loaded.root.findall(tag)
        if elems:
            add(code, "info", f"robot/{tag}", f"{len(elems)} <{tag}> element(s); engines ignore "
                "them, they will be removed", len(elems), elems[0])
    mimic_targets = {j.name for j in joints.values()}
    for j in joints.values():
        _check_joint(j, add)
        mimic = j.element.find("mimic")
        if mimic is not None and mimic.get("joint") not in mimic_targets - {j.name}:
            add("MIMIC_BROKEN", "error", f"joint[{j.name}]/mimic", f"mimics unknown joint "
                f"{mimic.get('joint')!r}; the <mimic> will be removed", mimic.get("joint"),
                mimic, j.name)
    missing_mesh = {f.name for f in findings if f.code in ("MESH_MISSING", "GEOMETRY_INVALID")}
    for info in links.values():
        if info.name in missing_mesh:
            continue
        _mesh_units(info, loaded, add)
    unreadable = {f.name for f in findings if f.code in ("MESH_UNREADABLE", "MESH_UNITS")}
    for info in links.values():
        if info.name in missing_mesh or info.name in unreadable:
            continue
        pj = joints.get(info.parent_joint) if info.parent_joint else None
        movable = pj is not None and pj.type in MOVABLE
        _check_inertial(info, info.name == root_link, movable, density, add, loaded.line_of)
        _check_collision(info, add)
    order = {s: i for i, s in enumerate(SEVERITIES)}
    findings.sort(key=lambda f: (order[f.severity], f.line or 0))
    return CheckResult(tuple(findings), links, joints, root_link)

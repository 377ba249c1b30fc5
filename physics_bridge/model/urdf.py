"""The URDF reader: a description parsed once into typed links, joints, geometry and inertials.

Parsing is tolerant. Every problem met on the way (an unreadable number, a dangling joint, a
missing mesh, a broken tree) becomes a `Finding` with its element and source line, and parsing
goes on, so that `urdf-fix` can report every problem at once. `load_robot_model` raises on the
first finding of `LOAD_FATAL`; `urdf_tools.checks` adds its catalogue of judgements on top.

The typed values keep a reference to the XML element they came from, so that repairs can edit
the tree and findings can point at the source line. `write_inertial` is the one place where an
`<inertial>` element is written.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..frames import rpy_matrix
from .findings import Finding
from .inertia import Inertial
from .meshes import mesh_problem
from .resources import PackageResolver
from .source import XmlSource

__all__ = ["MOVABLE_TYPES", "JOINT_TYPES", "LOAD_FATAL", "Geometry", "MeshRef", "UrdfLink",
           "UrdfJoint", "UrdfDescription", "read_urdf", "mesh_refs", "write_inertial",
           "rpy_matrix", "origin_transform", "UnreadableValue", "floats", "root_link_first"]

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")
JOINT_TYPES = MOVABLE_TYPES + ("fixed",)
# Findings no automatic repair can fix: only the author of the file can decide. An engine
# handed such a file crashes (PyBullet segfaults on duplicate joint names) or refuses it.
LOAD_FATAL = frozenset({
    "TREE_NO_LINKS", "TREE_MULTIPLE_ROOTS", "TREE_CYCLE", "NAME_DUPLICATE", "NAME_MISSING",
    "JOINT_DANGLING", "JOINT_INCOMPLETE", "JOINT_TYPE_INVALID", "JOINT_AXIS_ZERO",
    "MESH_MISSING", "MESH_UNREADABLE", "GEOMETRY_INVALID", "ORIGIN_INVALID",
})


# [m] Farther than this, or larger, and a value is a typo or a units mistake, not a robot; the
# engines would take it and simulate nonsense (a 1e30 m collision sphere, a link 1e30 m away).
MAX_DISTANCE = 1e3


class UnreadableValue(Exception):
    """A numeric attribute that does not parse; the message quotes the raw text."""


def floats(elem, attr: str, n: int, default=None) -> np.ndarray:
    """`n` finite floats from an attribute (or `default` when it is absent)."""
    raw = elem.get(attr) if elem is not None else None
    if raw is None:
        if default is None:
            raise UnreadableValue(f"missing attribute {attr}")
        return np.asarray(default, dtype=float)
    try:
        vals = np.array([float(x) for x in raw.split()], dtype=float)
    except ValueError:
        raise UnreadableValue(f"{attr}={raw!r} is not {n} number(s)") from None
    if vals.size != n or not np.all(np.isfinite(vals)):
        raise UnreadableValue(f"{attr}={raw!r} is not {n} finite number(s)")
    return vals


def origin_transform(elem) -> np.ndarray:
    """4x4 transform of an element's `<origin>` (identity when absent)."""
    origin = elem.find("origin") if elem is not None else None
    xyz = floats(origin, "xyz", 3, (0, 0, 0)) if origin is not None else np.zeros(3)
    rpy = floats(origin, "rpy", 3, (0, 0, 0)) if origin is not None else np.zeros(3)
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(rpy)
    t[:3, 3] = xyz
    return t


@dataclass(frozen=True)
class Geometry:
    """One `<visual>` or `<collision>` shape in its link's frame. size: box full edges (x, y, z),
    cylinder (radius, length), sphere (radius,), mesh (); sizes in [m]."""

    kind: str                        # "mesh" | "box" | "cylinder" | "sphere"
    size: tuple
    transform: np.ndarray = field(repr=False)
    mesh: Path | None = None         # resolved path of a mesh (may not exist)
    scale: tuple = (1.0, 1.0, 1.0)

    @property
    def data(self):
        """(path, scale) for a mesh, the size tuple otherwise (what inertia.geometry_solids takes)."""
        return (str(self.mesh), self.scale) if self.kind == "mesh" else self.size

    def as_part(self) -> tuple:
        return self.kind, self.data, self.transform


@dataclass(frozen=True)
class MeshRef:
    """One `<mesh>` element: where it sits, what it points to, and whether that file exists."""

    element: ET.Element = field(repr=False, compare=False)
    link: str
    role: str                 # "visual" | "collision"
    index: int                # position of the visual/collision within its link
    ref: str                  # filename attribute as written
    path: Path                # resolved absolute path (may not exist)
    line: int

    @property
    def exists(self) -> bool:
        return self.path.is_file()

    @property
    def format(self) -> str:
        return self.path.suffix.lower().lstrip(".")


@dataclass
class UrdfLink:
    """A link as written. mass/com/tensor are None when absent or unreadable; tensor is about
    the COM in the link's axes [kg·m²]."""

    name: str
    element: ET.Element = field(repr=False)
    inertial_element: ET.Element | None = field(default=None, repr=False)
    mass: float | None = None
    com: np.ndarray | None = None
    tensor: np.ndarray | None = None
    collision: list = field(default_factory=list)   # Geometry
    visual: list = field(default_factory=list)      # Geometry
    parent_joint: str | None = None

    @property
    def has_geometry(self) -> bool:
        return bool(self.collision or self.visual)

    @property
    def inertial(self) -> Inertial | None:
        if self.inertial_element is None or self.mass is None or self.tensor is None:
            return None
        return Inertial(float(self.mass), tuple(float(v) for v in self.com),
                        tuple(map(tuple, np.asarray(self.tensor, float).tolist())))


@dataclass
class UrdfJoint:
    """A joint as written. Limits and dynamics are None when absent or unreadable."""

    name: str
    element: ET.Element = field(repr=False)
    type: str
    parent: str | None
    child: str | None
    axis: np.ndarray | None = None
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None
    damping: float | None = None
    friction: float | None = None
    armature: float | None = None     # not URDF; written by this project's calibrated models
    mimic: tuple | None = None        # (leader, multiplier, offset)

    @property
    def movable(self) -> bool:
        return self.type in MOVABLE_TYPES


@dataclass(frozen=True)
class UrdfDescription:
    """Everything read from one URDF tree, plus the findings met while reading it."""

    name: str
    links: dict                       # name -> UrdfLink, in file order
    joints: dict                      # name -> UrdfJoint, in file order
    root_link: str | None
    meshes: tuple                     # MeshRef
    findings: tuple                   # Finding

    @property
    def fatal(self) -> tuple:
        return tuple(f for f in self.findings if f.code in LOAD_FATAL)


def mesh_refs(root, resolver: PackageResolver, base_dir: Path,
              line_of: Callable[[ET.Element], int | None]) -> tuple:
    """Every <mesh> of every link's visuals and collisions, with its resolved path (a path that
    does not exist when the filename is empty)."""
    meshes = []
    for link in root.findall("link"):
        for role in ("visual", "collision"):
            for index, item in enumerate(link.findall(role)):
                for mesh in item.iter("mesh"):
                    ref = mesh.get("filename") or ""
                    resolved = resolver.resolve(ref) if ref.strip() else base_dir / "<none>"
                    meshes.append(MeshRef(mesh, link.get("name") or "", role, index, ref,
                                          resolved, line_of(mesh) or 0))
    return tuple(meshes)


def _geometry(item, resolver: PackageResolver) -> Geometry:
    """The Geometry of a <visual>/<collision>; raises UnreadableValue on bad values."""
    geom = item.find("geometry")
    transform = origin_transform(item)
    shape = None if geom is None else next(iter(geom), None)
    if shape is None:
        raise UnreadableValue("<geometry> is missing or empty")
    if shape.tag == "mesh":
        scale = floats(shape, "scale", 3, (1, 1, 1))
        if np.any(scale == 0):
            raise UnreadableValue(f"mesh scale {scale.tolist()} has a zero entry")
        path = resolver.resolve(shape.get("filename") or "")
        return Geometry("mesh", (), transform, path, tuple(float(s) for s in scale))
    if shape.tag == "box":
        size = floats(shape, "size", 3)
    elif shape.tag == "cylinder":
        size = np.array([floats(shape, "radius", 1)[0], floats(shape, "length", 1)[0]])
    elif shape.tag == "sphere":
        size = floats(shape, "radius", 1)
    else:
        raise UnreadableValue(f"unknown geometry <{shape.tag}>")
    if np.any(size <= 0):
        raise UnreadableValue(f"<{shape.tag}> dimensions must be > 0, got {size.tolist()}")
    if np.any(size > MAX_DISTANCE):
        raise UnreadableValue(f"<{shape.tag}> dimensions {size.tolist()} m are more than 1 km; "
                              "expected metres (a robot link)")
    return Geometry(shape.tag, tuple(float(s) for s in size), transform)


def _number(elem, attr: str, add, where: str, name: str):
    """One float attribute, None when absent; an unreadable one is reported and read as None."""
    if elem is None or elem.get(attr) is None:
        return None
    try:
        return float(floats(elem, attr, 1)[0])
    except UnreadableValue as exc:
        add(f"{exc}; expected a number", elem.get(attr), elem)
        return None


def _dangling_link(path: Path) -> bool:
    """A symlink on the way to `path` (itself or a folder) that leads nowhere."""
    try:
        return any(p.is_symlink() and not p.exists() for p in (path, *path.parents))
    except OSError:
        return True


def _missing_mesh_advice(ref: str) -> str:
    """What to do about a mesh reference that resolves to no file: only a package:// URI can be
    redirected with urdf-fix's --package; any other path is read as it is written."""
    if ref.startswith("package://"):
        package = ref[len("package://"):].split("/", 1)[0]
        return (f"pass --package {package}=DIR (the folder holding the package {package!r}) "
                "or fix the path")
    if ref.startswith("file://") or Path(ref).is_absolute():
        return "the path is absolute: fix it, or make it relative to the URDF's folder"
    return ("a relative path is read from the URDF's folder: put the mesh there or fix the "
            "path")


def read_urdf(source: XmlSource, resolver: PackageResolver) -> UrdfDescription:
    """Parse a URDF tree into typed values; never raises on a bad model: every problem is a
    Finding in the result."""
    root = source.root
    out: list[Finding] = []

    def add(code, severity, element, message, before=None, elem=None, name=None):
        out.append(Finding(code, severity, element, message, before,
                           source.line_of(elem) if elem is not None else None, name))

    meshes = mesh_refs(root, resolver, source.path.parent, source.line_of)
    for m in meshes:
        where = f"link[{m.link}]/{m.role}[{m.index}]/mesh"
        if not m.ref.strip():
            add("MESH_MISSING", "error", where, "<mesh> has no filename; expected a path or a "
                "package:// URI", m.ref, m.element, m.link)
        elif not m.exists:
            found = ("is a symlink that leads to no file (a loop, or a missing target)"
                     if _dangling_link(m.path) else "not found")
            add("MESH_MISSING", "error", where, f"mesh {m.ref!r} {found} (looked at {m.path}); "
                + _missing_mesh_advice(m.ref), m.ref, m.element, m.link)
        elif (problem := mesh_problem(m.path)) is not None:
            add("MESH_UNREADABLE", "error", where, f"mesh {m.ref!r} {problem}", m.ref, m.element,
                m.link)

    links = _read_links(root, resolver, add)
    joints, root_link = _read_joints(root, links, add)
    return UrdfDescription(root.get("name") or source.path.stem, links, joints, root_link,
                           meshes, tuple(out))


def _report_duplicates(elems, tag: str, add) -> None:
    """NAME_DUPLICATE for every name used by more than one <tag> (PyBullet segfaults on two
    joints of one name; MuJoCo refuses repeated names)."""
    for name, count in Counter(e.get("name") for e in elems if e.get("name")).items():
        if count > 1:
            dup = [e for e in elems if e.get("name") == name][-1]
            add("NAME_DUPLICATE", "error", f"{tag}[{name}]",
                f"{count} {tag}s are named {name!r}; names must be unique", count, dup, name)


def _read_links(root, resolver, add) -> dict:
    links: dict[str, UrdfLink] = {}
    link_elems = root.findall("link")
    if not link_elems:
        add("TREE_NO_LINKS", "error", "robot", "the robot has no <link>; expected at least one",
            elem=root)
    _report_duplicates(link_elems, "link", add)
    for elem in link_elems:
        name = elem.get("name")
        if not name:
            add("NAME_MISSING", "error", "link", "a <link> has no name attribute", elem=elem)
            continue
        info = links.setdefault(name, UrdfLink(name, elem))
        _read_inertial(info, elem.find("inertial"), add)
        for role in ("collision", "visual"):
            for i, item in enumerate(elem.findall(role)):
                try:
                    getattr(info, role).append(_geometry(item, resolver))
                except UnreadableValue as exc:
                    add("GEOMETRY_INVALID", "error", f"link[{name}]/{role}[{i}]",
                        f"{exc}; fix or delete this <{role}>", None, item, name)
    return links


def _read_inertial(info: UrdfLink, inertial, add) -> None:
    info.inertial_element = inertial
    if inertial is None:
        return
    name, where = info.name, f"link[{info.name}]/inertial"
    mass_e = inertial.find("mass")
    try:
        if mass_e is None:
            raise UnreadableValue("<mass> is missing")
        info.mass = float(floats(mass_e, "value", 1)[0])
    except UnreadableValue as exc:
        add("MASS_INVALID", "error", where + "/mass", f"mass: {exc}; expected a number > 0 in "
            "kg", None if mass_e is None else mass_e.get("value"),
            inertial if mass_e is None else mass_e, name)
    try:
        frame = origin_transform(inertial)
        info.com = frame[:3, 3]
        ie = inertial.find("inertia")
        if ie is None:
            raise UnreadableValue("<inertia> is missing")
        c = {k: float(floats(ie, k, 1, (0.0,))[0])
             for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        t = np.array([[c["ixx"], c["ixy"], c["ixz"]], [c["ixy"], c["iyy"], c["iyz"]],
                      [c["ixz"], c["iyz"], c["izz"]]])
        r = frame[:3, :3]
        info.tensor = r @ t @ r.T   # the inertial frame's rpy folded into the link axes
    except UnreadableValue as exc:
        add("INERTIA_INVALID", "error", where, f"{exc}; expected six finite numbers ixx..izz "
            "in kg·m²", None, inertial, name)


def _read_joints(root, links: dict, add) -> tuple[dict, str | None]:
    joints: dict[str, UrdfJoint] = {}
    joint_elems_all = root.findall("joint")
    _report_duplicates(joint_elems_all, "joint", add)
    parents_of: dict[str, list[str]] = {}
    edges: list = []  # (joint element, parent link, child link) of every complete joint
    for elem in joint_elems_all:
        name, jtype = elem.get("name"), elem.get("type")
        where = f"joint[{name}]"
        parent, child = elem.find("parent"), elem.find("child")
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
        joint = UrdfJoint(name, elem, jtype, parent, child)
        try:
            transform = origin_transform(elem)
            if np.abs(transform[:3, 3]).max() > MAX_DISTANCE:
                raise UnreadableValue(f"origin xyz {transform[:3, 3].tolist()} is more than "
                                      "1 km from the parent link")
            if joint.movable:
                joint.axis = floats(elem.find("axis"), "xyz", 3, (1, 0, 0))
                if np.linalg.norm(joint.axis) < 1e-9:
                    add("JOINT_AXIS_ZERO", "error", where + "/axis", "axis is zero; expected a "
                        "unit vector such as '0 0 1'", joint.axis.tolist(), elem, name)
        except UnreadableValue as exc:
            add("ORIGIN_INVALID", "error", where, f"{exc}; fix the <origin>/<axis>", None, elem,
                name)
        _read_limits_and_dynamics(joint, add)
        joints.setdefault(name, joint)
        edges.append((elem, parent, child))
        parents_of.setdefault(child, []).append(name)
        if child in links and links[child].parent_joint is None:
            links[child].parent_joint = name
    for joint in joints.values():
        mimic = joint.element.find("mimic")
        if mimic is None:
            continue
        leader = mimic.get("joint")
        if leader not in joints or leader == joint.name:
            add("MIMIC_BROKEN", "error", f"joint[{joint.name}]/mimic", f"mimics unknown joint "
                f"{leader!r}; the <mimic> will be removed", leader, mimic, joint.name)
            continue
        try:
            joint.mimic = (leader, float(floats(mimic, "multiplier", 1, (1.0,))[0]),
                           float(floats(mimic, "offset", 1, (0.0,))[0]))
        except UnreadableValue as exc:
            add("MIMIC_BROKEN", "error", f"joint[{joint.name}]/mimic", f"{exc}; the <mimic> "
                "will be removed", None, mimic, joint.name)
    return joints, _check_tree(links, edges, parents_of, add)


def _read_limits_and_dynamics(joint: UrdfJoint, add) -> None:
    elem, where, name = joint.element, f"joint[{joint.name}]", joint.name
    limit = elem.find("limit")
    if limit is not None:
        def bad_limit(message, raw, e):
            add("LIMIT_INVALID", "error", where + "/limit", message, raw, e, name)
        for attr in ("lower", "upper", "effort", "velocity"):
            setattr(joint, attr, _number(limit, attr, bad_limit, where, name))
        lo, hi = joint.lower, joint.upper
        if joint.type in ("revolute", "prismatic") and lo is not None and hi is not None \
                and lo > hi:
            add("LIMIT_INVERTED", "error", where + "/limit", f"lower={lo} > upper={hi}",
                [lo, hi], limit, name)
    dyn = elem.find("dynamics")
    if dyn is not None and joint.movable:
        bad = {}
        for attr in ("damping", "friction", "armature"):
            raw = dyn.get(attr)
            if raw is None:
                continue
            try:
                value = float(floats(dyn, attr, 1)[0])
            except UnreadableValue:
                value = math.nan
            if not value >= 0:
                bad[attr] = raw
            else:
                setattr(joint, attr, value)
        if bad:
            add("DYNAMICS_INVALID", "error", where + "/dynamics", f"{', '.join(bad)} must be "
                "finite numbers >= 0", bad, dyn, name)


def _check_tree(links: dict, edges: list, parents_of: dict, add) -> str | None:
    """Roots, cycles and unreachable links. `edges` holds (joint, parent, child) for every
    <joint> element, duplicates included, so that a second joint of a repeated name still
    counts as a connection: a duplicate name or a dangling parent is reported by its own
    finding and must not read as a cycle here."""
    for child, js in parents_of.items():
        if len(js) > 1:
            add("TREE_CYCLE", "error", f"link[{child}]", f"link {child!r} is the child of "
                f"{len(js)} joints ({', '.join(js)}); a URDF must be a tree", js,
                _last_joint_to(edges, child), child)
    parent_link: dict[str, str] = {}
    for _joint, parent, child in edges:
        parent_link.setdefault(child, parent)

    def in_cycle(link: str) -> bool:
        seen: set[str] = set()
        while link in links and link not in seen:
            seen.add(link)
            link = parent_link.get(link)
            if link is None:
                return False
        return link in seen  # walking up came back: a cycle (a dangling parent stops it)

    roots = [n for n in links if n not in parents_of]
    root_link = roots[0] if len(roots) == 1 else None
    if links and len(roots) > 1:
        add("TREE_MULTIPLE_ROOTS", "error", "robot", f"{len(roots)} links have no parent joint "
            f"({', '.join(roots[:8])}); connect them with joints so that one root remains", roots,
            links[roots[-1]].element)
    elif links and not roots:
        cyclic = [n for n in links if in_cycle(n)]
        if cyclic:
            add("TREE_CYCLE", "error", "robot", f"every link has a parent: the joints form a "
                f"cycle through {cyclic[:6]}", cyclic)
    elif root_link:
        children: dict[str, list[str]] = {}
        for _joint, parent, child in edges:
            children.setdefault(parent, []).append(child)
        seen, stack = set(), [root_link]
        while stack:
            n = stack.pop()
            if n in seen:
                continue
            seen.add(n)
            stack.extend(children.get(n, ()))
        lost = [n for n in links if n not in seen and in_cycle(n)]
        if lost:
            add("TREE_CYCLE", "error", f"link[{lost[0]}]", f"links {lost[:6]} are not reachable "
                f"from the root {root_link!r}: their joints form a cycle", lost,
                links[lost[0]].element, lost[0])
    return root_link


def _last_joint_to(edges: list, child: str):
    """The element of the last joint whose child is `child` (for the finding's line)."""
    found = [joint for joint, _parent, c in edges if c == child]
    return found[-1] if found else None


def root_link_first(root: ET.Element) -> bool:
    """Move the root <link> (the one no joint has as its child) before every other <link>;
    True when it moved. PyBullet 3.2.7 corrupts its heap under URDF_MAINTAIN_LINK_ORDER (double
    free, or SIGSEGV) when the root is not the file's first link, as in the UR descriptions,
    which list `world` last; the order of links means nothing else to either engine."""
    links = root.findall("link")
    children = {c.get("link") for j in root.findall("joint") for c in j.findall("child")}
    roots = [link for link in links if link.get("name") not in children]
    if not links or len(roots) != 1 or roots[0] is links[0]:
        return False
    root.remove(roots[0])
    root.insert(list(root).index(links[0]), roots[0])
    return True


def _fmt(x: float) -> str:
    return f"{float(x):.9g}"


def write_inertial(link: ET.Element, mass: float, com, tensor) -> ET.Element:
    """Replace (or add) the link's <inertial>: mass [kg], COM (3,) [m] in the link frame and
    the tensor (3, 3) [kg·m²] about the COM in the link's axes (so rpy is written as 0)."""
    old = link.find("inertial")
    index = list(link).index(old) if old is not None else 0
    if old is not None:
        link.remove(old)
    new = ET.Element("inertial")
    ET.SubElement(new, "origin", xyz=" ".join(_fmt(v) for v in com), rpy="0 0 0")
    ET.SubElement(new, "mass", value=_fmt(mass))
    t = np.asarray(tensor, dtype=float)
    ET.SubElement(new, "inertia", ixx=_fmt(t[0, 0]), ixy=_fmt(t[0, 1]), ixz=_fmt(t[0, 2]),
                  iyy=_fmt(t[1, 1]), iyz=_fmt(t[1, 2]), izz=_fmt(t[2, 2]))
    new.tail = old.tail if old is not None else None
    link.insert(index, new)
    return new

"""What the engines need to know about a robot, read once from its URDF (or MJCF).

The URDF is parsed here rather than by each engine so that both backends get the same joint
order, limits, joint dynamics and home pose, and so that mesh paths are resolved once.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import ModelLoadError
from .resources import PackageResolver

log = logging.getLogger(__name__)

MOVABLE_TYPES = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class JointSpec:
    """One movable joint. Angles in [rad] (or [m] for prismatic), effort in [N·m] or [N]."""

    name: str
    type: str
    parent: str
    child: str
    lower: float
    upper: float
    effort: float            # inf when the file gives no usable limit
    velocity: float          # inf when the file gives no usable limit
    damping: float = 0.0     # [N·m·s/rad]
    friction: float = 0.0    # Coulomb [N·m]
    armature: float = 0.0    # reflected rotor inertia [kg·m²]
    mimic: tuple | None = None  # (leader joint, multiplier, offset)


@dataclass(frozen=True)
class RobotModel:
    """A robot description with resolved mesh paths. `source_text` is the URDF (or MJCF) text
    with every mesh reference made absolute, ready for either engine."""

    name: str
    path: Path
    format: str                      # "urdf" | "mjcf"
    source_text: str
    joints: tuple[JointSpec, ...]
    link_names: tuple[str, ...]
    root_link: str
    home: np.ndarray
    fixed_links: tuple[str, ...] = ()
    fixed_joints: tuple[tuple[str, str], ...] = ()  # (parent, child) of every fixed joint
    mesh_files: tuple[Path, ...] = field(default=())
    # link name -> (mass [kg], inertia (3, 3) about the COM [kg·m²]) for links with <inertial>
    inertials: dict = field(default_factory=dict)

    def weld_groups(self) -> dict[str, str]:
        """Each link -> the link at the root of the rigid group it is welded into by fixed
        joints (the Panda's link7, link8, hand and grasp frame form one group)."""
        parent = {child: par for par, child in self.fixed_joints}
        groups = {}
        for link in self.link_names:
            root = link
            while root in parent:
                root = parent[root]
            groups[link] = root
        return groups

    def invalid_inertias(self) -> list[str]:
        """Links whose inertia tensor is not physical: not positive semi-definite, or principal
        moments that break the triangle inequality (A + B >= C). Both engines mishandle these:
        MuJoCo refuses the model, PyBullet silently zeroes the inertia."""
        bad = []
        for name, (mass, inertia) in self.inertials.items():
            moments = np.linalg.eigvalsh(inertia)
            tol = 1e-9 * max(1e-12, float(np.abs(moments).max()))
            if mass < 0 or moments[0] < -tol or moments[0] + moments[1] < moments[2] - tol:
                bad.append(name)
        return bad

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def _array(self, attr: str) -> np.ndarray:
        return np.array([getattr(j, attr) for j in self.joints], dtype=float)

    @property
    def lower(self) -> np.ndarray:
        return self._array("lower")

    @property
    def upper(self) -> np.ndarray:
        return self._array("upper")

    @property
    def effort_limits(self) -> np.ndarray:
        return self._array("effort")

    @property
    def velocity_limits(self) -> np.ndarray:
        return self._array("velocity")

    @property
    def damping(self) -> np.ndarray:
        return self._array("damping")

    @property
    def friction(self) -> np.ndarray:
        return self._array("friction")

    @property
    def armature(self) -> np.ndarray:
        return self._array("armature")


def _float(elem, attr: str, default: float, path: Path, where: str) -> float:
    raw = elem.get(attr)
    if raw is None:
        return default
    try:
        value = float(raw)
    except ValueError:
        raise ModelLoadError(path, f"attribute {attr}={raw!r} is not a number", where,
                             "Fix the value in the file") from None
    if not np.isfinite(value):
        raise ModelLoadError(path, f"attribute {attr}={raw!r} is not finite", where)
    return value


def default_home(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Zero where the limits allow it, otherwise the nearest limit."""
    return np.clip(np.zeros_like(lower), lower, upper)


def load_robot_model(path, packages: Mapping[str, str] | None = None,
                     home=None) -> RobotModel:
    """Read a URDF or MJCF file; raises ModelLoadError naming the file and the element."""
    path = Path(path)
    if not path.is_file():
        raise ModelLoadError(path, "file not found", hint="Check the path")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelLoadError(path, f"cannot read file: {exc}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise ModelLoadError(path, f"malformed XML at line {line}, column {col}: {exc}",
                             hint="Fix the XML syntax") from None
    if root.tag == "mujoco":
        from .mjcf import robot_model_from_mjcf
        return robot_model_from_mjcf(path, home)
    if root.tag != "robot":
        raise ModelLoadError(path, f"root element is <{root.tag}>, expected <robot> or <mujoco>")
    return _from_urdf(path, root, packages, home)


def _from_urdf(path: Path, root, packages, home) -> RobotModel:
    resolver = PackageResolver(path.parent, packages)
    mesh_files = []
    for mesh in root.iter("mesh"):
        ref = mesh.get("filename")
        if ref is None:
            raise ModelLoadError(path, "<mesh> has no filename attribute", "mesh")
        resolved = resolver.resolve(ref)
        if not resolved.is_file():
            raise ModelLoadError(path, f"mesh {ref!r} not found (looked at {resolved})",
                                 f"<mesh filename={ref!r}>",
                                 "Pass the package folder or fix the path")
        mesh.set("filename", str(resolved))
        mesh_files.append(resolved)

    links = [link.get("name") for link in root.findall("link")]
    inertials = {}
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"<link name={link.get('name')!r}> <inertial>"
        mass_el, tensor = inertial.find("mass"), inertial.find("inertia")
        mass = _float(mass_el, "value", 0.0, path, where) if mass_el is not None else 0.0
        if tensor is not None:
            c = {k: _float(tensor, k, 0.0, path, where)
                 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
            inertia = np.array([[c["ixx"], c["ixy"], c["ixz"]], [c["ixy"], c["iyy"], c["iyz"]],
                                [c["ixz"], c["iyz"], c["izz"]]])
            inertials[link.get("name")] = (mass, inertia)
    if not links or any(n is None for n in links):
        raise ModelLoadError(path, "every <link> needs a name and the robot needs one link", "link")
    if len(set(links)) != len(links):
        dup = sorted({n for n in links if links.count(n) > 1})
        raise ModelLoadError(path, f"duplicate link names {dup}", "link")

    joints, fixed_children, fixed_pairs, children = [], [], [], set()
    for elem in root.findall("joint"):
        name = elem.get("name")
        jtype = elem.get("type")
        where = f"<joint name={name!r}>"
        parent, child = elem.find("parent"), elem.find("child")
        if name is None or jtype is None or parent is None or child is None:
            raise ModelLoadError(path, "joint needs name, type, <parent> and <child>", where)
        parent, child = parent.get("link"), child.get("link")
        for ref in (parent, child):
            if ref not in links:
                raise ModelLoadError(path, f"references unknown link {ref!r}", where,
                                     "Fix the <parent>/<child> link name")
        children.add(child)
        if jtype == "fixed":
            fixed_children.append(child)
            fixed_pairs.append((parent, child))
            continue
        if jtype not in MOVABLE_TYPES:
            raise ModelLoadError(path, f"joint type {jtype!r} is not supported; expected one of "
                                 f"{', '.join(MOVABLE_TYPES + ('fixed',))}", where)
        limit = elem.find("limit")
        if jtype == "continuous" or limit is None:
            lower, upper = -np.inf, np.inf
        else:
            lower = _float(limit, "lower", -np.inf if jtype == "continuous" else 0.0, path, where)
            upper = _float(limit, "upper", np.inf if jtype == "continuous" else 0.0, path, where)
            if lower > upper:
                raise ModelLoadError(path, f"limit lower={lower} > upper={upper}", where)
            if lower == upper == 0.0 and jtype != "continuous":
                lower, upper = -np.inf, np.inf  # URDF idiom for "no position limit"
        effort = _float(limit, "effort", 0.0, path, where) if limit is not None else 0.0
        velocity = _float(limit, "velocity", 0.0, path, where) if limit is not None else 0.0
        if effort <= 0:
            log.warning("%s: joint %s has no effort limit; torques will not be clipped", path, name)
            effort = np.inf
        velocity = velocity if velocity > 0 else np.inf
        dyn = elem.find("dynamics")
        damping = _float(dyn, "damping", 0.0, path, where) if dyn is not None else 0.0
        friction = _float(dyn, "friction", 0.0, path, where) if dyn is not None else 0.0
        armature = _float(dyn, "armature", 0.0, path, where) if dyn is not None else 0.0
        if min(damping, friction, armature) < 0:
            raise ModelLoadError(path, "damping, friction and armature must be >= 0", where)
        mimic = elem.find("mimic")
        mimic_spec = None
        if mimic is not None:
            mimic_spec = (mimic.get("joint"), _float(mimic, "multiplier", 1.0, path, where),
                          _float(mimic, "offset", 0.0, path, where))
        joints.append(JointSpec(name, jtype, parent, child, lower, upper, effort, velocity,
                                damping, friction, armature, mimic_spec))

    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise ModelLoadError(path, f"the link tree must have exactly one root, found {roots}",
                             "joint", "Connect every link with a joint")
    if not joints:
        raise ModelLoadError(path, "the robot has no movable joint", "joint")
    lower = np.array([j.lower for j in joints])
    upper = np.array([j.upper for j in joints])
    if home is None:
        home_q = default_home(lower, upper)
    else:
        home_q = np.asarray(home, dtype=float).reshape(-1)
        if home_q.shape != (len(joints),):
            raise ModelLoadError(path, f"home pose has {home_q.size} values for {len(joints)} joints")
    return RobotModel(
        name=root.get("name") or path.stem, path=path.resolve(), format="urdf",
        source_text=ET.tostring(root, encoding="unicode"), joints=tuple(joints),
        link_names=tuple(links), root_link=roots[0], home=home_q,
        fixed_links=tuple(fixed_children), fixed_joints=tuple(fixed_pairs),
        mesh_files=tuple(mesh_files), inertials=inertials)

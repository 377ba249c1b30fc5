"""`load_robot_model`: a URDF, xacro or MJCF file to the one RobotModel both engines load."""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import ModelLoadError
from .resources import PackageResolver
from .robot import JointSpec, RobotModel, default_home
from .source import XmlSource, read_source
from .urdf import LOAD_FATAL, UrdfDescription, UrdfJoint, read_urdf

log = logging.getLogger(__name__)

__all__ = ["load_robot_model", "robot_model_from_urdf"]


def load_robot_model(path, packages: Mapping[str, str] | None = None, home=None,
                     xacro_args: Mapping[str, str] | None = None) -> RobotModel:
    """Read a URDF, xacro or MJCF file; raises ModelLoadError naming the file, the element and
    the line of the first problem an engine could not survive."""
    source = read_source(path, xacro_args)
    if source.root.tag == "mujoco":
        from .mjcf import robot_model_from_mjcf
        return robot_model_from_mjcf(source.path, home, source.root)
    if source.root.tag != "robot":
        raise ModelLoadError(source.path, f"root element is <{source.root.tag}>, expected "
                             "<robot> or <mujoco>", hint="Pass a URDF or MJCF file")
    return robot_model_from_urdf(source, packages, home)


def _joint_spec(j: UrdfJoint, path: Path) -> JointSpec:
    if j.type == "continuous" or j.element.find("limit") is None:
        lower, upper = -np.inf, np.inf
    else:
        lower = 0.0 if j.lower is None else j.lower
        upper = 0.0 if j.upper is None else j.upper
        if lower == upper == 0.0:
            lower, upper = -np.inf, np.inf  # URDF idiom for "no position limit"
    effort = j.effort if j.effort is not None and j.effort > 0 else np.inf
    if not np.isfinite(effort):
        log.warning("%s: joint %s has no effort limit; torques will not be clipped", path, j.name)
    velocity = j.velocity if j.velocity is not None and j.velocity > 0 else np.inf
    return JointSpec(j.name, j.type, j.parent, j.child, float(lower), float(upper),
                     float(effort), float(velocity), j.damping or 0.0, j.friction or 0.0,
                     j.armature or 0.0, j.mimic)


def _check_moving_mass(path: Path, description: UrdfDescription, joints) -> None:
    """Every movable joint must carry some mass below it: with none, M(q) is singular (MuJoCo
    refuses the model without naming the body; PyBullet cannot integrate it)."""
    below: dict[str, list[str]] = {}
    for j in description.joints.values():
        below.setdefault(j.parent, []).append(j.child)

    def mass(link: str) -> float:
        own = description.links[link].mass if link in description.links else None
        return (own or 0.0) + sum(mass(c) for c in below.get(link, ()))

    for j in joints:
        if mass(j.child) <= 0.0:
            raise ModelLoadError(path, f"nothing below joint {j.name!r} has mass (link "
                                 f"{j.child!r} and its children are massless or have no "
                                 "<inertial>)", f"joint[{j.name}]",
                                 "Run `urdf-fix` to compute inertials from the geometry")


def robot_model_from_urdf(source: XmlSource, packages: Mapping[str, str] | None = None,
                          home=None) -> RobotModel:
    """The RobotModel of a parsed URDF; mesh references become absolute paths."""
    path = source.path
    root = source.root
    description: UrdfDescription = read_urdf(source, PackageResolver(path.parent, packages))
    if description.findings:
        first = description.findings[0]
        more = len(description.findings) - 1
        raise ModelLoadError(path, f"{first.message}" + (f" (and {more} more problem"
                             f"{'s' if more > 1 else ''}; `urdf-fix --check` lists them)"
                             if more else ""),
                             f"line {first.line}, {first.element}" if first.line
                             else first.element,
                             # urdf-fix refuses what only the author can fix (a duplicate
                             # name, a broken tree): do not send the user there for it
                             "Fix the element in the file" if first.code in LOAD_FATAL
                             else "Fix the element in the file, or run `urdf-fix` on it")
    for mesh in description.meshes:
        mesh.element.set("filename", str(mesh.path))
    movable = [j for j in description.joints.values() if j.movable]
    if not movable:
        raise ModelLoadError(path, "the robot has no movable joint", "joint",
                             "An arm needs at least one revolute, continuous or prismatic joint")
    joints = tuple(_joint_spec(j, path) for j in movable)
    fixed = [(j.parent, j.child) for j in description.joints.values() if j.type == "fixed"]
    negative = [n for n, link in description.links.items()
                if link.mass is not None and link.mass < 0]
    if negative:
        link = description.links[negative[0]]
        raise ModelLoadError(path, f"mass {link.mass} kg is negative; both engines need >= 0",
                             f"line {source.line_of(link.inertial_element)}, "
                             f"link[{link.name}]/inertial/mass",
                             "Fix the mass, or run `urdf-fix` to compute it from the geometry")
    inertials = {name: link.inertial for name, link in description.links.items()
                 if link.inertial is not None}
    _check_moving_mass(path, description, joints)
    lower = np.array([j.lower for j in joints])
    upper = np.array([j.upper for j in joints])
    if home is None:
        home_q = default_home(lower, upper)
        index = {j.name: i for i, j in enumerate(joints)}
        for i, j in enumerate(joints):  # a mimic follower starts where its leader puts it
            if j.mimic is not None and j.mimic[0] in index:
                leader, multiplier, offset = j.mimic
                home_q[i] = np.clip(multiplier * home_q[index[leader]] + offset, lower[i],
                                    upper[i])
    else:
        home_q = np.asarray(home, dtype=float).reshape(-1)
        if home_q.shape != (len(joints),):
            raise ModelLoadError(path, f"home pose has {home_q.size} values for {len(joints)} "
                                 "joints", hint=f"Give one value per joint: "
                                 f"{', '.join(j.name for j in joints)}")
    return RobotModel(
        name=description.name, path=path, format="urdf",
        source_text=ET.tostring(root, encoding="unicode"), joints=joints,
        link_names=tuple(description.links), root_link=description.root_link, home=home_q,
        fixed_links=tuple(child for _, child in fixed), fixed_joints=tuple(fixed),
        mesh_files=tuple(m.path for m in description.meshes), inertials=inertials)

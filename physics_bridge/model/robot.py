"""What the engines need to know about a robot: the value types the readers produce.

The description is read once (`model.urdf`, `model.mjcf`) rather than by each engine, so that
both backends get the same joint order, limits, joint dynamics, inertials and home pose, and so
that mesh paths are resolved once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .inertia import Inertial, is_physical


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
    # link name -> Inertial (mass, COM, tensor about the COM in link axes) for links with one
    inertials: dict[str, Inertial] = field(default_factory=dict)
    # the MJCF this URDF was converted from, for an engine that reads URDF only
    converted_from: Path | None = None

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

    def self_collision_exclusions(self) -> list[tuple[str, str]]:
        """Link pairs that never collide with self-collision on, in every engine: links welded
        into one rigid group by fixed joints, and the groups on either side of a movable joint.
        (MuJoCo alone skips parent-child bodies, except under the world; PyBullet alone skips a
        link and its direct parent, so the Panda's hand, welded to link7 through link8, would
        touch link7 for ever.)"""
        groups = self.weld_groups()
        # a joint may hang from a body that is not a link (an MJCF arm on MuJoCo's world)
        adjacent = {(groups.get(j.parent, j.parent), groups[j.child]) for j in self.joints}
        adjacent |= {(b, a) for a, b in adjacent}
        pairs = []
        names = list(self.link_names)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                ga, gb = groups[a], groups[b]
                if ga == gb or (ga, gb) in adjacent:
                    pairs.append((a, b))
        return pairs

    def invalid_inertias(self) -> list[str]:
        """Links whose inertia tensor is not physical: not positive semi-definite, or principal
        moments that break the triangle inequality (A + B >= C). Both engines mishandle these:
        MuJoCo refuses the model, PyBullet silently zeroes the inertia."""
        return [name for name, inertial in self.inertials.items()
                if not is_physical(inertial.mass, inertial.matrix)]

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


def default_home(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Zero where the limits allow it, otherwise the nearest limit."""
    return np.clip(np.zeros_like(lower), lower, upper)

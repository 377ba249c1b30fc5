"""Free rigid objects added to a scene next to the robot (cubes, balls, obstacles)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InvalidArgument


def _vec(value, n: int, what: str) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise InvalidArgument(f"{what} must be {n} finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class SceneObject:
    """Common fields of a free body. mass in [kg]; a mass of 0 makes the object static
    (fixed in the world), which suits tables and kinematic obstacles moved by set_object_pose."""

    name: str
    mass: float = 0.1
    position: tuple = (0.0, 0.0, 0.0)
    orientation: tuple = (1.0, 0.0, 0.0, 0.0)  # wxyz
    friction: float = 1.0
    rgba: tuple = (0.8, 0.3, 0.2, 1.0)
    collides_with_robot: bool = True

    def __post_init__(self):
        if not self.name or not isinstance(self.name, str):
            raise InvalidArgument("object name must be a non-empty string")
        if not (np.isfinite(self.mass) and self.mass >= 0):
            raise InvalidArgument(f"object {self.name!r}: mass must be >= 0 kg, got {self.mass}")
        if not (np.isfinite(self.friction) and self.friction >= 0):
            raise InvalidArgument(f"object {self.name!r}: friction must be >= 0, got {self.friction}")
        object.__setattr__(self, "position", _vec(self.position, 3, f"object {self.name!r} position"))
        quat = np.asarray(_vec(self.orientation, 4, f"object {self.name!r} orientation"))
        if np.linalg.norm(quat) < 1e-9:
            raise InvalidArgument(f"object {self.name!r}: orientation quaternion is zero")
        object.__setattr__(self, "orientation", tuple(quat / np.linalg.norm(quat)))
        object.__setattr__(self, "rgba", _vec(self.rgba, 4, f"object {self.name!r} rgba"))

    kind = ""  # the shape, one of SHAPES; each backend maps it to its own geometry type

    @property
    def is_static(self) -> bool:
        return self.mass == 0.0

    def inertia_diagonal(self) -> np.ndarray:
        """Principal moments about the COM [kg·m²]."""
        raise NotImplementedError

    def half_size(self) -> tuple[float, ...]:
        """Half extents (box) or radius (sphere) [m], the size both engines take."""
        raise NotImplementedError


@dataclass(frozen=True)
class Box(SceneObject):
    """A box; size is the full edge lengths (x, y, z) in [m]."""

    size: tuple = field(default=(0.05, 0.05, 0.05))
    kind = "box"

    def __post_init__(self):
        super().__post_init__()
        size = _vec(self.size, 3, f"box {self.name!r} size")
        if min(size) <= 0:
            raise InvalidArgument(f"box {self.name!r}: every edge must be > 0 m, got {size}")
        object.__setattr__(self, "size", size)

    def inertia_diagonal(self) -> np.ndarray:
        x, y, z = self.size
        return self.mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])

    def half_size(self) -> tuple[float, ...]:
        return tuple(s / 2 for s in self.size)


@dataclass(frozen=True)
class Sphere(SceneObject):
    """A ball of the given radius in [m]."""

    radius: float = 0.03
    kind = "sphere"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "radius", _vec(self.radius, 1, f"sphere {self.name!r} radius")[0])
        if not self.radius > 0:
            raise InvalidArgument(f"sphere {self.name!r}: radius must be > 0 m, got {self.radius}")

    def inertia_diagonal(self) -> np.ndarray:
        return np.full(3, 0.4 * self.mass * self.radius**2)

    def half_size(self) -> tuple[float, ...]:
        return (float(self.radius),)


SHAPES = {cls.kind: cls for cls in (Box, Sphere)}

"""One camera for every engine: a pose derived from the robot's size, and its pinhole projection.

Both backends take the same (eye, target, fovy) with +z up and a vertical field of view, so a
`Camera` rendered in MuJoCo and in PyBullet shows the robot in the same pixels; `project` uses
that convention to draw markers (a goal, an end effector) on either engine's image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidArgument

__all__ = ["Camera", "camera_for_points", "camera_for_engine"]

# The robots face +x; this view looks at them from the front right and slightly above, like the
# envs' own render camera.
AZIMUTH_DEG = 40.0
ELEVATION_DEG = 22.0
FOVY_DEG = 45.0
MARGIN = 1.25  # the bounding sphere fills 1/MARGIN of the vertical field of view
FIT_STEP, FIT_TRIES = 1.25, 4  # how camera_for_engine backs off a robot cut by the frame


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: eye and target [m] in the world, fovy [deg] vertical, image size [px]."""

    eye: tuple
    target: tuple
    fovy: float = FOVY_DEG
    width: int = 400
    height: int = 300

    def __post_init__(self):
        eye = np.asarray(self.eye, dtype=float).reshape(-1)
        target = np.asarray(self.target, dtype=float).reshape(-1)
        if eye.shape != (3,) or target.shape != (3,) or not np.all(np.isfinite([*eye, *target])):
            raise InvalidArgument(f"camera eye and target must be 3 finite numbers each, got "
                                  f"{self.eye!r}, {self.target!r}")
        if np.linalg.norm(eye - target) < 1e-6:
            raise InvalidArgument("camera eye and target must differ")
        if not (16 <= int(self.width) <= 2048 and 16 <= int(self.height) <= 2048):
            raise InvalidArgument(f"image size must be in 16..2048 pixels, got "
                                  f"{self.width}x{self.height}")
        object.__setattr__(self, "eye", tuple(eye.tolist()))
        object.__setattr__(self, "target", tuple(target.tolist()))
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    def kwargs(self) -> dict:
        """The arguments of `BasePhysicsEngine.render` and `robot_mask`."""
        return {"width": self.width, "height": self.height, "eye": self.eye,
                "target": self.target, "fovy": self.fovy}

    def resized(self, width: int, height: int) -> "Camera":
        return Camera(self.eye, self.target, self.fovy, width, height)

    def project(self, points) -> np.ndarray:
        """Pixel coordinates (n, 2) as (column, row) of world points (n, 3); points behind the
        camera get NaN."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        eye, target = np.array(self.eye), np.array(self.target)
        forward = (target - eye) / np.linalg.norm(target - eye)
        up = np.array([0.0, 0.0, 1.0])
        right = np.cross(forward, up)
        if np.linalg.norm(right) < 1e-9:  # looking straight down or up
            right = np.array([1.0, 0.0, 0.0])
        right /= np.linalg.norm(right)
        true_up = np.cross(right, forward)
        rel = pts - eye
        depth = rel @ forward
        f = 0.5 * self.height / math.tan(math.radians(self.fovy) / 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            col = self.width / 2 + f * (rel @ right) / depth
            row = self.height / 2 - f * (rel @ true_up) / depth
        out = np.stack([col, row], axis=1)
        out[depth <= 1e-9] = np.nan
        return out


def camera_for_points(points, width: int = 400, height: int = 300, fovy: float = FOVY_DEG,
                      azimuth: float = AZIMUTH_DEG, elevation: float = ELEVATION_DEG) -> Camera:
    """A camera that frames `points` (n, 3) [m]: it looks at the centre of their bounding box
    from `azimuth`/`elevation` [deg], far enough for their bounding sphere to fit the image."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise InvalidArgument(f"camera_for_points needs finite (n, 3) points, got {pts.shape}")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.05)
    # the narrower of the two fields of view has to hold the sphere
    half = math.radians(fovy) / 2
    half = min(half, math.atan(math.tan(half) * width / height))
    distance = MARGIN * radius / math.sin(half)
    az, el = math.radians(azimuth), math.radians(elevation)
    direction = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return Camera(tuple(centre + distance * direction), tuple(centre), fovy, width, height)


def _widened(camera: Camera, factor: float) -> Camera:
    eye, target = np.array(camera.eye), np.array(camera.target)
    return Camera(tuple(target + factor * (eye - target)), camera.target, camera.fovy,
                  camera.width, camera.height)


def camera_for_engine(engine, width: int = 400, height: int = 300, extra_points=(),
                      fit: bool = True) -> Camera:
    """The camera for the robot loaded in `engine`: it frames the link origins in the current
    pose and `extra_points` (n, 3) [m], e.g. the goals the robot will reach for.

    Link origins do not bound the geometry (a link's mesh reaches past its child's origin),
    so with `fit` the camera backs off until the robot's mask leaves a border. The masks are
    drawn at the camera's own size: a renderer of another size costs a new GL context."""
    points = [np.array([engine.link_pose(name).position for name in engine.link_names])]
    if len(extra_points):
        points.append(np.atleast_2d(np.asarray(extra_points, dtype=float)))
    camera = camera_for_points(np.concatenate(points), width, height)
    if fit:
        for _ in range(FIT_TRIES):
            mask = engine.robot_mask(**camera.kwargs())
            if not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any()):
                break
            camera = _widened(camera, FIT_STEP)
    return camera

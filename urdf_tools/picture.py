"""The repaired robot as a picture: its collision geometry in each engine, and for inertia
repairs each repaired link's equivalent-inertia ellipsoid before and after, in one PNG.

Every view is a URDF variant (`physics_bridge.viz.scenes`) loaded in each backend and drawn from
one camera, so a difference between the columns is a difference between the engines.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

import physics_bridge as pb
from physics_bridge import viz
from physics_bridge.errors import InvalidArgument
from physics_bridge.model.inertia import Inertial
from physics_bridge.viz import scenes

from .user_paths import naming_user_paths

__all__ = ["PICTURE_FILE", "Picture", "inertia_links", "draw_picture"]

PICTURE_FILE = "picture.png"
PANEL = (360, 270)  # [px] one engine's view
NAMES = {"mujoco": "MuJoCo", "pybullet": "PyBullet"}


@dataclass(frozen=True)
class Picture:
    """What was drawn: the file, the backends (columns), the rows' titles, and per repaired
    link the ellipsoid semi-axes [m] before and after (None: the tensor has no ellipsoid)."""

    path: Path
    backends: tuple
    rows: tuple
    ellipsoids: dict = field(default_factory=dict)


def inertia_links(changes: Sequence[dict]) -> list[str]:
    """Links whose <inertial> a repair changed, in the order of the change list."""
    links = []
    for c in changes:
        element = c["element"]
        if element.startswith("link[") and element.endswith("]/inertial"):
            name = element[len("link["):-len("]/inertial")]
            if name not in links:
                links.append(name)
    return links


def _before(description, link: str) -> Inertial | None:
    info = description.links.get(link)
    try:
        return None if info is None else info.inertial
    except InvalidArgument:  # a negative mass, for example: no solid body has it
        return None


def _render(engines, camera) -> list:
    return [e.render(**camera.kwargs()) for e in engines]


def _panel(image: np.ndarray, title: str) -> np.ndarray:
    return viz.stack([viz.label_bar(image.shape[1], title), image], gap=0)


def _extent(engine, ellipsoids) -> np.ndarray:
    """World points bounding the ellipsoids at the engine's pose: each one's box corners."""
    from physics_bridge.frames import quat_to_matrix

    points = []
    for e in ellipsoids:
        pose = engine.link_pose(e.link)
        rot = quat_to_matrix(pose.quaternion)
        centre = np.asarray(pose.position) + rot @ np.asarray(e.centre)
        half = np.abs(rot @ np.asarray(e.rotation)) @ np.asarray(e.semi_axes)
        points += [centre - half, centre + half]
    return np.array(points)


def draw_picture(urdf: Path, path: Path, before=None, changes: Sequence[dict] = (),
                 home=None, backends: Sequence[str] | None = None) -> Picture:
    """Draw the robot at `urdf` (the repaired file) to `path`.

    before: the input's UrdfDescription, for the ellipsoids of the links `changes` repaired;
    home: the pose [rad] to draw (default: the model's home). The inertia rows are framed to
    hold their ellipsoids, however large, over the dimmed collision geometry.
    """
    backends = tuple(backends or pb.available_backends())
    model = pb.load_robot_model(urdf, home=home)
    home = model.home
    links = inertia_links(changes) if before is not None else []
    sources = {"before": lambda n: _before(before, n), "after": model.inertials.get}
    shapes, ellipsoids = {}, {}
    for label, source in sources.items():
        shapes[label] = []
        for name in links:
            inertial = source(name)
            e = None if inertial is None else scenes.inertia_ellipsoid(name, inertial)
            ellipsoids.setdefault(name, {})[label] = None if e is None else e.semi_axes
            if e is not None:
                shapes[label].append(e)
    with tempfile.TemporaryDirectory(prefix="urdf_fix_picture_") as scratch, \
            naming_user_paths(scratch={scratch: urdf}):  # each scene is a view of `urdf`
        scratch = Path(scratch)
        scene = scenes.write_scene(scenes.collision_view(model.source_text), scratch, "collision")
        engines = []
        try:
            for backend in backends:
                engines.append(pb.make_engine(backend, scene, home=home))
            camera = viz.camera_for_engine(engines[0], *PANEL)
            collision = _render(engines, camera)
            rows = [[_panel(img, f"{NAMES.get(b, b)}: collision geometry")
                     for b, img in zip(backends, collision)]]
            titles = ["collision geometry"]
            # framed on the ellipsoids' boxes; no fitting to the robot, which is only the
            # dimmed background of these rows (each fitting try is one more render)
            framed = {label: viz.camera_for_engine(engines[0], *PANEL, fit=False,
                                                   extra_points=_extent(engines[0], found))
                      for label, found in shapes.items() if found}
            bases = {label: _render(engines, cam) for label, cam in framed.items()}
        finally:
            for e in engines:
                e.close()
        if links:
            sphere = scenes.write_unit_sphere(scratch)
        for label, cam in framed.items():
            root = scenes.ellipsoid_view(model.source_text, shapes[label], sphere)
            inertia_scene = scenes.write_scene(root, scratch, f"inertia_{label}")
            images, masks = [], []
            for backend in backends:
                # no ground: an ellipsoid may reach below the floor
                with pb.make_engine(backend, inertia_scene, home=home, ground=False) as engine:
                    images.append(engine.render(**cam.kwargs()))
                    masks.append(engine.robot_mask(**cam.kwargs()))
            rows.append([_panel(viz.paste_masked(base, img, mask),
                                f"{NAMES.get(b, b)}: inertia {label} repair")
                         for b, base, img, mask in zip(backends, bases[label], images, masks)])
            titles.append(f"inertia ellipsoids {label} repair")
    viz.write_image(path, viz.stack([viz.side_by_side(r) for r in rows]))
    return Picture(Path(path), backends, tuple(titles), ellipsoids)

"""The engines' own interactive windows on physics_bridge engines.

- MuJoCo: `mujoco.viewer.launch_passive` on the engine's own model and data, so the window
  shows the simulation itself and mouse perturbations act on it. (MuJoCo 4's Studio viewer,
  `mujoco.studio`, needs Python >= 3.12 for its Filament renderer, and under Xvfb it ran only
  with software OpenGL; its web viewer serves the model to any host on the network.)
- PyBullet: its GUI in a separate physics client that mirrors the engine's joint positions and
  object poses after every step; the physics stays in the engine's own DIRECT client, so what is
  drawn is exactly what the engine computed. The GUI runs in a child process fed through a pipe
  (`RemoteWindow`): PyBullet allows one GUI per process, and in a process that already holds
  DIRECT clients its debug-visualizer calls on the GUI client returned zeros (camera distance 0,
  a blank window), where in a fresh process the GUI is client 0 and they work.

Every window starts at the shared `Camera` pose, shows text lines and marker points (a goal),
and reports whether the user has closed it.
"""

from __future__ import annotations

import abc
import contextlib
import math
import multiprocessing as mp
import os
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from ..errors import CapabilityMissing, PhysicsBridgeError
from ..frames import xyzw
from .camera import Camera

__all__ = ["NoDisplay", "Scene", "Snapshot", "Window", "MujocoWindow", "PyBulletWindow",
           "RemoteWindow", "require_display", "prestart", "open_window"]

MARKER_RGBA = (0.9, 0.1, 0.1, 0.8)
MARKER_RADIUS = 0.02  # [m]


class NoDisplay(PhysicsBridgeError):
    """An interactive window was asked for where there is no display to show it on."""


def require_display() -> None:
    """Raise NoDisplay unless an X display (or macOS's window server) can be opened."""
    if sys.platform == "darwin":
        return
    display = os.environ.get("DISPLAY", "")
    reason = "DISPLAY is not set" if not display else None
    if reason is None:
        import glfw

        # glfw opens the X connection MuJoCo's viewer will use; it fails fast on a dead one
        if not glfw.init():
            reason = f"cannot open the display DISPLAY={display!r}"
    if reason:
        raise NoDisplay(f"no display for an interactive viewer: {reason}. Pass --offscreen "
                        "OUTDIR to write the frames to a folder instead, or run under a virtual "
                        "display (xvfb-run)")


@dataclass(frozen=True)
class Scene:
    """What a mirroring window loads: the robot's URDF text (absolute mesh paths), its base,
    joints and objects. Picklable, so a child process can build the window."""

    urdf_text: str
    name: str
    fixed_base: bool
    joint_names: tuple
    objects: tuple
    ground: bool

    @classmethod
    def of(cls, engine) -> "Scene":
        return cls(engine.model.source_text, engine.model.name, engine.fixed_base,
                   tuple(engine.joint_names), tuple(engine.objects.values()), engine.ground)


@dataclass(frozen=True)
class Snapshot:
    """The state a window shows: joint positions [rad], object poses (position, wxyz), marker
    points [m] and text lines."""

    q: np.ndarray
    objects: dict = field(default_factory=dict)
    markers: tuple = ()
    texts: tuple = ()

    @classmethod
    def of(cls, engine, markers=(), texts=()) -> "Snapshot":
        poses = {n: tuple(np.asarray(v, dtype=float) for v in engine.object_pose(n))
                 for n in engine.objects}
        return cls(engine.sync_state().q.copy(), poses,
                   tuple(np.asarray(m, dtype=float) for m in markers), tuple(texts))


class Window(abc.ABC):
    """One engine's interactive window."""

    #: seconds from the call that opened the window until its first frame was shown
    open_seconds: float = 0.0

    def wait_open(self) -> "Window":
        """Block until the window is up (a window in a child process opens in parallel)."""
        return self

    @abc.abstractmethod
    def show(self, snapshot: Snapshot) -> None:
        """Draw the state (a window on the engine's own data reads only markers and texts)."""

    @abc.abstractmethod
    def is_open(self) -> bool:
        """False once the user has closed the window."""

    @abc.abstractmethod
    def close(self) -> None: ...

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _orbit(camera: Camera) -> tuple[np.ndarray, float, float, float]:
    """(look-at point, distance [m], azimuth [deg], elevation [deg]) of the camera, the
    parameters both engines' free cameras take."""
    eye, target = np.array(camera.eye), np.array(camera.target)
    offset = eye - target
    distance = float(np.linalg.norm(offset))
    azimuth = float(np.degrees(np.arctan2(offset[1], offset[0])))
    elevation = -float(np.degrees(np.arcsin(offset[2] / distance)))
    return target, distance, azimuth, elevation


@contextlib.contextmanager
def _quiet_stdout():
    """Send the C library's own stdout to /dev/null: PyBullet's GUI prints its OpenGL setup
    and thread teardown there, line after line."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _text_anchor(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(world point near the top left of the camera's view at the target's depth, the view's
    up direction scaled to one text line): where both windows write their text."""
    eye, target = np.array(camera.eye), np.array(camera.target)
    distance = float(np.linalg.norm(target - eye))
    forward = (target - eye) / distance
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    half = distance * math.tan(math.radians(camera.fovy) / 2)
    anchor = target + 0.85 * half * up - 0.9 * half * camera.width / camera.height * right
    return anchor, 0.08 * half * up


class MujocoWindow(Window):
    """MuJoCo's passive viewer on the engine's own model and data (the simulation itself)."""

    def __init__(self, engine, camera: Camera):
        import mujoco
        import mujoco.viewer

        self._mujoco = mujoco
        started = time.perf_counter()
        try:
            self._viewer = mujoco.viewer.launch_passive(engine.m, engine.d, show_left_ui=False,
                                                        show_right_ui=False)
        except Exception as exc:  # GLFW reports a missing or broken display in many ways
            raise NoDisplay(f"MuJoCo's viewer could not open a window ({exc}). Pass "
                            "--offscreen OUTDIR to write the frames instead") from None
        target, distance, azimuth, elevation = _orbit(camera)
        self._anchor, self._line = _text_anchor(camera)
        with self._viewer.lock():
            cam = self._viewer.cam
            cam.lookat[:] = target
            cam.distance, cam.azimuth, cam.elevation = distance, azimuth + 180.0, elevation
        self._viewer.sync()
        self.open_seconds = time.perf_counter() - started

    def show(self, snapshot: Snapshot) -> None:
        mujoco, viewer = self._mujoco, self._viewer
        eye = np.eye(3).reshape(-1)
        with viewer.lock():
            scn = viewer.user_scn
            scn.ngeom = 0
            shapes = [(mujoco.mjtGeom.mjGEOM_SPHERE, p, "") for p in snapshot.markers]
            # text as label geoms: Handle.set_texts waits for a rendered frame (0.36 s here)
            shapes += [(mujoco.mjtGeom.mjGEOM_LABEL, self._anchor - k * self._line, text)
                       for k, text in enumerate(snapshot.texts)]
            for kind, point, label in shapes[:scn.maxgeom]:
                geom = scn.geoms[scn.ngeom]
                mujoco.mjv_initGeom(geom, kind, np.full(3, MARKER_RADIUS),
                                    np.asarray(point, dtype=float), eye,
                                    np.array(MARKER_RGBA, dtype=np.float32))
                geom.label = label
                scn.ngeom += 1
        viewer.sync()

    def is_open(self) -> bool:
        return self._viewer.is_running()

    def close(self) -> None:
        if getattr(self, "_viewer", None) is not None:
            self._viewer.close()
            self._viewer = None


class PyBulletWindow(Window):
    """PyBullet's GUI showing a mirror of an engine's robot and objects (see module doc)."""

    TEXT_EVERY = 0.25  # [s] between text updates: each one is a round trip to the GUI thread

    def __init__(self, width: int, height: int):
        """Open the (empty) window; `load` puts a scene in it."""
        import pybullet as p

        self._p = p
        self._started = time.perf_counter()
        with _quiet_stdout():
            self.cid = p.connect(p.GUI, options=f"--width={int(width)} --height={int(height)}")
        if self.cid < 0:
            raise NoDisplay("PyBullet could not open its GUI window. Pass --offscreen OUTDIR "
                            "to write the frames instead")
        # drawing while loading costs seconds on a software renderer: load, then draw
        for flag in (p.COV_ENABLE_RENDERING, p.COV_ENABLE_GUI, p.COV_ENABLE_SHADOWS):
            p.configureDebugVisualizer(flag, 0, physicsClientId=self.cid)

    def load(self, scene: Scene, camera: Camera) -> "PyBulletWindow":
        p, cid = self._p, self.cid
        loading = time.perf_counter()
        try:
            self.body = self._load(scene)
            n = p.getNumJoints(self.body, physicsClientId=cid)
            index = {p.getJointInfo(self.body, i, physicsClientId=cid)[1].decode(): i
                     for i in range(n)}
            self._joints = [index[name] for name in scene.joint_names]
            if scene.ground:
                plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
                p.createMultiBody(0, plane, physicsClientId=cid)
            self._objects = {o.name: self._object(o) for o in scene.objects}
            self._markers: list[int] = []
            self._text_id, self._text_at = -1, 0.0
            target, distance, azimuth, elevation = _orbit(camera)
            # PyBullet's camera yaw is the azimuth of the eye plus 90° (checked against
            # computeViewMatrix of the same eye and target). Its GUI has its own, wider field
            # of view (90° here), so the distance is scaled for the sphere the Camera was
            # framed on to fit it the same way (camera_for_points: distance ∝ 1/sin(fovy/2)).
            proj = p.getDebugVisualizerCamera(physicsClientId=cid)[3]
            gui_half = math.atan(1.0 / proj[5])  # proj[5] = 1/tan(fovy/2)
            scale = math.sin(math.radians(camera.fovy) / 2) / math.sin(gui_half)
            p.resetDebugVisualizerCamera(distance * scale, azimuth + 90.0, elevation,
                                         target.tolist(), physicsClientId=cid)
            self._text_at_xyz = _text_anchor(camera)[0].tolist()
            p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=cid)
        except BaseException:
            self.close()
            raise
        self.load_seconds = time.perf_counter() - loading
        self.open_seconds = time.perf_counter() - self._started
        return self

    def _load(self, scene: Scene) -> int:
        p = self._p
        # the window only draws: without <collision> PyBullet builds no collision shapes,
        # which took 1.5 of the Panda's 2.3 s load here
        root = ET.fromstring(scene.urdf_text)
        for link in root.findall("link"):
            for collision in link.findall("collision"):
                link.remove(collision)
        fd, tmp = tempfile.mkstemp(suffix=".urdf", prefix=f"{scene.name}_view_")
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(ET.tostring(root, encoding="unicode"))
            return p.loadURDF(tmp, useFixedBase=scene.fixed_base,
                              flags=p.URDF_MAINTAIN_LINK_ORDER, physicsClientId=self.cid)
        except p.error as exc:
            raise CapabilityMissing(f"PyBullet's GUI cannot load {scene.name}: {exc}") from None
        finally:
            os.unlink(tmp)

    def _object(self, obj) -> int:
        p, cid = self._p, self.cid
        if obj.kind == "box":
            shape = p.createVisualShape(p.GEOM_BOX, halfExtents=list(obj.half_size()),
                                        rgbaColor=list(obj.rgba), physicsClientId=cid)
        else:
            shape = p.createVisualShape(p.GEOM_SPHERE, radius=obj.half_size()[0],
                                        rgbaColor=list(obj.rgba), physicsClientId=cid)
        return p.createMultiBody(0, -1, shape, list(obj.position), xyzw(obj.orientation),
                                 physicsClientId=cid)

    def _marker(self) -> int:
        p, cid = self._p, self.cid
        shape = p.createVisualShape(p.GEOM_SPHERE, radius=MARKER_RADIUS,
                                    rgbaColor=list(MARKER_RGBA), physicsClientId=cid)
        return p.createMultiBody(0, -1, shape, [0, 0, 0], physicsClientId=cid)

    def show(self, snapshot: Snapshot) -> None:
        p, cid = self._p, self.cid
        p.resetJointStatesMultiDof(self.body, self._joints, [[float(v)] for v in snapshot.q],
                                   physicsClientId=cid)
        for name, (pos, quat) in snapshot.objects.items():
            p.resetBasePositionAndOrientation(self._objects[name], list(pos), xyzw(quat),
                                              physicsClientId=cid)
        while len(self._markers) < len(snapshot.markers):
            self._markers.append(self._marker())
        for body, point in zip(self._markers, snapshot.markers):
            p.resetBasePositionAndOrientation(body, list(point), [0, 0, 0, 1],
                                              physicsClientId=cid)
        now = time.monotonic()
        if snapshot.texts and now - self._text_at >= self.TEXT_EVERY:
            self._text_at = now
            self._text_id = p.addUserDebugText("   ".join(snapshot.texts), self._text_at_xyz,
                                               textColorRGB=[0, 0, 0], textSize=1.2,
                                               replaceItemUniqueId=self._text_id,
                                               physicsClientId=cid)

    def is_open(self) -> bool:
        return self.cid is not None and self._p.isConnected(self.cid)

    def close(self) -> None:
        cid, self.cid = getattr(self, "cid", None), None
        if cid is not None:
            try:
                with _quiet_stdout():
                    self._p.disconnect(cid)
            except self._p.error:
                pass  # the user closed the window first


def _serve(width: int, height: int, conn) -> None:
    """A child process's loop: open the window at once, load the scene when it arrives, then
    show each snapshot until told to stop."""
    import pybullet

    # the child speaks through the pipe only; PyBullet's console chatter goes nowhere
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    window = None
    try:
        window = PyBulletWindow(width, height)
        message = conn.recv()
        if message is None:
            return
        window.load(*message)
        conn.send(("open", window.load_seconds))
        while window.is_open():
            message = conn.recv()
            if message is None:
                break
            try:
                window.show(message)
            except pybullet.error:  # the user closed the window between two frames
                conn.send(("shown", False))
                break
            conn.send(("shown", window.is_open()))
    except PhysicsBridgeError as exc:
        conn.send(("error", str(exc)))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        pass
    finally:
        if window is not None:
            window.close()


class RemoteWindow(Window):
    """A PyBulletWindow in a child process (see the module doc).

    The process starts, and opens its window, as soon as this object is made, so that it can
    be made before the model loads; `load` hands it the scene and `wait_open` waits until it
    is drawn. `show` waits until the child has drawn the snapshot, so the windows stay in
    step."""

    def __init__(self, width: int, height: int, timeout: float = 60.0):
        self._timeout = timeout
        ctx = mp.get_context("spawn")  # a fork would copy this process's viewer threads
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=_serve, args=(int(width), int(height), child),
                                    daemon=True)
        self._process.start()
        child.close()
        self._open = False

    def load(self, scene: Scene, camera: Camera) -> "RemoteWindow":
        self._loading = time.perf_counter()
        self._conn.send((scene, camera))
        return self

    def wait_open(self) -> "RemoteWindow":
        if self._open:
            return self
        if not self._conn.poll(self._timeout):
            self.close()
            raise NoDisplay(f"PyBullet's GUI did not open within {self._timeout:.0f} s")
        try:
            kind, value = self._conn.recv()
        except EOFError:
            self.close()
            raise NoDisplay("PyBullet's GUI process ended before its window opened") from None
        if kind == "error":
            self.close()
            raise NoDisplay(value)
        self._open = True
        self.open_seconds = time.perf_counter() - self._loading
        return self

    def show(self, snapshot: Snapshot) -> None:
        if not self._open:
            return
        try:
            self._conn.send(snapshot)
            _, self._open = self._conn.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError):
            self._open = False

    def is_open(self) -> bool:
        return self._open and self._process.is_alive()

    def close(self) -> None:
        process = getattr(self, "_process", None)
        if process is None:
            return
        try:
            self._conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        process.join(10.0)
        if process.is_alive():
            process.terminate()
            process.join(5.0)
        self._conn.close()
        self._process, self._open = None, False


def prestart(backend: str, width: int, height: int) -> Window | None:
    """A window to open before the model loads (PyBullet's, in its child process), or None
    for a backend whose window needs the loaded engine."""
    return RemoteWindow(width, height) if backend == "pybullet" else None


def open_window(engine, camera: Camera, started: Window | None = None) -> Window:
    """The engine's own window on it (call `wait_open` before the first `show`); `started`
    is that backend's window from `prestart`."""
    if engine.backend == "mujoco":
        return MujocoWindow(engine, camera)
    if engine.backend == "pybullet":
        window = started or RemoteWindow(camera.width, camera.height)
        return window.load(Scene.of(engine), camera)
    raise CapabilityMissing(f"no interactive viewer for backend {engine.backend!r}")

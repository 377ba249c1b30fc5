"""physics_bridge: one robot-arm interface over MuJoCo and PyBullet that agree numerically."""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when it is first imported. Without a display, GLFW cannot
# work, so offscreen EGL (Mesa on the CPU) is the default; users may still choose osmesa.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from typing import Mapping, Sequence

from . import drive_profile
from .backends import available_backends, engine_class
from .engine import (EMULATED, GROUND, NATIVE, UNSUPPORTED, BasePhysicsEngine, Capabilities,
                     MAX_STEPS_PER_CALL, Contact, Feature, JointState, Pose, Support)
from .errors import (BackendNotAvailable, CapabilityMissing, InvalidArgument, ModelLoadError,
                     PhysicsBridgeError, SimulationDiverged, UnknownNameError)
from .model import Inertial, JointSpec, RobotModel, load_robot_model
from .objects import Box, SceneObject, Sphere

__version__ = "0.1.0"


def make_engine(backend: str, robot, objects: Sequence[SceneObject] = (), dt: float = 0.002,
                gravity=(0.0, 0.0, -9.81), fixed_base: bool = True, ground: bool = True,
                self_collision: bool = False, home=None,
                packages: Mapping[str, str] | None = None, drive="auto") -> BasePhysicsEngine:
    """Load `robot` (a URDF path, an MJCF path for MuJoCo, or a RobotModel) in `backend`.

    dt in [s]; gravity in [m/s²]; `home` is the pose reset() returns to (default: zero, clipped
    to the joint limits); `packages` maps ROS package names to folders for `package://` URIs.
    `drive`: a `drive_profile.DriveProfile` to step the engine through, None for none, or
    "auto": the profile beside a model file (`<stem>.drive.json`), if there is one.
    """
    cls = engine_class(backend)
    model = robot if isinstance(robot, RobotModel) else load_robot_model(robot, packages, home)
    if isinstance(drive, str) and drive == "auto":  # read first: a bad profile loads no engine
        drive = None if isinstance(robot, RobotModel) else drive_profile.find_profile(
            model.path, model.joint_names)
    engine = cls(model, objects=tuple(objects), dt=dt, gravity=gravity, fixed_base=fixed_base,
                 ground=ground, self_collision=self_collision)
    if drive is None:
        return engine
    try:
        return drive_profile.DrivenEngine(engine, drive)
    except BaseException:
        engine.close()
        raise


__all__ = [
    "make_engine", "available_backends", "engine_class", "load_robot_model", "BasePhysicsEngine",
    "JointState", "Contact", "Pose", "Capabilities", "Feature", "Support", "NATIVE", "EMULATED",
    "UNSUPPORTED", "GROUND", "MAX_STEPS_PER_CALL", "Inertial", "RobotModel",
    "JointSpec", "Box", "Sphere", "SceneObject", "PhysicsBridgeError", "BackendNotAvailable",
    "ModelLoadError", "SimulationDiverged", "UnknownNameError", "InvalidArgument",
    "CapabilityMissing",
]

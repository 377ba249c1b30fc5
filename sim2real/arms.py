"""The arms the sim-to-real benchmark runs on, as model files a diagnosis can be given.

Panda and iiwa are used as pybullet_data ships them. The xArm6's shipped URDF has inertia
tensors that break the triangle inequality (MuJoCo refuses it, PyBullet zeroes them); the robot
registry gives the repaired copy (the nearest valid tensors, as urdf-fix makes them).
"""

from __future__ import annotations

from physics_bridge.errors import InvalidArgument
from physics_bridge.robots import bundled_robot

ARMS = ("panda", "iiwa", "xarm6")


def arm_path(name: str) -> str:
    """Model file of a benchmark arm (repaired where the shipped file is not physical)."""
    if name not in ARMS:
        raise InvalidArgument(f"unknown arm {name!r}; choose from {', '.join(ARMS)}")
    return str(bundled_robot(name).path)

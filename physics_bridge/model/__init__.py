"""The robot model layer: what both engines need to know about a robot, read once.

Readers turn a URDF or an MJCF file into one `RobotModel`; `resources` resolves the mesh
references they contain; `inertia` holds the tensor checks and geometry inertials.
"""

from .robot import JointSpec, RobotModel, default_home, load_robot_model

__all__ = ["JointSpec", "RobotModel", "default_home", "load_robot_model"]

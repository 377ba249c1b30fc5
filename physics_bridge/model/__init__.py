"""The robot model layer: what both engines need to know about a robot, read once.

`source` reads a file into an XML tree with line numbers; `urdf` and `mjcf` are the readers;
`loader.load_robot_model` turns a file into the one `RobotModel` both engines load; `resources`
resolves mesh references; `inertia` holds the tensor checks and geometry inertials; `findings`
the problems the readers report.
"""

from .findings import Finding
from .inertia import Inertial
from .loader import load_robot_model
from .robot import JointSpec, RobotModel, default_home

__all__ = ["Finding", "Inertial", "JointSpec", "RobotModel", "default_home", "load_robot_model"]

"""Gymnasium tasks on physics_bridge, with identical code in every engine.

Importing this package registers `physics_bridge/Reach-v0`, `physics_bridge/Pick-v0` and
`physics_bridge/ReachAvoid-v0`, so `gymnasium.make(id, backend="pybullet")` works.
"""

from __future__ import annotations

from .core import BridgeEnv, StepResult, Task
from .randomization import Randomization
from .pick import PickEnv
from .reach import ReachEnv
from .reach_avoid import ReachAvoidEnv
from .registration import TASKS, env_id, make, register_all

ENV_IDS = register_all()

__all__ = ["ReachEnv", "PickEnv", "ReachAvoidEnv", "make", "env_id", "ENV_IDS", "BridgeEnv",
           "Task", "StepResult", "Randomization", "TASKS"]

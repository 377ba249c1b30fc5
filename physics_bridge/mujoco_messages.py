"""MuJoCo's warnings, sent to logging instead of stdout and a file in the working directory.

MuJoCo's default warning handler prints "WARNING: ..." on stdout and appends it to
MUJOCO_LOG.TXT in the current directory. A command's stdout may be JSON that another tool reads,
and a command writes no file it was not asked to write, so every module of this project that
steps or compiles a MuJoCo model first calls `route_to_logging()`.

The instability warnings (NaN or huge qpos, qvel, qacc or ctrl) go to debug level: the paths
that step a model turn them into an error of their own that names the time and the joint
(`SimulationDiverged`, the plant's `PlantUnstable`). Any other warning (a full constraint
buffer, say) is logged as a warning. A handler the user installed before is kept: the choice is
theirs, and replacing it would hide their messages.
"""

from __future__ import annotations

import logging

import mujoco

log = logging.getLogger("physics_bridge.mujoco")

_UNSTABLE = "The simulation is unstable"  # MuJoCo's wording for the four instability warnings


def _to_logging(message: str) -> None:
    log.log(logging.DEBUG if _UNSTABLE in message else logging.WARNING, "MuJoCo: %s", message)


def route_to_logging() -> None:
    """Install the logging handler for MuJoCo's warnings, unless one is installed already."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_to_logging)

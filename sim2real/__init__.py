"""Sim-to-real gap diagnosis: where a simulation model and a robot log disagree, which
unmodelled physical effects explain it, their parameters, and how far the gap shrinks on
held-out data once they are modelled.

Entry points: `diagnose.diagnose(model_path, log_path)`; `write_model.write_model(...)` (the
model with the findings added, and its drive profile); two plants with hidden effects for blind
checks, `proxy.run_proxy(...)` (physics_bridge's engine) and `mjplant.run_plant(...)` (MuJoCo
directly, sharing no code with the diagnosis); `benchmark.run_benchmark(...)` scoring either.
"""

from .effects import EFFECT_NAMES, JOINT_LOCAL_EFFECTS
from .log_io import LogError, TrajectoryLog, read_log, write_log

__all__ = ["EFFECT_NAMES", "JOINT_LOCAL_EFFECTS", "LogError", "TrajectoryLog", "read_log",
           "write_log"]

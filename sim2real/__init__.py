"""Sim-to-real gap diagnosis: where a simulation model and a robot log disagree, which
unmodelled physical effect explains it, its parameters, and how far the gap shrinks on
held-out data once the effect is modelled.

Entry points: `diagnose.diagnose(model_path, log_path)`, `proxy.run_proxy(...)` (a simulated
"real" robot with hidden effects) and `benchmark.run_benchmark(...)`.
"""

from .effects import EFFECT_NAMES, JOINT_LOCAL_EFFECTS
from .log_io import LogError, TrajectoryLog, read_log, write_log

__all__ = ["EFFECT_NAMES", "JOINT_LOCAL_EFFECTS", "LogError", "TrajectoryLog", "read_log",
           "write_log"]

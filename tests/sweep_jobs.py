"""Job functions for the execution-layer tests: module-level, so every worker imports them."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np


def settle(job: dict) -> dict:
    """A real engine job: the robot under PD control from a seeded start, stepped 0.2 s."""
    import physics_bridge as pb
    from physics_bridge.robots import robot_spec

    spec = robot_spec(job["robot"])
    rng = np.random.default_rng(job["seed"])
    start = np.array(spec.home, dtype=float)
    arm = len(spec.arm_joints)  # the bundled arms list their arm joints first, fingers last
    start[:arm] += rng.uniform(-0.1, 0.1, size=arm)
    engine = pb.make_engine(job["backend"], spec.path, dt=0.001, home=start)
    try:
        engine.apply_pd_control(spec.home, kp=200, kd=20, gravity_compensation=True)
        state = engine.step(200)
        return {"seed": job["seed"], "q": [float(v) for v in state.q]}
    finally:
        engine.close()


def empty(job: dict) -> int:
    return job["i"]


def die_once(job: dict) -> int:
    """Kill this worker the first time the job runs (a marker file remembers), then succeed."""
    marker = Path(job["marker"])
    if not marker.exists():
        marker.write_text("died")
        os.kill(os.getpid(), signal.SIGKILL)
    return job["i"]


def die_always(job: dict) -> int:
    if job.get("die"):
        os.kill(os.getpid(), signal.SIGKILL)
    return job["i"]

"""Fitted effects added to a simulation, in either backend, for forward-simulation checks.

`EffectSimulator` writes the model with a diagnosis's findings (`write_model`: friction,
damping, armature, payload and link masses into the file, the rest into its drive profile),
loads it, and steps it with commanded torques through the profile (`DrivenEngine`: delay, torque
limits, encoder offset, elasticity, play). Where a backend does not simulate armature, it is
emulated by rewriting the torque so that (M + Ia) ddq = tau - h.
`rollout_error` runs short open-loop rollouts reset to a log, the forward-simulation check.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from physics_bridge import load_robot_model, make_engine
from physics_bridge.drive_profile import DrivenEngine, find_profile
from physics_bridge.engine import NATIVE, Feature


@dataclass
class _Findings:
    """What `write_model` reads from a diagnosis."""

    findings: list
    gap: dict = field(default_factory=dict)


class EffectSimulator:
    """An engine for `model_path` with `findings` added; step(tau_cmd) applies them and
    returns the encoder reading."""

    def __init__(self, model_path, findings=(), backend: str = "mujoco", dt: float = 1e-3):
        from ..write_model import write_model
        source = load_robot_model(model_path)
        # the written model and its profile are read back into memory, so the folder they
        # are written to goes when they are loaded
        with tempfile.TemporaryDirectory(prefix="s2r_sim_") as folder:
            out, _ = write_model(model_path, _Findings(list(findings)),
                                 Path(folder) / f"{source.path.stem}_fitted{source.path.suffix}")
            self.model = load_robot_model(out)
            engine = make_engine(backend, self.model, dt=dt, ground=False)
            self.profile = find_profile(out)
        self.engine = DrivenEngine(engine, self.profile)
        native = engine.capabilities.features[Feature.ARMATURE] == NATIVE
        self.armature = np.zeros(engine.n_joints) if native else self.model.armature
        self.offset = np.array([self.profile.joint(n).encoder_offset
                                for n in engine.joint_names])
        self.reset()

    def reset(self, q=None, dq=None):
        """Reset with the links at q (the readings add the profile's offsets)."""
        return self.engine.reset(q, dq)

    def step(self, tau_cmd) -> np.ndarray:
        """Apply one step of commanded torque; returns the encoder reading afterwards."""
        e = self.engine
        tau = np.asarray(tau_cmd, dtype=float)
        if self.armature.any():
            s = e.engine.sync_state()
            h = e.inverse_dynamics(s.q, s.dq, np.zeros(e.n_joints)) + self.model.damping * s.dq
            m = e.mass_matrix(s.q)
            tau = tau - self.armature * np.linalg.solve(m + np.diag(self.armature), tau - h)
        e.apply_torque(tau)
        return e.step(1).q

    def close(self):
        self.engine.close()


def rollout_error(sim: EffectSimulator, t, q, dq, tau, joint_index, starts, horizon: float):
    """RMS [rad] of the encoder-position error at the end of open-loop rollouts that start at
    log samples `starts` (uniform log arrays t, q, dq, tau in logged-joint order) and replay the
    logged torque for `horizon` [s]."""
    dt = sim.engine.dt
    steps = int(round(horizon / dt))
    n = sim.engine.n_joints
    errs = []
    for k in starts:
        q0, dq0 = np.zeros(n), np.zeros(n)
        q0[joint_index] = q[k] - sim.offset[joint_index]
        dq0[joint_index] = dq[k]
        # a reading a little past a stop starts the rollout at the stop (the engine refuses a
        # reset outside the limits)
        sim.reset(np.clip(q0, sim.model.lower, sim.model.upper), dq0)
        for s in range(steps):
            cmd = np.zeros(n)
            cmd[joint_index] = tau[k + s]
            out = sim.step(cmd)
        errs.append(out[joint_index] - q[k + steps])
    return float(np.sqrt(np.mean(np.square(errs))))

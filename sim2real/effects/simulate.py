"""Adding fitted effects to a simulation through physics_bridge, in either backend.

`EffectSimulator` builds an engine for the model plus a list of findings (the dicts that
`diagnose` returns) and steps it with commanded torques:
  body level      payload_mass (an extra fixed link in the URDF), link_mass_error
                  (engine.set_link_mass), base_tilt (engine.set_gravity)
  joint level     joint_friction (engine.set_joint_dynamics)
  actuator        armature (torque rewritten so that (M + Ia) ddq = tau - h), actuation_delay
                  (a delay line), torque_saturation (clip)
  sensor          encoder_offset, joint_elasticity, backlash (`measured_q`)
`rollout_error` runs short open-loop rollouts reset to a log, the forward-simulation check.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from physics_bridge import load_robot_model, make_engine
from ..effects import INFO


def _with_payload(model, link: str, mass: float, com) -> Path:
    root = ET.fromstring(model.source_text)
    body = ET.SubElement(root, "link", name="fitted_payload")
    inertial = ET.SubElement(body, "inertial")
    ET.SubElement(inertial, "mass", value=repr(float(mass)))
    i = 0.4 * mass * 0.03 ** 2
    ET.SubElement(inertial, "inertia", ixx=repr(i), iyy=repr(i), izz=repr(i), ixy="0",
                  ixz="0", iyz="0")
    joint = ET.SubElement(root, "joint", name="fitted_payload_mount", type="fixed")
    ET.SubElement(joint, "parent", link=link)
    ET.SubElement(joint, "child", link="fitted_payload")
    ET.SubElement(joint, "origin", xyz=" ".join(repr(float(c)) for c in com), rpy="0 0 0")
    path = Path(tempfile.mkdtemp(prefix="s2r_fit_")) / f"{model.path.stem}_payload.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


class EffectSimulator:
    """An engine for `model_path` with `findings` added; step(tau_cmd) applies them."""

    def __init__(self, model_path, findings=(), backend: str = "mujoco", dt: float = 1e-3):
        model = load_robot_model(model_path)
        self.findings = [f for f in findings if f["effect"] in INFO]
        for f in self.findings:
            if f["effect"] == "payload_mass":
                p = f["params"]
                model = load_robot_model(_with_payload(model, f["link"], p["mass"], p["com"]))
        self.model = model
        self.engine = e = make_engine(backend, model, dt=dt, ground=False)
        n = e.n_joints
        self.armature = np.zeros(n)
        self.limit = np.full(n, np.inf)
        self.offset, self.compliance = np.zeros(n), np.zeros(n)
        self.play, self.band = np.zeros(n), np.ones(n)
        self.delay_steps = 0
        for f in self.findings:
            p, j = f["params"], (e.joint_names.index(f["joint"]) if f.get("joint") else None)
            name = f["effect"]
            if name == "joint_friction":
                spec = model.joints[j]
                e.set_joint_dynamics(f["joint"], damping=spec.damping + p["viscous"],
                                     friction=spec.friction + p["coulomb"])
            elif name == "link_mass_error":
                e.set_link_mass(f["link"], e.link_mass(f["link"]) * p["ratio"])
            elif name == "base_tilt":
                cx, sx = np.cos(p["angle_x"]), np.sin(p["angle_x"])
                cy, sy = np.cos(p["angle_y"]), np.sin(p["angle_y"])
                rot = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]]) @ \
                    np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
                e.set_gravity(rot.T @ np.array([0.0, 0.0, -9.81]))
            elif name == "armature":
                self.armature[j] += p["inertia"]
            elif name == "torque_saturation":
                self.limit[j] = p["limit"]
            elif name == "actuation_delay":
                self.delay_steps = int(round(p["delay"] / dt))
            elif name == "encoder_offset":
                self.offset[j] = p["offset"]
            elif name == "joint_elasticity" and p.get("compliance"):
                self.compliance[j] = p["compliance"]
            elif name == "backlash":
                self.play[j], self.band[j] = 0.5 * p["width"], p["band"]
        self.reset()

    def reset(self, q=None, dq=None):
        self.queue = [np.zeros(self.engine.n_joints)] * self.delay_steps
        self.tau_applied = np.zeros(self.engine.n_joints)
        return self.engine.reset(q, dq)

    def measured_q(self, q_link: np.ndarray) -> np.ndarray:
        """What the encoders read for link positions q_link under the last applied torque."""
        t = self.tau_applied
        return q_link + self.offset + self.compliance * t + self.play * np.tanh(t / self.band)

    def step(self, tau_cmd) -> np.ndarray:
        """Apply one step of commanded torque; returns the encoder reading afterwards."""
        e = self.engine
        tau = np.asarray(tau_cmd, dtype=float)
        if self.delay_steps:
            self.queue.append(tau)
            tau = self.queue.pop(0)
        tau = np.clip(tau, -self.limit, self.limit)
        if self.armature.any():
            s = e.sync_state()
            h = e.inverse_dynamics(s.q, s.dq, np.zeros(e.n_joints)) + self.model.damping * s.dq
            m = e.mass_matrix(s.q)
            tau = tau - self.armature * np.linalg.solve(m + np.diag(self.armature), tau - h)
        e.apply_torque(tau)
        self.tau_applied = np.clip(tau, -e.effort_limit, e.effort_limit)
        return self.measured_q(e.step(1).q)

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
        q0[joint_index] = q[k] - (sim.offset[joint_index])
        dq0[joint_index] = dq[k]
        sim.reset(q0, dq0)
        for s in range(steps):
            cmd = np.zeros(n)
            cmd[joint_index] = tau[k + s]
            out = sim.step(cmd)
        errs.append(out[joint_index] - q[k + steps])
    return float(np.sqrt(np.mean(np.square(errs))))

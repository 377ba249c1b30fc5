"""Fitted effects added back to the engine shrink the forward-simulation gap to the log."""

import tempfile

import numpy as np
import pytest

from sim2real.benchmark import robot_path
from sim2real.diagnose import diagnose_log
from sim2real.effects.simulate import EffectSimulator, rollout_error
from sim2real.proxy import HiddenEffect, run_proxy
from sim2real.signals import condition

PANDA = robot_path("panda")


@pytest.mark.parametrize("effect", [
    HiddenEffect("joint_friction", "panda_joint2", params={"coulomb": 2.0, "viscous": 1.0}),
    HiddenEffect("payload_mass", params={"mass": 1.5, "com": [0.0, 0.0, 0.15]}),
])
def test_rollouts_with_the_fitted_effect_track_the_log_better(effect):
    traj = run_proxy(PANDA, [effect], duration=8.0, seed=2)
    d = diagnose_log(PANDA, traj)
    assert d.findings and d.findings[0]["effect"] == effect.name
    c = condition(traj, cutoff=8.0)
    starts = np.arange(1000, len(c.t) - 400, 600)
    errors = {}
    for label, findings in (("nominal", []), ("fitted", d.findings[:1])):
        sim = EffectSimulator(PANDA, findings)
        idx = [sim.engine.joint_names.index(n) for n in traj.joint_names]
        errors[label] = rollout_error(sim, c.t, c.q, c.dq, c.tau, idx, starts, horizon=0.2)
        sim.close()
    # 200 ms open-loop replays of the logged torque: the fitted model drifts at most half as far
    assert errors["fitted"] < 0.5 * errors["nominal"], errors


@pytest.mark.parametrize("effect", [
    HiddenEffect("payload_mass", params={"mass": 0.8, "com": [0.0, 0.0, 0.05]}),
    HiddenEffect("link_mass_error", link="link4", params={"ratio": 1.3}),
])
def test_a_proxy_with_a_body_level_effect_leaves_no_folder_behind(effect, tmp_path, monkeypatch):
    # the modified URDF is written to a folder of its own; after a run none of it remains, and
    # the effect is still in the log (its torques differ from a clean run's by > 1e-3 N·m)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    xarm = robot_path("xarm6")
    planted = run_proxy(xarm, [effect], duration=1.0, seed=3)
    clean = run_proxy(xarm, [], duration=1.0, seed=3)
    assert list(tmp_path.iterdir()) == []
    assert np.abs(planted.tau - clean.tau).max() > 1e-3


def test_a_simulator_of_written_findings_leaves_no_folder_behind(tmp_path, monkeypatch):
    # the model with the findings is written, read back and its folder removed; the findings
    # still act: 1.5 N·m of Coulomb friction changes a 0.2 s replay of constant torque
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    finding = {"effect": "joint_friction", "joint": "panda_joint2",
               "params": {"coulomb": 1.5, "viscous": 0.0}}
    ends = {}
    for label, findings in (("nominal", []), ("fitted", [finding])):
        sim = EffectSimulator(PANDA, findings)
        tau = np.zeros(sim.engine.n_joints)
        tau[1] = 2.0
        for _ in range(200):
            q = sim.step(tau)
        ends[label] = q[1]
        sim.close()
    assert list(tmp_path.iterdir()) == []
    assert abs(ends["fitted"] - ends["nominal"]) > 1e-3, ends

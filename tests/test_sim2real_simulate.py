"""Fitted effects added back to the engine shrink the forward-simulation gap to the log."""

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

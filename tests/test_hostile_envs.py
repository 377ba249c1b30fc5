"""Hostile input to the Gymnasium tasks: actions, reset options and constructor arguments of the
wrong type, shape or value. Each case asserts the exception class and that the message names
what was expected (tests/hostile.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import envs
import physics_bridge as pb

NAN, INF = float("nan"), float("inf")


@pytest.fixture(scope="module")
def reach():
    env = envs.ReachEnv(backend="mujoco")
    yield env
    env.close()


ACTIONS = {
    "inf": (np.full(7, INF), ["NaN or inf"], "silent_wrong"),
    "minus_inf": (np.array([0, 0, -INF, 0, 0, 0, 0]), ["NaN or inf"], "silent_wrong"),
    "nan": (np.full(7, NAN), ["NaN or inf"], "silent_wrong"),
    "too_short": (np.zeros(6), ["7 numbers", "(6,)"], "traceback"),
    "too_long": (np.zeros(8), ["7 numbers", "(8,)"], "traceback"),
    "string": ("forward", ["7 numbers"], "traceback"),
    "none": (None, ["7 numbers"], "traceback"),
    "ragged": ([[0, 0], [0]], ["7 numbers"], "traceback"),
    "dict": ({"a": 1}, ["7 numbers"], "traceback"),
}


@pytest.mark.parametrize("case", [pytest.param(k, marks=pytest.mark.hostile(v[-1]), id=k)
                                  for k, v in sorted(ACTIONS.items())])
def test_bad_actions_are_invalid_arguments(case, reach):
    """An inf action was clipped to ±1 before the finiteness check that says it rejects inf;
    a wrong shape raised numpy's ValueError."""
    action, names, _cls = ACTIONS[case]
    reach.reset(seed=0)
    before = reach.engine.sync_state()
    with pytest.raises(pb.InvalidArgument) as err:
        reach.step(action)
    for name in names:
        assert name in str(err.value)
    after = reach.engine.sync_state()
    assert after.time == before.time  # nothing was simulated


OPTIONS = {
    "string": ("spread", ["dict"], "traceback"),
    "list": ([("joint_spread", 0.1)], ["dict"], "traceback"),
    "misspelt_key": ({"joint_sprad": 0.1}, ["joint_sprad", "joint_spread"], "silent_wrong"),
    "spread_string": ({"joint_spread": "0.1"}, ["joint_spread"], "traceback"),
    "spread_nan": ({"joint_spread": NAN}, ["joint_spread"], "silent_wrong"),
    "spread_negative": ({"joint_spread": -0.1}, ["joint_spread"], "silent_wrong"),
    "spread_inf": ({"joint_spread": INF}, ["joint_spread"], "traceback"),
}


@pytest.mark.parametrize("case", [pytest.param(k, marks=pytest.mark.hostile(v[-1]), id=k)
                                  for k, v in sorted(OPTIONS.items())])
def test_bad_reset_options_are_invalid_arguments(case, reach):
    """A string gave AttributeError; a misspelt key or a NaN spread was silently ignored."""
    options, names, _cls = OPTIONS[case]
    with pytest.raises(pb.InvalidArgument) as err:
        reach.reset(seed=0, options=options)
    for name in names:
        assert name in str(err.value)


CONSTRUCTOR = {
    "backend_unknown": ({"backend": "gazebo"}, pb.BackendNotAvailable, ["gazebo", "mujoco"]),
    "robot_unknown": ({"robot": "ur5"}, pb.InvalidArgument, ["ur5", "panda"]),
    "control_unknown": ({"control": "torque"}, pb.InvalidArgument, ["torque", "joint_delta"]),
    "reward_unknown": ({"reward": "shaped"}, pb.InvalidArgument, ["shaped", "dense"]),
    "render_mode_unknown": ({"render_mode": "human"}, pb.InvalidArgument, ["human"]),
    "substeps_fraction": ({"substeps": 2.5}, pb.InvalidArgument, ["substeps", "2.5"]),
    "substeps_string": ({"substeps": "20"}, pb.InvalidArgument, ["substeps"]),
    "render_size_strings": ({"render_size": ("a", "b")}, pb.InvalidArgument, ["render_size"]),
    "render_size_huge": ({"render_size": (10**6, 10)}, pb.InvalidArgument, ["render_size"]),
    "dt_string": ({"dt": "0.002"}, pb.InvalidArgument, ["dt"]),
    "randomize_string": ({"randomize": "yes"}, pb.InvalidArgument, ["randomize"]),
    # an existing folder was reported as "file not found"
    "robot_a_folder": ({"robot": "/tmp"}, pb.ModelLoadError, ["/tmp", "is a folder"]),
}


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("case", sorted(CONSTRUCTOR))
def test_bad_env_arguments_name_the_argument(case):
    kwargs, exc, names = CONSTRUCTOR[case]
    kwargs = {"backend": "pybullet", **kwargs}
    with pytest.raises(exc) as err:
        envs.ReachEnv(**kwargs)
    for name in names:
        assert name in str(err.value)


@pytest.mark.hostile("traceback")
@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(action=st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=9),
    st.text(max_size=3), st.none(), st.integers(), st.floats(allow_nan=True)))
def test_any_action_steps_or_is_an_invalid_argument(action, reach):
    """Any value a caller passes as an action: a step (clipped to [-1, 1]) or InvalidArgument."""
    reach.reset(seed=1)
    try:
        obs, reward, *_ = reach.step(action)
    except pb.InvalidArgument:
        return
    assert np.all(np.isfinite(obs)) and np.isfinite(reward)


@pytest.mark.hostile("traceback")
@pytest.mark.parametrize("call", ["step", "reset"])
def test_a_closed_env_says_so(call, backend):
    """step() after close() raised AttributeError: 'NoneType' object has no attribute
    'apply_pd_control'."""
    env = envs.make("Reach", backend=backend)
    env.reset(seed=0)
    env.close()
    with pytest.raises(pb.InvalidArgument, match="env is closed; make a new one"):
        env.step(np.zeros(env.action_space.shape)) if call == "step" else env.reset(seed=1)

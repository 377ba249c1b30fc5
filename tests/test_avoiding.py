"""The privileged ReachAvoid controller (the demonstrator `imitate` clones): its program solver
and what it achieves in a real engine."""

from __future__ import annotations

import numpy as np
import pytest

from envs.avoiding import AvoidingController, collision_points, soft_qp
from envs.registration import make
from envs.scripted import final_infos

from .conftest import BACKENDS


def test_soft_qp_meets_an_active_constraint_and_leaves_an_idle_one_alone():
    # min 0.5 |x - (1, 1)|^2 with x0 <= 0.25 (active) and x1 >= -5 (idle): x = (0.25, 1)
    hess, lin = np.eye(2), np.array([1.0, 1.0])
    rows = np.array([[-1.0, 0.0], [0.0, 1.0]])
    rhs = np.array([-0.25, -5.0])
    x = soft_qp(hess, lin, rows, rhs, weight=1e6)
    np.testing.assert_allclose(x, [0.25, 1.0], atol=1e-5)


def test_collision_points_lie_on_the_links_surfaces():
    env = make("ReachAvoid", backend="mujoco")
    try:
        engine = env.unwrapped.engine
        points = collision_points(engine.model.source_text, engine.link_names)
        # every Panda link with a collision mesh, each thinned to a few dozen points
        assert {"panda_link3", "panda_link6", "panda_hand", "panda_leftfinger"} <= set(points)
        assert all(5 <= len(p) <= 400 for p in points.values()), \
            {k: len(v) for k, v in points.items()}
        # the hand's collision mesh is 20 cm across its opening (y) and 6 cm thick (x)
        extent = points["panda_hand"].max(axis=0) - points["panda_hand"].min(axis=0)
        np.testing.assert_allclose(extent[:2], [0.063, 0.204], atol=0.01)
    finally:
        env.close()


def _outcomes(backend: str, **env_kwargs) -> tuple[int, int]:
    """(successes, episodes with a collision) of the controller on 12 seeds outside every
    training and validation range."""
    env = make("ReachAvoid", backend=backend, **env_kwargs)
    try:
        infos = final_infos(env, AvoidingController(env), range(7000, 7012))
    finally:
        env.close()
    return (sum(bool(i["is_success"]) for i in infos), sum(bool(i["collided"]) for i in infos))


@pytest.mark.parametrize("backend", BACKENDS)
def test_controller_reaches_past_both_balls_without_contact(backend):
    """12 seeds outside every training and validation range; on 100 such seeds it reached
    98% / 98% (MuJoCo / PyBullet) with no collision (training/policies/README.md)."""
    wins, hits = _outcomes(backend)
    assert wins >= 11, (backend, wins)  # >= 92% of 12
    assert hits <= 1, (backend, hits)


@pytest.mark.parametrize("backend", BACKENDS)
def test_controller_poses_its_program_for_the_state_a_late_action_lands_on(backend):
    """One control step of action latency: the program counts the queued action's motion and
    the ball one step on. On 100 seeds (5000..5099) it reached 91% / 92% with 3% / 4%
    collisions (MuJoCo / PyBullet); before it counted the queued motion (and with 1e-3 damping, momentum 1), 21 of 40
    seeds with 10 collisions."""
    wins, hits = _outcomes(backend, randomize={"latency_steps": [1, 1]})
    assert wins >= 10, (backend, wins)  # >= 83% of 12; 11 of 12 measured in both engines
    assert hits <= 1, (backend, hits)

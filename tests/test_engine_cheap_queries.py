"""The per-step queries the tasks use agree with the full ones they replace, in every engine:
`touching` with the bodies of `contact_forces`, `link_positions` with `link_pose`."""

from __future__ import annotations

import numpy as np
import pytest

import envs
from envs.scripted import IKController
from physics_bridge.errors import UnknownNameError


@pytest.mark.parametrize("task, bodies", [("Pick", ("cube", "ground", "panda_leftfinger")),
                                           ("ReachAvoid", ("obstacle", "post", "ground"))])
def test_touching_names_the_bodies_contact_forces_reports(backend, task, bodies):
    env = envs.make(task, backend=backend).unwrapped
    ctrl = IKController(env)
    eng = env.engine
    checks = touching = 0
    for seed in range(3):
        env.reset(seed=seed)
        ctrl.reset()
        for _ in range(60):
            _, _, terminated, truncated, _ = env.step(ctrl.act())
            for body in bodies:
                fast = eng.touching(body)
                assert fast == frozenset(c.body_b for c in eng.contact_forces(body)), body
                checks += 1
                touching += bool(fast)
            if terminated or truncated:
                break
    env.close()
    assert checks > 100
    if task == "Pick":  # grasps and the cube on the ground: most steps have contacts
        assert touching > checks / 3


def test_link_positions_are_the_link_frames(backend):
    env = envs.make("Reach", backend=backend).unwrapped
    env.reset(seed=1)
    env.step(np.full(7, 0.5))
    names = list(env.engine.link_names)
    expected = np.array([env.engine.link_pose(n).position for n in names])
    assert np.array_equal(env.engine.link_positions(names), expected)
    with pytest.raises(UnknownNameError, match="nope"):
        env.engine.link_positions(["panda_link1", "nope"])
    with pytest.raises(UnknownNameError):
        env.engine.touching("nope")
    env.close()

"""Shared fixtures: the installed backends and pybullet_data's real arms."""

from __future__ import annotations

import pytest

import physics_bridge as pb
from physics_bridge.robots import bundled_robot

BACKENDS = pb.available_backends()


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    return request.param


@pytest.fixture(scope="session")
def panda():
    return bundled_robot("panda")


@pytest.fixture(scope="session")
def iiwa():
    return bundled_robot("iiwa")


def need_two_backends():
    if len(BACKENDS) < 2:
        pytest.skip(f"agreement tests need MuJoCo and PyBullet; installed: {BACKENDS}")

"""Gymnasium ids for the tasks, registered in one loop when `envs` is imported."""

from __future__ import annotations

import gymnasium as gym

from physics_bridge import InvalidArgument

NAMESPACE = "physics_bridge"

# name -> (entry point, time limit in control steps)
TASKS = {
    "Reach": ("envs.reach:ReachEnv", 50),
    "Pick": ("envs.pick:PickEnv", 100),
    "ReachAvoid": ("envs.reach_avoid:ReachAvoidEnv", 75),
}


def env_id(name: str) -> str:
    return f"{NAMESPACE}/{name}-v0"


def register_all() -> list[str]:
    """Register every task id once; returns the ids."""
    ids = []
    for name, (entry_point, steps) in TASKS.items():
        gid = env_id(name)
        if gid not in gym.registry:
            gym.register(id=gid, entry_point=entry_point, max_episode_steps=steps)
        ids.append(gid)
    return ids


def make(name: str, backend: str = "mujoco", **kwargs) -> gym.Env:
    """Build a task by short name ('Reach') or full id, wrapped like gymnasium.make does."""
    gid = name if name.startswith(NAMESPACE + "/") else env_id(name)
    if gid not in gym.registry:
        raise InvalidArgument(f"unknown task {name!r}; valid: {', '.join(TASKS)}")
    return gym.make(gid, backend=backend, **kwargs)

"""The task list: every Gymnasium id of this package, registered in one loop on import.

Adding a task means one line in TASKS; its time limit is the task's own `max_episode_steps`.
"""

from __future__ import annotations

import importlib

import gymnasium as gym

from physics_bridge import InvalidArgument

NAMESPACE = "physics_bridge"

# task name -> entry point of its env class
TASKS = {
    "Reach": "envs.reach:ReachEnv",
    "Pick": "envs.pick:PickEnv",
    "ReachAvoid": "envs.reach_avoid:ReachAvoidEnv",
}


def env_class(name: str):
    """The env class of a task name."""
    module, _, attr = TASKS[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def env_id(name: str) -> str:
    """Full gymnasium id for a task name, case-insensitive (`reach` -> `physics_bridge/Reach-v0`);
    a full id (`physics_bridge/Reach-v0`, `Pendulum-v1`) passes unchanged."""
    if name in TASKS:
        return f"{NAMESPACE}/{name}-v0"
    lowered = {t.lower(): t for t in TASKS}
    if isinstance(name, str) and name.lower() in lowered:
        return f"{NAMESPACE}/{lowered[name.lower()]}-v0"
    if isinstance(name, str) and "-v" in name:
        return name
    raise InvalidArgument(
        f"unknown task {name!r}; expected one of {', '.join(TASKS)} or a full gymnasium id "
        "such as physics_bridge/Reach-v0")


def is_bridge_env(name: str) -> bool:
    """True for this package's tasks, which take a `backend=` argument."""
    return env_id(name).startswith(NAMESPACE + "/")


def register_all() -> list[str]:
    """Register every task id once; returns the ids."""
    ids = []
    for name, entry_point in TASKS.items():
        gid = env_id(name)
        if gid not in gym.registry:
            steps = env_class(name).task_class.max_episode_steps
            gym.register(id=gid, entry_point=entry_point, max_episode_steps=steps)
        ids.append(gid)
    return ids


def make(name: str, backend: str = "mujoco", **kwargs) -> gym.Env:
    """Build a task by short name ('Reach') or full id, wrapped like gymnasium.make does."""
    gid = env_id(name)
    if gid not in gym.registry:
        raise InvalidArgument(f"unknown task {name!r}; valid: {', '.join(TASKS)}")
    return gym.make(gid, backend=backend, **kwargs)

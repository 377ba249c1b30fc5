"""Train a policy in one engine, check it in the other: PPO training, cross-engine validation,
robustness tests and ONNX export.

This module imports without torch: stable-baselines3, torch and onnxruntime are imported
inside the functions that need them (install them with `pip install physics-bridge[rl]`).
"""

from __future__ import annotations

import logging

from physics_bridge.errors import BackendNotAvailable, InvalidArgument

log = logging.getLogger(__name__)

TASKS = ("Reach", "Pick", "ReachAvoid")
RL_EXTRA_HINT = 'install the training extra: pip install "physics-bridge[rl]"'


def env_id(name: str) -> str:
    """Full gymnasium id for a task name: `Reach` -> `physics_bridge/Reach-v0`; full ids pass."""
    if name in TASKS:
        return f"physics_bridge/{name}-v0"
    lowered = {t.lower(): t for t in TASKS}
    if name.lower() in lowered:
        return f"physics_bridge/{lowered[name.lower()]}-v0"
    if "-v" in name:
        return name
    raise InvalidArgument(
        f"unknown env {name!r}; expected one of {', '.join(TASKS)} or a full gymnasium id "
        "such as physics_bridge/Reach-v0")


def is_bridge_env(name: str) -> bool:
    """True for the physics_bridge tasks, which take a `backend=` argument."""
    return env_id(name).startswith("physics_bridge/")


def make_env(name: str, backend: str, guard: bool = True, **kwargs):
    """Create the gymnasium env `name` in `backend`.

    With `guard`, a step that raises SimulationDiverged ends the episode (truncated, with
    `info["diverged"] = True`) instead of ending the whole training or validation run.
    Ids outside physics_bridge (e.g. `Pendulum-v1`) ignore the backend; they exist so that
    the training machinery can be checked on a cheap stand-in task.
    """
    import gymnasium as gym

    full = env_id(name)
    if full.startswith("physics_bridge/"):
        try:
            import envs  # noqa: F401  (registers the physics_bridge ids)
        except ModuleNotFoundError as exc:
            raise BackendNotAvailable(
                f"the envs package is needed for {full}: {exc}") from None
        kwargs["backend"] = backend
    try:
        env = gym.make(full, **kwargs)
    except gym.error.Error as exc:
        raise InvalidArgument(f"cannot make env {full!r}: {exc}") from None
    return _divergence_guard(env) if guard else env


def _divergence_guard(env):
    import gymnasium as gym

    from physics_bridge.errors import SimulationDiverged

    class DivergenceGuard(gym.Wrapper):
        """End the episode when the physics blows up; count how often it happened."""

        def __init__(self, env):
            super().__init__(env)
            self.divergences = 0
            self._last_obs = None

        def reset(self, **kwargs):
            obs, info = self.env.reset(**kwargs)
            self._last_obs = obs
            return obs, info

        def step(self, action):
            try:
                obs, reward, terminated, truncated, info = self.env.step(action)
            except SimulationDiverged as exc:
                self.divergences += 1
                log.warning("episode ended early: %s", exc)
                return self._last_obs, 0.0, False, True, {"is_success": False, "diverged": True,
                                                          "divergence": str(exc)}
            self._last_obs = obs
            return obs, reward, terminated, truncated, info

    return DivergenceGuard(env)


def require_rl() -> None:
    """Raise BackendNotAvailable, naming the extra to install, when torch or SB3 is missing."""
    missing = []
    for module in ("torch", "stable_baselines3"):
        try:
            __import__(module)
        except ModuleNotFoundError:
            missing.append(module)
    if missing:
        raise BackendNotAvailable(f"{', '.join(missing)} not installed; {RL_EXTRA_HINT}")


__all__ = ["RL_EXTRA_HINT", "TASKS", "env_id", "is_bridge_env", "make_env", "require_rl"]

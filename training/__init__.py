"""Train a policy in one engine, check it in the other: PPO training, cross-engine validation,
robustness tests and ONNX export.

This module imports without torch: stable-baselines3, torch and onnxruntime are imported
inside the functions that need them (install them with `pip install physics-bridge[rl]`).
"""

from __future__ import annotations

import logging

from envs.registration import TASKS, env_id, is_bridge_env
from physics_bridge.errors import BackendNotAvailable, InvalidArgument

log = logging.getLogger(__name__)

RL_EXTRA_HINT = 'install the training extra: pip install "physics-bridge[rl]"'


def make_env(name: str, backend: str, guard: bool = True, **kwargs):
    """Create the gymnasium env `name` in `backend`.

    With `guard`, a step that raises SimulationDiverged ends the episode (truncated, with
    `info["diverged"] = True`) instead of ending the whole training or validation run.
    Ids outside physics_bridge (e.g. `Pendulum-v1`) ignore the backend; they exist so that
    the training machinery can be checked on a cheap stand-in task.
    """
    import gymnasium as gym

    full = env_id(name)
    if is_bridge_env(full):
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


def one_torch_thread() -> None:
    """Run torch (when loaded) on one thread: a policy's actions then do not depend on how many
    cores the worker it runs on has, and workers sharing a machine do not oversubscribe it."""
    import sys

    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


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


__all__ = ["RL_EXTRA_HINT", "TASKS", "env_id", "is_bridge_env", "make_env", "one_torch_thread",
           "require_rl"]

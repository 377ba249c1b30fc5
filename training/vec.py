"""The vector env PPO trains on: N BridgeEnvs stepped in one loop in this process.

The physics of one control step costs about 0.2-0.5 ms, while every vector step also pays
about 1.5 ms of fixed SB3 work (policy forward, VecNormalize, rollout buffer). Worker
processes (SubprocVecEnv) add a pipe round trip per step on top, and with 2 envs the main
process waited on its pipes for half of the run. One process with 16-32 envs amortises the
fixed work over many env steps instead; see `bench/train_throughput.py` for the measurement.
Splitting the envs over two processes does not pay on the 2-vCPU machines this project runs
on: two processes stepping 16 MuJoCo Reach envs each, at the same time on an otherwise idle
machine, each took 1.9-2.4x as long per step as one alone (10.4-14.9 against 5.5-7.4 ms, three
trials), so a vector env with half of its envs in a worker stepped 0.8-0.9x as fast as this.

What SB3's wrappers did per env is done here inline, with the same results:
- Monitor's `info["episode"]` (return, length, time) at the end of each episode;
- the time limit: a BridgeEnv truncates at its task's `max_episode_steps` itself;
- the divergence guard of `training.make_env`: a step that raises SimulationDiverged ends the
  episode (truncated, `info["diverged"]`), counted in `divergences`.
Seeding is make_vec_env's: env i is reset with seed + i the first time and later resets
continue its own generator, so a seed gives bitwise the rollouts DummyVecEnv gives.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from envs.registration import env_class, env_id, is_bridge_env
from physics_bridge.errors import InvalidArgument, SimulationDiverged

log = logging.getLogger(__name__)


def bare_env(name: str, backend: str, **kwargs):
    """The task's BridgeEnv itself, without gymnasium's wrappers (they cost nothing here but
    a call each, and their checks are the env's own)."""
    full = env_id(name)
    if not is_bridge_env(full):
        raise InvalidArgument(f"BridgeVecEnv runs this package's tasks only, not {full!r}; "
                              "use vec='dummy' for other gymnasium ids")
    return env_class(full.split("/")[1].rsplit("-v", 1)[0])(backend=backend, **kwargs)


class BridgeVecEnv(VecEnv):
    """N envs of one task and backend, stepped in a loop into preallocated arrays."""

    def __init__(self, name: str, backend: str, n_envs: int, env_kwargs: dict | None = None,
                 train_info: bool = True):
        if n_envs < 1:
            raise InvalidArgument(f"n_envs must be >= 1, got {n_envs}")
        self.envs = []
        try:
            for _ in range(n_envs):
                env = bare_env(name, backend, **(env_kwargs or {}))
                # training never reads the flags that exist for reports only (env.report_info)
                env.report_info = not train_info
                self.envs.append(env)
        except BaseException:
            for env in self.envs:
                env.close()
            raise
        first = self.envs[0]
        super().__init__(n_envs, first.observation_space, first.action_space)
        self.metadata = first.metadata
        self.render_mode = None
        self._obs = np.zeros((n_envs, *first.observation_space.shape), dtype=np.float32)
        self._rew = np.zeros(n_envs, dtype=np.float32)
        self._done = np.zeros(n_envs, dtype=bool)
        self._ep_return = np.zeros(n_envs)
        self._ep_length = np.zeros(n_envs, dtype=np.int64)
        self._t0 = time.time()
        self._actions = None
        self.divergences = [0] * n_envs

    # ----- VecEnv API -----------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        for i, env in enumerate(self.envs):
            options = {"options": self._options[i]} if self._options[i] else {}
            self._obs[i], self.reset_infos[i] = env.reset(seed=self._seeds[i], **options)
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        infos = []
        for i, env in enumerate(self.envs):
            try:
                obs, reward, terminated, truncated, info = env.step(self._actions[i])
            except SimulationDiverged as exc:
                self.divergences[i] += 1
                log.warning("episode ended early: %s", exc)
                obs, reward, terminated, truncated = self._obs[i].copy(), 0.0, False, True
                info = {"is_success": False, "diverged": True, "divergence": str(exc)}
            self._rew[i] = reward
            self._ep_return[i] += reward
            self._ep_length[i] += 1
            done = terminated or truncated
            self._done[i] = done
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:
                info["terminal_observation"] = obs
                info["episode"] = {"r": round(float(self._ep_return[i]), 6),
                                   "l": int(self._ep_length[i]),
                                   "t": round(time.time() - self._t0, 6)}
                self._ep_return[i] = 0.0
                self._ep_length[i] = 0
                obs, self.reset_infos[i] = env.reset()
            self._obs[i] = obs
            infos.append(info)
        return self._obs.copy(), self._rew.copy(), self._done.copy(), infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def get_attr(self, attr_name: str, indices=None) -> list:
        if attr_name == "divergences":
            return [self.divergences[i] for i in self._get_indices(indices)]
        return [getattr(self.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        for i in self._get_indices(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        return [getattr(self.envs[i], method_name)(*args, **kwargs)
                for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        return [env.render() for env in self.envs]

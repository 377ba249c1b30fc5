"""Behaviour cloning from the scripted controller, with DAgger, into a PPO-shaped policy.

The scripted IK controller (`envs.scripted`) solves Pick in every seed in both engines, so its
actions are labels for a policy that needs no planner at run time. A policy that only copies
the controller's own trajectories drifts into states it never saw, so the data grows in rounds
(DAgger): round 0 runs the controller with Gaussian noise on the actions it sends (the labels
stay the clean ones), and every later round runs the policy trained so far, while the
controller, stepping beside it on the same states, labels each step. The policy is the actor
of an SB3 PPO MLP policy (tanh layers, mean action), trained by least squares on observations
normalised like VecNormalize does; the bundle is written by `convert.bundle_from_model`, so
it loads, validates and exports like every PPO policy.

Reproducible from the seed: demonstration episode k of round r uses seed + r * episodes + k,
torch runs on one thread, and minibatches come from a seeded generator. Nothing here is
bitwise the same across machines with another BLAS.
"""

from __future__ import annotations

import logging
import math
import platform
import time
from dataclasses import asdict, dataclass

import numpy as np

from physics_bridge.errors import InvalidArgument
from physics_bridge.progress import progress

from . import env_id, require_rl, robot_match
from .bundle import net_arch_problem
from .convert import bundle_from_model

log = logging.getLogger(__name__)


# the imitate command's flag for each ImitationConfig field it sets
_FLAGS = {name: f"--{name.replace('_', '-')} ({name})" for name in (
    "episodes", "rounds", "epochs", "noise", "round_noise", "beta", "goal_weight",
    "goal_radius", "reset_spread")}


@dataclass(frozen=True)
class ImitationConfig:
    """rounds of DAgger after round 0, `episodes` per round; `noise` is the std of the
    Gaussian added to the controller's actions in round 0; beta the probability that the
    controller rather than the policy acts at a step of the later rounds; `round_noise` the
    std of the Gaussian added to whichever acts in the later rounds (DART: the data then
    covers the states a slightly wrong policy drifts into, around every trajectory);
    `anneal` lets the learning rate fall to 0 along a cosine over each round's epochs, so the
    last epochs settle instead of jittering at the full step size; `reset_spread` [rad] starts
    every collection episode with the arm joints at home + U(-spread, spread) (the envs'
    `joint_spread` reset option; 0: at home), so the data covers the starts the robustness
    table's init-spread test draws, which domain randomisation does not vary; `goal_weight`
    is the weight in the least squares of the states within `goal_radius` [m] of the task's
    goal (`info["distance"]`), 1 for every other state (1: plain least squares). An episode
    ends on success, so the states of the final approach are few (5% of the avoiding
    controller's are within 4 cm on ReachAvoid), yet they decide success: a clone that stops
    2.1-2.4 cm short of a 2 cm goal fails as surely as one that collides (half the bundled
    clone's failures on ReachAvoid's tuning seeds, trained with goal_weight 1)."""

    episodes: int = 200
    rounds: int = 4
    noise: float = 0.3
    beta: float = 0.2
    epochs: int = 30
    batch_size: int = 256
    learning_rate: float = 1e-3
    net_arch: tuple = (128, 128)
    clip_obs: float = 10.0
    round_noise: float = 0.0
    anneal: bool = False
    reset_spread: float = 0.0
    goal_weight: float = 1.0
    goal_radius: float = 0.04

    def __post_init__(self):
        if net_arch_problem(self.net_arch):
            raise InvalidArgument(f"--net-arch: {net_arch_problem(self.net_arch)}, e.g. "
                                  "128,128")
        # each field with its allowed range, named by its flag and by the field (for callers
        # of the library); NaN passes no comparison, so is refused
        problems = [f"{_FLAGS.get(name, name)} must be {allowed}, got {getattr(self, name)!r}"
                    for name, ok, allowed in (
                        ("episodes", self.episodes >= 1, "a whole number >= 1"),
                        ("rounds", self.rounds >= 0, "a whole number >= 0"),
                        ("epochs", self.epochs >= 1, "a whole number >= 1"),
                        ("batch_size", self.batch_size >= 2, ">= 2"),
                        ("noise", 0 <= self.noise < 2, "in [0, 2)"),
                        ("round_noise", 0 <= self.round_noise < 2, "in [0, 2)"),
                        ("beta", 0 <= self.beta <= 1, "in [0, 1]"),
                        ("learning_rate", 0 < self.learning_rate < math.inf,
                         "a finite number > 0"),
                        ("goal_weight", 0 < self.goal_weight < math.inf, "a finite number > 0"),
                        ("goal_radius", 0 < self.goal_radius < math.inf,
                         "a finite number > 0 [m]"),
                        ("reset_spread", 0 <= self.reset_spread <= np.pi, "in [0, pi] rad"))
                    if not ok]
        if problems:
            raise InvalidArgument("; ".join(problems))


class _Student:
    """The policy being trained: normalisation statistics plus the PPO model's actor."""

    def __init__(self, model, venv, clip: float):
        import torch

        self.model, self.venv, self.clip = model, venv, clip
        self.torch = torch
        policy = model.policy
        self.params = list(policy.mlp_extractor.policy_net.parameters()) + \
            list(policy.action_net.parameters())

    def set_statistics(self, obs: np.ndarray) -> None:
        rms = self.venv.obs_rms
        rms.mean = obs.mean(axis=0)
        rms.var = obs.var(axis=0)
        rms.count = float(len(obs))

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return self.venv.normalize_obs(obs).astype(np.float32)

    def mean(self, x):
        policy = self.model.policy
        return policy.action_net(policy.mlp_extractor.policy_net(x))

    def act(self, obs: np.ndarray) -> np.ndarray:
        with self.torch.no_grad():
            x = self.torch.as_tensor(self.normalize(obs[None]))
            return np.clip(self.mean(x).numpy()[0].astype(np.float64), -1.0, 1.0)

    def fit(self, obs: np.ndarray, actions: np.ndarray, cfg: ImitationConfig,
            rng: np.random.Generator, distance: np.ndarray | None = None) -> float:
        """Least squares on the data set, the states within cfg.goal_radius of the goal
        (`distance` [m], per sample) weighted by cfg.goal_weight; returns the last epoch's mean
        loss."""
        torch = self.torch
        x = torch.as_tensor(self.normalize(obs))
        y = torch.as_tensor(actions.astype(np.float32))
        weight = None
        if cfg.goal_weight != 1.0 and distance is not None:
            w = np.where(distance < cfg.goal_radius, cfg.goal_weight, 1.0)
            weight = torch.as_tensor((w / w.mean()).astype(np.float32))[:, None]
        opt = torch.optim.Adam(self.params, lr=cfg.learning_rate)
        n, loss_sum = len(x), 0.0
        batches_per_epoch = -(-n // cfg.batch_size)
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
            opt, cfg.epochs * batches_per_epoch) if cfg.anneal else None
        for epoch in range(cfg.epochs):
            order = torch.as_tensor(rng.permutation(n))
            loss_sum, batches = 0.0, 0
            for start in range(0, n, cfg.batch_size):
                idx = order[start:start + cfg.batch_size]
                err = (self.mean(x[idx]) - y[idx]) ** 2
                loss = err.mean() if weight is None else (weight[idx] * err).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                if schedule is not None:
                    schedule.step()
                loss_sum += float(loss.detach())
                batches += 1
            loss_sum /= max(batches, 1)
        return loss_sum


def _episode(env, expert, seed: int, student, cfg: ImitationConfig, rng, data) -> bool:
    """One episode; appends (observation, controller action, distance to the goal) triples to
    data; returns success."""
    obs, info = env.reset(seed=int(seed), options={"joint_spread": cfg.reset_spread}
                       if cfg.reset_spread > 0 else None)
    expert.reset()
    while True:
        label = expert.act()
        if student is None:
            action = np.clip(label + rng.normal(0.0, cfg.noise, size=label.shape), -1, 1) \
                if cfg.noise > 0 else label
        else:
            action = label if rng.uniform() < cfg.beta else student.act(obs)
            if cfg.round_noise > 0:
                action = np.clip(action + rng.normal(0.0, cfg.round_noise, size=label.shape),
                                 -1, 1)
        data[0].append(obs)
        data[1].append(label)
        data[2].append(float(info.get("distance", np.inf)))
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return bool(info.get("is_success", False))


def demonstrator(env: str):
    """The controller class whose actions are the labels for `env`: the privileged
    constraint-based one for ReachAvoid (the scripted waypoint rule reaches about half of its
    seeds), the scripted IK controller for the others."""
    from envs.avoiding import AvoidingController
    from envs.scripted import IKController

    return AvoidingController if env_id(env) == env_id("ReachAvoid") else IKController


def imitate(env: str, backend: str, seed: int = 0, out="runs/bc",
            config: ImitationConfig | None = None, env_kwargs: dict | None = None,
            progress_bar: bool = True, command: str | None = None, force: bool = False):
    """Train a policy on `env` in `backend` by behaviour cloning the scripted controller with
    DAgger, and write its bundle to `out`. Returns a train.TrainResult."""
    require_rl()
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    from .train import TrainResult, commit_policy, library_versions, policy_output
    from .vec import BridgeVecEnv

    cfg = config or ImitationConfig()
    # the same output rules as train: a foreign non-empty folder is refused unless force, and
    # only the files this run wrote are recorded (and ever replaced by a later run)
    out, folder, replaced = policy_output(out, "imitate", force)
    full = env_id(env)
    kwargs = dict(env_kwargs or {})
    torch.set_num_threads(1)
    set_random_seed(seed)
    venv = BridgeVecEnv(full, backend, 1, kwargs, train_info=False)
    norm = VecNormalize(venv, norm_obs=True, norm_reward=False, clip_obs=cfg.clip_obs)
    model = PPO("MlpPolicy", norm, seed=seed, device="cpu", verbose=0, n_steps=2,
                batch_size=2, policy_kwargs={"net_arch": list(cfg.net_arch)})
    student = _Student(model, norm, cfg.clip_obs)
    env_ = venv.envs[0]
    env_info = robot_match.env_record(full, env_)
    expert_class = demonstrator(env)
    expert = expert_class(env_)
    rng = np.random.default_rng(seed)
    data: tuple[list, list, list] = ([], [], [])
    rounds, steps = [], 0
    t0 = time.perf_counter()
    folder.prepare()
    try:
        with progress((cfg.rounds + 1) * cfg.episodes, "imitating", progress_bar) as tick:
            for r in range(cfg.rounds + 1):
                before = len(data[0])
                wins = 0
                for k in range(cfg.episodes):
                    wins += _episode(env_, expert, seed + r * cfg.episodes + k,
                                     None if r == 0 else student, cfg, rng, data)
                    tick()
                steps += len(data[0]) - before
                if r == 0 and wins < cfg.episodes / 2:
                    # the labels are the controller's: a clone learns its failures too
                    log.warning("the scripted controller (%s) succeeds in %.0f%% of round 0's "
                                "episodes on %s; a clone of it cannot do better, so the policy "
                                "this run writes will fail as often. Give the controller an arm "
                                "it can solve the task on, or train with `train` (PPO) instead",
                                expert_class.__name__, 100 * wins / cfg.episodes,
                                env_.robot.name)
                obs, actions = np.array(data[0]), np.array(data[1])
                student.set_statistics(obs)
                loss = student.fit(obs, actions, cfg, rng, np.array(data[2]))
                rounds.append({"round": r, "acting": "controller + noise" if r == 0
                               else f"policy (controller with p={cfg.beta:g})",
                               "success": wins / cfg.episodes, "samples": int(len(obs)),
                               "loss": round(loss, 6)})
                log.info("round %d: %s acting, success %.2f, %d samples, loss %.5f", r,
                         rounds[-1]["acting"], wins / cfg.episodes, len(obs), loss)
    except BaseException:
        folder.discard()  # nothing of this run is kept; a folder it created is removed
        raise
    finally:
        wall = time.perf_counter() - t0
        venv.close()
    meta = {"env": full, "backend": backend, "method": "behaviour cloning + DAgger from "
            f"{expert_class.__module__}.{expert_class.__name__}", "steps": steps, "seed": seed,
            "wall_time_s": round(wall, 1), "env_kwargs": kwargs, "imitation": asdict(cfg),
            "rounds": rounds,
            "training_reset_seeds": f"{seed}..{seed + (cfg.rounds + 1) * cfg.episodes - 1}",
            "command": command or "training.imitate.imitate(...)", "versions": library_versions(),
            "cpu": platform.processor() or platform.machine()}
    bundle_from_model(model, norm, out, env_info, meta)
    commit_policy(out, folder, replaced)
    return TrainResult(out, wall, steps, meta)

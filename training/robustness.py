"""Robustness tests practitioners run before trusting a policy, as gymnasium wrappers.

Each test perturbs one thing per episode, drawn from a generator seeded by the episode seed, so
that the same seed gives the same perturbation in every engine:

| test            | what changes                                                              |
|-----------------|---------------------------------------------------------------------------|
| nominal         | nothing                                                                   |
| damping ±20%    | each joint's damping (viscous joint damping + the PD's kd) × U(0.8, 1.2)  |
| friction ±30%   | sliding friction of every link and object × U(0.7, 1.3) (envs randomize)  |
| mass ±10%       | every link mass × U(0.9, 1.1) (envs randomize)                            |
| obs noise 5 mm  | N(0, 5 mm) on every position in the observation (EE, goal, relative)      |
| init spread     | arm joints start at home + U(-0.15, 0.15) rad instead of home             |
| latency 1 / 2   | actions delayed by 1 or 2 control steps (envs randomize)                  |

Engine parameters are changed only through the physics_bridge interface the env exposes
(`env.unwrapped.engine`), never with engine-specific calls.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from physics_bridge import available_backends
from physics_bridge.errors import CapabilityMissing, InvalidArgument
from physics_bridge.parallel import Executor, run_jobs, seed_ranges
from physics_bridge.progress import progress
from .validate import (EPISODES_PER_JOB, HELD_OUT_SEED, check_per_job, check_seeds,
                       evaluate, wilson_interval)

# Offsets keep the wrappers' draws independent of the env's own generator.
_SEED_SALT = 7_919


class _SeededWrapper(gym.Wrapper):
    """A wrapper with its own generator, reseeded from each reset seed."""

    label = ""

    def __init__(self, env):
        super().__init__(env)
        self.rng = np.random.default_rng(_SEED_SALT)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng([_SEED_SALT, int(seed)])
        return self._after_reset(*self.env.reset(seed=seed, options=options))

    def _after_reset(self, obs, info):
        return obs, info

    def _bridge(self):
        u = self.env.unwrapped
        if getattr(u, "engine", None) is None or not hasattr(u, "params"):
            raise CapabilityMissing(
                f"{self.label} needs a physics_bridge env (envs.BridgeEnv); got {type(u).__name__}")
        return u


class JointDampingScale(_SeededWrapper):
    """Scale each joint's total damping D = d + kd (viscous joint damping + the PD's derivative
    gain) by a factor s drawn in [lo, hi] per joint and per episode.

    The Panda's URDF declares no joint damping, so the damping the arm has is the controller's
    kd. An increase goes into the engine's joint damping, (s - 1) * D on top of d, which both
    engines integrate stably even at 10x (a 10x kd in an explicit PD law is not). A decrease
    scales d and kd by s.
    """

    def __init__(self, env, lo: float = 0.8, hi: float = 1.2):
        super().__init__(env)
        if not 0 < lo <= hi:
            raise InvalidArgument(f"damping scale must satisfy 0 < lo <= hi, got {lo}, {hi}")
        self.lo, self.hi = lo, hi
        self.label = (f"damping x{lo:g}" if lo == hi else
                      f"damping ±{100 * (hi - 1):.0f}%" if abs(lo + hi - 2) < 1e-9
                      else f"damping x[{lo:g}, {hi:g}]")

    def _after_reset(self, obs, info):
        u = self._bridge()
        engine = u.engine
        s = self.rng.uniform(self.lo, self.hi, size=engine.n_joints)
        d = np.asarray(u.nominal.joint_damping, dtype=float)
        # without env randomisation the env keeps params across resets, so start from nominal
        kd = np.asarray(u.nominal.kd if u.randomization is None else u.params.kd, dtype=float)
        up = s >= 1
        d_new = np.where(up, d + (s - 1) * (d + kd), s * d)
        kd_new = np.where(up, kd, s * kd)
        for name, dj, fj in zip(engine.joint_names, d_new, u.nominal.joint_friction):
            engine.set_joint_dynamics(name, damping=float(dj), friction=float(fj))
        u.set_pd_gains(kd=kd_new)  # reset's PD hold was issued with the old kd
        return obs, info


def position_indices(env) -> tuple[np.ndarray, np.ndarray]:
    """(indices, scale [m per unit]) of every position entry of a BridgeEnv observation."""
    return env.unwrapped.obs_layout.indices("m")


class PositionNoise(_SeededWrapper):
    """Add N(0, std [m]) to every position in the observation, in the obs's own scaling."""

    def __init__(self, env, std: float = 0.005):
        super().__init__(env)
        self.std = float(std)
        self.label = f"obs noise {1000 * std:g} mm"
        self.idx, self.scale = position_indices(env)

    def _noisy(self, obs):
        out = np.array(obs, dtype=np.float32)
        out[self.idx] += (self.rng.normal(0.0, self.std, size=len(self.idx)) / self.scale)
        return out

    def _after_reset(self, obs, info):
        return self._noisy(obs), info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return self._noisy(obs), r, term, trunc, info


class InitialStateSpread(gym.Wrapper):
    """Start the arm joints at home + U(-spread, spread) [rad] (clipped to the limits), through
    the envs' `joint_spread` reset option."""

    def __init__(self, env, spread: float = 0.15):
        super().__init__(env)
        self.spread = float(spread)
        self.label = f"init spread ±{spread:g} rad"

    def reset(self, *, seed=None, options=None):
        return self.env.reset(seed=seed, options={**(options or {}), "joint_spread": self.spread})


@dataclass(frozen=True)
class RobustnessTest:
    """One row of the table: a name, env keyword arguments, and wrappers to apply."""

    name: str
    env_kwargs: dict
    wrappers: tuple = ()


def _neutral_randomization(**changes) -> dict:
    """An envs randomisation dict that leaves everything at nominal except `changes`."""
    base = {"link_mass_scale": (1.0, 1.0), "friction_scale": (1.0, 1.0),
            "joint_damping": (0.0, 0.0), "gain_scale": (1.0, 1.0), "obs_noise_std": 0.0,
            "latency_steps": (0, 0)}
    base.update(changes)
    return {"randomize": base}


TESTS: tuple[RobustnessTest, ...] = (
    RobustnessTest("nominal", {}),
    RobustnessTest("damping ±20%", {}, (lambda e: JointDampingScale(e, 0.8, 1.2),)),
    RobustnessTest("friction ±30%", _neutral_randomization(friction_scale=(0.7, 1.3))),
    RobustnessTest("mass ±10%", _neutral_randomization(link_mass_scale=(0.9, 1.1))),
    RobustnessTest("obs noise 5 mm", {}, (lambda e: PositionNoise(e, 0.005),)),
    RobustnessTest("init spread ±0.15 rad", {}, (lambda e: InitialStateSpread(e, 0.15),)),
    RobustnessTest("latency 1 step", _neutral_randomization(latency_steps=(1, 1))),
    RobustnessTest("latency 2 steps", _neutral_randomization(latency_steps=(2, 2))),
)

# Strong, deliberate mismatches for `validate --perturb BACKEND:NAME` (see tests).
PERTURBATIONS: dict[str, Callable] = {
    "damping_x10": lambda e: JointDampingScale(e, 10.0, 10.0),
    "damping_x3": lambda e: JointDampingScale(e, 3.0, 3.0),
    "obs_noise_5mm": lambda e: PositionNoise(e, 0.005),
    "init_spread": lambda e: InitialStateSpread(e, 0.15),
}


def perturbation(name: str) -> Callable:
    try:
        factory = PERTURBATIONS[name]
    except KeyError:
        raise InvalidArgument(f"unknown perturbation {name!r}; valid: "
                              f"{', '.join(PERTURBATIONS)}") from None

    def wrap(env):
        w = factory(env)
        w.label = name
        return w

    wrap.label = name
    return wrap


def test_named(name: str) -> RobustnessTest:
    for test in TESTS:
        if test.name == name:
            return test
    raise InvalidArgument(f"unknown robustness test {name!r}; valid: "
                          f"{', '.join(t.name for t in TESTS)}")


def robustness_jobs(policy: str, env: str, backends: Sequence[str], episodes: int, seed: int,
                    tests: Sequence[str], per_job: int = EPISODES_PER_JOB,
                    env_kwargs: dict | None = None) -> list[dict]:
    """The sweep as jobs: every test in every engine, its seeds split into ranges;
    `env_kwargs` (the robot) go to every env, under each test's own."""
    return [{"policy": policy, "env": env, "backend": b, "test": t, "seeds": r,
             "env_kwargs": dict(env_kwargs or {})}
            for t in tests for b in backends for r in seed_ranges(seed, episodes, per_job)]


def robustness_job(job: dict) -> dict:
    """One job (run on any worker): success and length of each episode of the job's seeds."""
    from . import one_torch_thread
    from .policy import load_policy

    policy = load_policy(job["policy"])
    one_torch_thread()
    test = test_named(job["test"])
    first, n = job["seeds"]
    rep = evaluate(policy, job["env"], job["backend"], range(first, first + n),
                   {**job.get("env_kwargs", {}), **test.env_kwargs}, test.wrappers)
    return {"success": [bool(e.success) for e in rep.episodes],
            "length": [int(e.length) for e in rep.episodes]}


def _describe(job: dict) -> str:
    first, n = job["seeds"]
    return f"{job['test']} in {job['backend']}, seeds {first}..{first + n - 1}"


def robustness_table(jobs: Sequence[dict], results: Sequence[dict], policy: str, env: str,
                     backends: Sequence[str], episodes: int, seed: int) -> dict:
    """The JSON result from the jobs' results (in job order)."""
    cells: dict = {}
    for job, res in zip(jobs, results):
        cell = cells.setdefault((job["test"], job["backend"]), {"success": [], "length": []})
        cell["success"] += res["success"]
        cell["length"] += res["length"]
    rows = []
    for test in dict.fromkeys(job["test"] for job in jobs):
        row = {"test": test}
        for b in backends:
            c = cells[(test, b)]
            k = int(sum(c["success"]))
            row[b] = {"success_rate": k / episodes, "success_ci95": wilson_interval(k, episodes),
                      "mean_length": float(np.mean(c["length"]))}
        rows.append(row)
    return {"policy": policy, "env": env, "backends": list(backends), "episodes": episodes,
            "seeds": [seed, seed + episodes - 1], "tests": rows}


def robustness(policy, env: str, backends: Sequence[str] | None = None,
               episodes: int = 50, seed: int = HELD_OUT_SEED,
               tests: Sequence[RobustnessTest | str] = TESTS, show_progress: bool = False,
               executor: Executor | None = None, episodes_per_job: int = EPISODES_PER_JOB,
               env_kwargs: dict | None = None) -> dict:
    """Success of `policy` under each test, in each backend (seeds seed..seed+episodes-1).

    The tests are those of TESTS (given by name or as the test), on the env made with
    `env_kwargs` (e.g. {"robot": a model file}); every (test, engine) cell is
    split into jobs of `episodes_per_job` seeds that run on `executor` (default: serially, in
    this process). The result does not depend on the executor or the split.
    """
    from .policy import Policy, load_policy
    from .validate import check_policy

    if episodes < 1:
        raise InvalidArgument(f"--episodes must be >= 1, got {episodes}")
    check_per_job(episodes_per_job)
    check_seeds(seed, episodes)
    pol = policy if isinstance(policy, Policy) else load_policy(policy)
    backends = list(available_backends() if backends is None else backends)
    names = [t if isinstance(t, str) else t.name for t in tests]
    for name in names:
        test_named(name)
    check_policy(pol, env, backends[0], env_kwargs)  # a policy for another env fails here
    jobs = robustness_jobs(str(pol.path), env, backends, episodes, seed, names, episodes_per_job,
                           env_kwargs)
    with progress(episodes * len(backends) * len(names), "robustness", show_progress) as tick:
        sweep = run_jobs(robustness_job, jobs, executor, describe=_describe,
                         weights=[job["seeds"][1] for job in jobs], tick=tick)
    result = robustness_table(jobs, sweep.results, str(pol.path), env, backends, episodes, seed)
    return {**result, "env_kwargs": dict(env_kwargs or {})}


def format_table(result: dict) -> str:
    """The success table: one row per test, one column per engine (with 95% Wilson CI)."""
    bs = result["backends"]
    head = f"| {'test':24s} | " + " | ".join(f"{b:>22s}" for b in bs) + " |"
    lines = [(f"{result['env']}, {result['episodes']} episodes per cell, seeds "
             f"{result['seeds'][0]}..{result['seeds'][1]}"), head,
             "|" + "-" * 26 + "|" + "|".join("-" * 24 for _ in bs) + "|"]
    for row in result["tests"]:
        cells = []
        for b in bs:
            c = row[b]
            lo, hi = c["success_ci95"]
            cells.append(f"{100 * c['success_rate']:5.1f}% [{100 * lo:4.1f}, {100 * hi:5.1f}]")
        lines.append(f"| {row['test']:24s} | " + " | ".join(f"{c:>22s}" for c in cells) + " |")
    return "\n".join(lines)

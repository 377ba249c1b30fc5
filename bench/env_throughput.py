"""Env steps per second for every task and backend, against the raw engine cost in one run.

The raw cost is the same engine, model and scene replaying the engine calls the env made
(PD targets, steps, resets, object moves), with no env code in between; the overhead ratio is
raw steps/s over env steps/s. If panda-gym is importable, PandaReach-v3 is measured in the
same run.

    PYTHONPATH=. python bench/env_throughput.py [--steps 1000] [--rounds 5] [--json]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time

import numpy as np

import envs
import physics_bridge as pb


# The engine calls that change the simulation; recording them lets the raw measurement redo
# exactly the physics the env did (same targets, resets, object moves and contacts).
RECORDED = ("reset", "apply_pd_control", "apply_torque", "step", "set_object_pose",
            "set_link_mass", "set_friction", "set_joint_dynamics", "set_gravity")


def _record(engine) -> list:
    calls = []
    for name in RECORDED:
        original = getattr(engine, name)

        def call(*args, _name=name, _original=original, **kwargs):
            calls.append((_name, copy.deepcopy(args), copy.deepcopy(kwargs)))
            return _original(*args, **kwargs)
        setattr(engine, name, call)
    return calls


def _run_env(env, actions) -> None:
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()


def _timed(fn) -> float:
    """CPU seconds of this process spent in fn(): on a shared machine far steadier than the
    wall clock, which counts the time other users' jobs held the core."""
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def measure(name: str, backend: str, steps: int, rounds: int = 3,
            report_info: bool = True) -> dict:
    """Env and raw cost of the same episodes, in alternating rounds.

    The env runs a fixed random action sequence once recording every engine call that
    changes the simulation; each round then runs the env again from the same seed, and replays
    the recorded calls on a fresh engine of the same model and scene: the engine's own cost
    for that work, with no env code in between. report_info=False is the env as training
    steps it (training.vec): without the info flags only reports read.
    """
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (steps,) + envs.make(
        name, backend=backend).action_space.shape).astype(np.float32)
    env = envs.make(name, backend=backend)
    env.unwrapped.report_info = report_info
    env.reset(seed=0)
    calls = _record(env.unwrapped.engine)
    env.reset(seed=0)
    _run_env(env, actions)
    env.close()

    core = envs.make(name, backend=backend).unwrapped
    spec, objects = core.robot, list(core.engine.objects.values())
    core.close()
    eng = pb.make_engine(backend, spec.path, objects=objects, dt=0.002, home=list(spec.start))
    env = envs.make(name, backend=backend)
    env.unwrapped.report_info = report_info

    def run_env():
        env.reset(seed=0)
        _run_env(env, actions)

    def run_raw():
        for method, args, kwargs in calls:
            getattr(eng, method)(*args, **kwargs)

    ratios, env_best, raw_best = [], np.inf, np.inf
    for _ in range(rounds):
        t_env, t_raw = _timed(run_env), _timed(run_raw)
        ratios.append(t_env / t_raw)
        env_best, raw_best = min(env_best, t_env), min(raw_best, t_raw)
    env.close()
    eng.close()
    return {"task": name, "backend": backend, "report_info": report_info,
            "env_us_per_step": 1e6 * env_best / steps, "raw_us_per_step": 1e6 * raw_best / steps,
            "overhead_median": float(np.median(ratios)), "overhead_best": float(min(ratios))}


def panda_gym_rate(steps: int):
    try:
        import gymnasium as gym
        import panda_gym  # noqa: F401
    except ImportError:
        return None
    env = gym.make("PandaReach-v3")
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="control steps per measurement")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--rounds", type=int, default=5,
                        help="alternating env/raw rounds; the ratio is taken in each round")
    args = parser.parse_args(argv)
    rows = []
    for name in envs.registration.TASKS:
        for backend in pb.available_backends():
            for report_info in (True, False):
                rows.append(measure(name, backend, args.steps, args.rounds, report_info))
    rates = [panda_gym_rate(args.steps) for _ in range(3)]
    pg = None if rates[0] is None else max(rates)
    if args.json:
        print(json.dumps({"rows": rows, "panda_gym_reach_v3": pg}, indent=2))
        return 0
    print(f"CPU time per env step, best of {args.rounds} rounds of {args.steps} steps; overhead "
          "= env / raw engine calls, per round (median, best); load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{'task':<11} {'backend':<9} {'info':<8} {'env µs':>8} {'raw µs':>8} "
          f"{'median':>8} {'best':>7}" + ("  env steps/s vs PandaReach-v3" if pg else ""))
    for row in rows:
        line = (f"{row['task']:<11} {row['backend']:<9} "
                f"{'reports' if row['report_info'] else 'training':<8} "
                f"{row['env_us_per_step']:8.0f} {row['raw_us_per_step']:8.0f} "
                f"{row['overhead_median']:7.2f}x {row['overhead_best']:6.2f}x")
        if pg:
            line += f"  {1e6 / row['env_us_per_step'] / pg:6.1f}x"
        print(line)
    if pg:
        print(f"panda-gym PandaReach-v3: {pg:.0f} env steps/s of wall time (20 PyBullet steps "
              "at 500 Hz)")
    else:
        print("panda-gym is not installed here: PandaReach-v3 not measured "
              "(940 env steps/s on one core here, from ENGINE_FACTS.md)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Env steps per second for every task and backend, against the raw engine cost in one run.

The raw cost is the same engine, model and scene replaying the engine calls the env made
(PD targets, steps, resets, object moves), with no env code in between; the overhead ratio is
raw steps/s over env steps/s. If panda-gym is importable, PandaReach-v3 is measured in the
same run.

    PYTHONPATH=. python bench/env_throughput.py [--steps 2000] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import copy
import json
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


def measure(name: str, backend: str, steps: int) -> tuple[float, float]:
    """(env steps/s, raw steps/s) for the same episodes.

    The env runs a fixed random action sequence twice: once recording every engine call, once
    timed. The raw figure replays the recorded calls on a fresh engine of the same model and
    scene: the engine's own cost for that work, with no env code in between.
    """
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (steps,) + envs.make(
        name, backend=backend).action_space.shape).astype(np.float32)
    env = envs.make(name, backend=backend)
    env.reset(seed=0)
    calls = _record(env.unwrapped.engine)
    env.reset(seed=0)
    _run_env(env, actions)
    env.close()

    env = envs.make(name, backend=backend)
    env.reset(seed=0)
    t0 = time.perf_counter()
    _run_env(env, actions)
    env_rate = steps / (time.perf_counter() - t0)
    core = env.unwrapped
    spec, objects = core.robot, list(core.engine.objects.values())
    env.close()

    eng = pb.make_engine(backend, spec.urdf, objects=objects, dt=0.002, home=list(spec.home))
    t0 = time.perf_counter()
    for method, args, kwargs in calls:
        getattr(eng, method)(*args, **kwargs)
    raw_rate = steps / (time.perf_counter() - t0)
    eng.close()
    return env_rate, raw_rate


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
    parser.add_argument("--steps", type=int, default=2000, help="control steps per measurement")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeats", type=int, default=3,
                        help="alternating env/raw/panda-gym rounds; the best of each is kept")
    args = parser.parse_args(argv)
    rows = []
    # Alternate the measurements and keep each one's best round: on a shared machine the
    # speed drifts over seconds, and interleaving keeps the ratios comparable.
    for name in envs.registration.TASKS:
        for backend in pb.available_backends():
            e = r = 0.0
            for _ in range(args.repeats):
                env_rate, raw_rate = measure(name, backend, args.steps)
                e, r = max(e, env_rate), max(r, raw_rate)
            rows.append({"task": name, "backend": backend, "env_steps_per_s": e,
                         "raw_steps_per_s": r, "overhead": r / e})
    rates = [panda_gym_rate(args.steps) for _ in range(args.repeats)]
    pg = None if rates[0] is None else max(rates)
    if args.json:
        print(json.dumps({"rows": rows, "panda_gym_reach_v3": pg}, indent=2))
        return 0
    print(f"{'task':<11} {'backend':<9} {'env steps/s':>12} {'raw steps/s':>12} {'overhead':>9}"
          + ("  vs PandaReach-v3" if pg else ""))
    for row in rows:
        line = (f"{row['task']:<11} {row['backend']:<9} {row['env_steps_per_s']:12.0f} "
                f"{row['raw_steps_per_s']:12.0f} {row['overhead']:8.2f}x")
        if pg:
            line += f"  {row['env_steps_per_s'] / pg:6.1f}x"
        print(line)
    if pg:
        print(f"panda-gym PandaReach-v3: {pg:.0f} env steps/s (20 PyBullet steps at 500 Hz)")
    else:
        print("panda-gym is not installed here: PandaReach-v3 not measured "
              "(940 env steps/s on one core here, from ENGINE_FACTS.md)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Env steps per second for every task and backend, against the raw engine cost in one run.

The raw cost is the same engine, model and scene stepped with `apply_pd_control` + `step(20)`
per control step and nothing else; the overhead ratio is raw steps/s over env steps/s. If
panda-gym is importable, PandaReach-v3 is measured in the same run.

    PYTHONPATH=. python bench/env_throughput.py [--steps 2000] [--repeats 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import envs
import physics_bridge as pb


def env_rate(name: str, backend: str, steps: int) -> float:
    env = envs.make(name, backend=backend)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-0.3, 0.3, (steps,) + env.action_space.shape)
    acts = acts.astype(np.float32)
    t0 = time.perf_counter()
    for a in acts:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def raw_rate(name: str, backend: str, steps: int) -> float:
    """The same engine and scene, driven by a PD hold and 20 substeps per control step."""
    core = envs.make(name, backend=backend).unwrapped
    spec, objects = core.robot, list(core.engine.objects.values())
    core.close()
    eng = pb.make_engine(backend, spec.urdf, objects=objects, dt=0.002, home=list(spec.home))
    kp, kd = spec.gains()
    home = np.array(spec.home)
    wiggle = np.random.default_rng(0).uniform(-0.01, 0.01, (steps, len(home)))
    eng.reset()
    t0 = time.perf_counter()
    for k in range(steps):
        if k % 50 == 0:
            eng.reset()
        eng.apply_pd_control(home + wiggle[k], None, kp, kd, gravity_compensation=True)
        eng.step(20)
    rate = steps / (time.perf_counter() - t0)
    eng.close()
    return rate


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
                e = max(e, env_rate(name, backend, args.steps))
                r = max(r, raw_rate(name, backend, args.steps))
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

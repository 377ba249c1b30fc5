"""PPO training throughput of every task and backend against SB3 PPO on panda-gym, in one run.

Each configuration is built as `physics-bridge train` builds it (`training.train.build_ppo`:
the batched vector env, VecNormalize, PPO with the task's settings, torch on one thread) and
only `model.learn()` is timed. The reference is fixed: SB3 PPO on panda-gym's
PandaReachJoints-v3 with 2 DummyVecEnv envs, MultiInputPolicy, VecNormalize, n_steps 512,
batch 256, 10 epochs, a 64x64 MLP. The measurements alternate in rounds, and every ratio is
taken against the reference of the same round. On a shared machine the wall-clock rates move
with the other users' load, so each row also gives env steps per CPU-second of this process
(less sensitive to them) and the cores the rest of the machine used meanwhile.

    PYTHONPATH=. python bench/train_throughput.py [--steps 8192] [--rounds 3] [--before]
        [--tasks Reach,Pick,ReachAvoid] [--json OUT.json]

--before adds the training loop this project had before the batched env (2 SubprocVecEnv
workers, n_steps 512) on MuJoCo Reach.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

CLK = os.sysconf("SC_CLK_TCK")


def _machine_busy() -> float:
    """CPU-seconds the whole machine has spent busy since boot."""
    with open("/proc/stat") as f:
        parts = [int(v) for v in f.readline().split()[1:9]]
    return (sum(parts) - parts[3] - parts[4]) / CLK


def _children_cpu(venv) -> float:
    """CPU-seconds of a SubprocVecEnv's workers (0 for in-process envs)."""
    v = venv
    while hasattr(v, "venv"):
        v = v.venv
    total = 0.0
    for proc in getattr(v, "processes", []):
        try:
            with open(f"/proc/{proc.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / CLK
        except (FileNotFoundError, ProcessLookupError):
            pass
    return total


def _panda_gym(seed: int):
    import panda_gym  # noqa: F401  (registers the ids)
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(1)
    set_random_seed(seed)
    venv = make_vec_env("PandaReachJoints-v3", n_envs=2, seed=seed, vec_env_cls=DummyVecEnv)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=0.95)
    model = PPO("MultiInputPolicy", venv, seed=seed, device="cpu", verbose=0, n_steps=512,
                batch_size=256, n_epochs=10, learning_rate=1e-3, gamma=0.95, gae_lambda=0.95,
                policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0})
    return model, venv


def _ours(task: str, backend: str, seed: int, vec: str, n_envs: int, n_steps=None):
    from training.train import build_ppo, config_for, env_id

    cfg = config_for(task) if n_steps is None else config_for(task, n_steps=n_steps)
    return build_ppo(env_id(task), backend, n_envs, cfg, seed, vec)


def measure(build, steps: int) -> dict:
    """Time model.learn(steps) of a freshly built configuration."""
    model, venv = build()
    busy0, cpu0 = _machine_busy(), time.process_time() + _children_cpu(venv)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, progress_bar=False)
    wall = time.perf_counter() - t0
    cpu = time.process_time() + _children_cpu(venv) - cpu0
    others = max(_machine_busy() - busy0 - cpu, 0.0)
    done = int(model.num_timesteps)
    venv.close()
    return {"steps": done, "wall_s": wall, "steps_per_s": done / wall,
            "steps_per_cpu_s": done / max(cpu, 1e-9), "others_cores": others / wall}


def main(argv=None) -> int:
    import physics_bridge as pb
    from envs.registration import TASKS
    from training.train import DEFAULT_N_ENVS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=8192, help="env steps per measurement")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--backends", default=",".join(pb.available_backends()))
    parser.add_argument("--n-envs", type=int, default=DEFAULT_N_ENVS)
    parser.add_argument("--before", action="store_true",
                        help="also the loop before the batched env: 2 subprocess envs, MuJoCo Reach")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", metavar="OUT.json")
    args = parser.parse_args(argv)

    configs = {}
    for task in args.tasks.split(","):
        for backend in args.backends.split(","):
            configs[f"{task} {backend}"] = (lambda t=task, b=backend: _ours(
                t, b, args.seed, "batched", args.n_envs))
    if args.before:
        configs["Reach mujoco, 2 subproc envs (before)"] = lambda: _ours(
            "Reach", "mujoco", args.seed, "subproc", 2, n_steps=512)
    reference = "panda-gym PandaReachJoints-v3 (reference)"
    rows = {name: [] for name in [reference, *configs]}
    load = []
    for r in range(args.rounds):
        load.append(os.getloadavg()[0])
        ref = measure(lambda: _panda_gym(args.seed), args.steps)
        rows[reference].append({**ref, "ratio": 1.0, "cpu_ratio": 1.0})
        for name, build in configs.items():
            m = measure(build, args.steps)
            m["ratio"] = m["steps_per_s"] / ref["steps_per_s"]
            m["cpu_ratio"] = m["steps_per_cpu_s"] / ref["steps_per_cpu_s"]
            rows[name].append(m)
        print(f"round {r + 1}/{args.rounds} done (load average {load[-1]:.1f})", file=sys.stderr)

    reach = rows.get(f"Reach {args.backends.split(',')[0]}")
    summary = []
    for name, ms in rows.items():
        med = {k: statistics.median(m[k] for m in ms)
               for k in ("steps_per_s", "steps_per_cpu_s", "ratio", "cpu_ratio", "others_cores")}
        med["best_steps_per_s"] = max(m["steps_per_s"] for m in ms)
        if reach and name != reference:
            med["reach_over_this_per_cpu"] = (statistics.median(m["steps_per_cpu_s"]
                                                                for m in reach)
                                              / med["steps_per_cpu_s"])
        summary.append({"config": name, **med})
    result = {"steps": args.steps, "rounds": args.rounds, "n_envs": args.n_envs,
              "load_average_at_rounds": load, "cores": os.cpu_count(), "rows": summary,
              "raw": rows}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    print(f"PPO env steps/s, {args.rounds} alternating rounds of {args.steps} steps, "
          f"{args.n_envs} batched envs; {os.cpu_count()} cores, load average "
          f"{min(load):.1f}-{max(load):.1f}")
    print(f"{'configuration':<44}{'median':>8}{'best':>8}{'per CPU-s':>10}{'others':>8}"
          f"{'x ref':>7}{'x ref/CPU':>10}{'Reach/this':>11}")
    for row in summary:
        extra = row.get("reach_over_this_per_cpu")
        print(f"{row['config']:<44}{row['steps_per_s']:8.0f}{row['best_steps_per_s']:8.0f}"
              f"{row['steps_per_cpu_s']:10.0f}{row['others_cores']:8.2f}{row['ratio']:7.2f}"
              f"{row['cpu_ratio']:10.2f}" + (f"{extra:11.2f}" if extra else ""))
    print("median: wall-clock steps/s; others: cores the rest of the machine used meanwhile; "
          "x ref: median over rounds of the ratio to the reference in the same round; "
          "Reach/this: Reach's steps per CPU-second over this row's (the 1.5x target)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`train --seeds 0,1,2`: one training run per seed, each a job of the sweep executor.

Each run goes to OUT/seed_<S>/ (a policy bundle, checkpoints/, tb/ as `train` writes). Runs
are bitwise repeatable per seed on one machine whatever the executor: each job pins torch to
one thread (training.train) and seeds its envs and PPO from the job's seed. Across machines,
or torch / CPU-instruction-set versions, the weights may differ in the last bits.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from physics_bridge.errors import InvalidArgument
from physics_bridge.outputs import sha256
from physics_bridge.parallel import Executor, run_jobs
from .bundle import ACTOR

TIME_FIELDS = ("wall_time_s",)  # the only fields of a run's result that record time


def parse_seeds(text: str) -> list[int]:
    """'0,1,2' -> [0, 1, 2]; whole numbers >= 0, none twice."""
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise InvalidArgument(f"--seeds must be comma-separated whole numbers, e.g. 0,1,2; "
                              f"got {text!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise InvalidArgument(f"--seeds must list distinct whole numbers >= 0, e.g. 0,1,2; "
                              f"got {text!r}")
    return seeds


def run_folder(out, seed: int) -> Path:
    return Path(out) / f"seed_{seed}"


def train_job(job: dict) -> dict:
    """One training run (on any worker); what it trained, where, and a digest of the weights."""
    from .train import PPOConfig, train

    cfg = dict(job["config"], net_arch=tuple(job["config"]["net_arch"]))
    r = train(job["env"], job["backend"], job["steps"], seed=job["seed"], out=job["out"],
              n_envs=job["n_envs"], config=PPOConfig(**cfg), vec=job["vec"],
              env_kwargs=job["env_kwargs"], progress_bar=False, command=job["command"],
              force=job["force"])
    return {"seed": job["seed"], "out": str(r.out), "steps": r.steps,
            "actor_sha256": sha256(Path(r.out) / ACTOR), "wall_time_s": round(r.wall_time_s, 1)}


def train_seeds(env: str, backend: str, steps: int, seeds, out, n_envs: int, config, vec: str,
                env_kwargs: dict, command: str | None = None, force: bool = False,
                executor: Executor | None = None, show_progress: bool = False) -> list[dict]:
    """Train one policy per seed into OUT/seed_<S>/, on `executor`; results in seed order."""
    from physics_bridge.progress import progress

    jobs = [{"env": env, "backend": backend, "steps": steps, "seed": s,
             "out": str(run_folder(out, s)), "n_envs": n_envs, "config": asdict(config),
             "vec": vec, "env_kwargs": env_kwargs, "command": command, "force": force}
            for s in seeds]
    with progress(len(jobs), "training seeds", show_progress) as tick:
        sweep = run_jobs(train_job, jobs, executor, tick=tick,
                         describe=lambda j: f"seed {j['seed']} -> {j['out']}")
    return sweep.results

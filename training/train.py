"""PPO training (stable-baselines3) on vector envs of one engine, with observation
normalisation saved beside the model, TensorBoard logs and checkpoints.

The same seed reproduces the run: envs are seeded `seed + i`, torch runs on one thread,
and PPO samples from its own seeded generators.
"""

from __future__ import annotations

import logging
import math
import platform
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from physics_bridge.errors import InvalidArgument
from physics_bridge.installation import installed_version
from physics_bridge.outputs import OutputFolder, sha256
from . import env_id, is_bridge_env, make_env, require_rl, robot_match
from .bundle import ACTOR, MANIFEST, NORM, ONNX, Manifest, PolicyFileError, net_arch_problem
from .convert import bundle_from_model

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters. One rollout (the samples of one update) is `rollout` env steps,
    `rollout // n_envs` per env, unless n_steps (per env) is given."""

    rollout: int = 1024
    n_steps: int | None = None
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 1e-3
    gamma: float = 0.95
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -1.0
    net_arch: tuple = (64, 64)
    clip_obs: float = 10.0
    norm_reward: bool = True

    def n_steps_per_env(self, n_envs: int) -> int:
        n = self.n_steps if self.n_steps is not None else self.rollout // n_envs
        if n < 2:
            raise InvalidArgument(f"a rollout of {self.rollout} steps gives {n} per env with "
                                  f"{n_envs} envs; PPO needs >= 2: use fewer envs")
        return n

    def __post_init__(self):
        if (self.n_steps is not None and self.n_steps < 2) or self.rollout < 2 \
                or self.batch_size < 2 or self.n_epochs < 1:
            raise InvalidArgument(f"PPO sizes must be >= 2 (epochs >= 1), got {self}")
        if not 0 < self.gamma <= 1 or not 0 < self.gae_lambda <= 1:
            raise InvalidArgument(f"gamma and gae_lambda must be in (0, 1], got {self}")
        # NaN passes no comparison, so each of these also refuses NaN
        if not 0 < self.learning_rate < math.inf:
            raise InvalidArgument(f"the learning rate (--lr) must be a finite number > 0, got "
                                  f"{self.learning_rate}")
        if not (0 < self.clip_range < math.inf and 0 <= self.ent_coef < math.inf
                and 0 <= self.vf_coef < math.inf and 0 < self.max_grad_norm < math.inf
                and math.isfinite(self.log_std_init) and 0 < self.clip_obs < math.inf):
            raise InvalidArgument(f"PPO coefficients must be finite and positive, got {self}")
        if net_arch_problem(self.net_arch):
            raise InvalidArgument(f"--ppo: {net_arch_problem(self.net_arch)}, e.g. [128, 128]")


# Per-task settings that differ from PPOConfig's defaults (tuned on this project's tasks).
TASK_CONFIGS: dict[str, dict] = {
    "physics_bridge/Reach-v0": {},
    "physics_bridge/ReachAvoid-v0": {"gamma": 0.97},
    "physics_bridge/Pick-v0": {"gamma": 0.98, "rollout": 2048, "learning_rate": 5e-4},
}

VECS = ("batched", "dummy", "subproc")
# 32 envs in one process: 1800-2000 steps per CPU-second on MuJoCo Reach against 1500-1700
# for 16 and 530-620 for 2 worker processes (bench/train_throughput.py)
DEFAULT_N_ENVS = 32


@dataclass(frozen=True)
class TrainResult:
    """Where the run saved its files and what it cost."""

    out: Path              # the policy bundle (training.bundle), checkpoints/ and tb/
    wall_time_s: float
    steps: int
    meta: dict = field(default_factory=dict)


def config_for(env: str, **overrides) -> PPOConfig:
    """The PPO config used for `env`, with `overrides` on top."""
    values = {**TASK_CONFIGS.get(env_id(env), {}), **overrides}
    return PPOConfig(**values)


def library_versions() -> dict:
    """Versions of the libraries a run depends on, for the record in its manifest."""
    out = {"python": platform.python_version()}
    # from the installed distributions' metadata, as --version reads them: pybullet has no
    # __version__ attribute, so asking the module recorded "?" for it
    for module in ("stable_baselines3", "torch", "gymnasium", "mujoco", "pybullet", "numpy"):
        version = installed_version(module.replace("_", "-"))
        if version is not None:
            out[module] = version
    return out


def train(env: str, backend: str, steps: int, seed: int = 0, out="runs/ppo",
          n_envs: int = DEFAULT_N_ENVS, config: PPOConfig | None = None, vec: str = "batched",
          checkpoints: int = 5,
          progress_bar: bool = True, env_kwargs: dict | None = None,
          command: str | None = None, force: bool = False) -> TrainResult:
    """Train PPO on `env` in `backend` for `steps` env steps and save the policy in `out`.

    Files written in `out`: the policy bundle (manifest.json, actor.pt, obs_norm.json; see
    `training.bundle`), checkpoints/ (SB3 zips with VecNormalize statistics every
    steps/checkpoints steps, for resuming: they unpickle code, load only your own) and tb/
    (TensorBoard). A folder that already holds a policy is refused unless `force`: it may hold
    hours of work; so is any other non-empty folder that is not an earlier train output. With
    `force`, the files of the replaced run (its checkpoints, its policy.onnx) are removed, and
    nothing else.
    """
    require_rl()
    if steps < 1 or n_envs < 1:
        raise InvalidArgument(f"--steps and --n-envs must be >= 1, got {steps}, {n_envs}")
    if vec not in VECS:
        raise InvalidArgument(f"vec must be one of {', '.join(VECS)}, got {vec!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= 2**32 - 1 - n_envs:
        raise InvalidArgument(f"--seed must be a whole number in 0..{2**32 - 1 - n_envs} (the "
                              f"{n_envs} envs take seed..seed+{n_envs - 1}), got {seed!r}")
    out, folder, replaced = policy_output(out, "train", force)
    cfg = config or config_for(env)  # torch threads and seeds: set in build_ppo
    full = env_id(env)
    kwargs = dict(env_kwargs or {})
    probe = make_env(full, backend, **kwargs)  # fail fast, with our error, on a bad env/backend
    env_info = robot_match.env_record(full, probe)
    probe.close()
    folder.prepare()
    try:
        result = _run_ppo(out, full, backend, kwargs, steps, seed, n_envs, cfg, vec,
                          checkpoints, progress_bar, command, env_info)
    except BaseException:
        # what an interrupted run wrote (checkpoints) is kept and recorded as this command's,
        # so that the next run may refresh it; a folder left empty is removed
        if folder.new_files():
            folder.commit(direct=folder.new_files(), prune=False)
        else:
            folder.discard()
        raise
    commit_policy(out, folder, replaced)
    return result


def policy_output(out, command: str, force: bool) -> tuple[Path, OutputFolder, dict[str, str]]:
    """The --out folder of a command that writes a policy bundle (train, imitate): a folder
    holding a policy is refused unless `force`, and so is any other non-empty folder that is not
    an earlier output of the command; also the replaced bundle's files, for commit_policy."""
    out = Path(out)
    if (out / MANIFEST).exists() and not force:
        raise PolicyFileError(out, "already holds a trained policy",
                              hint="Choose another --out folder, or pass --force to replace it")
    # --force replaces a policy on purpose; in a folder without one it only writes beside the
    # user's files, so a file already named like the bundle's is refused
    writes = () if (out / MANIFEST).exists() else (MANIFEST, ACTOR, NORM, ONNX)
    folder = OutputFolder(out, command, force=force, what="--out", writes=writes)
    return out, folder, bundle_files(out) if force else {}


def commit_policy(out: Path, folder: OutputFolder, replaced: dict[str, str]) -> None:
    """Record the new bundle as the command's output; the replaced policy's policy.onnx belongs
    to that policy, not to this one, so it goes."""
    stale = out / ONNX
    if ONNX in replaced and stale.is_file() and sha256(stale) == replaced[ONNX]:
        stale.unlink()
    bundle = [name for name in (MANIFEST, ACTOR, NORM) if (out / name).is_file()]
    folder.commit(direct=sorted(set(folder.new_files()) | set(bundle)))


def bundle_files(out: Path) -> dict[str, str]:
    """name -> sha256 of the files of the policy bundle in `out` (empty when there is none or
    its manifest is unreadable): what a forced run replaces."""
    try:
        return dict(Manifest.read(out).files)
    except PolicyFileError:
        return {}


def _run_ppo(out: Path, full: str, backend: str, kwargs: dict, steps: int, seed: int,
             n_envs: int, cfg: PPOConfig, vec: str, checkpoints: int, progress_bar: bool,
             command: str | None, env_info: dict) -> TrainResult:
    """The training run itself; writes the bundle, checkpoints/ and tb/ into `out`."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    model, venv = build_ppo(full, backend, n_envs, cfg, seed, vec, kwargs, str(out / "tb"))
    n_steps = model.n_steps
    callbacks = []
    if checkpoints > 0:
        every = max(steps // checkpoints // n_envs, 1)
        callbacks.append(CheckpointCallback(every, str(out / "checkpoints"), name_prefix="ppo",
                                            save_vecnormalize=True))
    log.info("training %s in %s for %d steps (seed %d, %d envs)", full, backend, steps, seed,
             n_envs)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=steps, callback=callbacks, progress_bar=progress_bar,
                    tb_log_name=f"{full.split('/')[-1]}_{backend}_s{seed}")
    finally:
        wall = time.perf_counter() - t0
        try:
            divergences = int(sum(venv.get_attr("divergences")))
        except (AttributeError, EOFError, BrokenPipeError):
            divergences = None
        venv.close()
    meta = {
        "env": full, "backend": backend, "steps": int(model.num_timesteps), "requested_steps": steps,
        "seed": seed, "n_envs": n_envs, "n_steps_per_env": n_steps, "vec": vec, "wall_time_s": round(wall, 1),
        "episodes_cut_by_divergence": divergences,
        "env_kwargs": kwargs, "ppo": asdict(cfg),
        "training_reset_seeds": f"{seed}..{seed + n_envs - 1} (first reset of each env; later "
                                "resets continue those generators)",
        "command": command or "training.train.train(...)",
        "versions": library_versions(), "cpu": platform.processor() or platform.machine(),
    }
    bundle_from_model(model, venv, out, env_info, meta)
    return TrainResult(out, wall, int(model.num_timesteps), meta)


def build_ppo(full: str, backend: str, n_envs: int, cfg: PPOConfig, seed: int,
              vec: str = "batched", env_kwargs: dict | None = None, tensorboard: str | None = None):
    """The vector env (under VecNormalize) and the PPO model that `train` runs; also what
    bench/train_throughput.py times."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    # one thread: a 64x64 MLP on 256-sample batches updates twice as slowly on two (the
    # threads' overhead exceeds the work), and intra-op threads can reorder float sums
    torch.set_num_threads(1)
    set_random_seed(seed)
    kwargs = dict(env_kwargs or {})
    n_steps = cfg.n_steps_per_env(n_envs)
    if vec == "batched" and is_bridge_env(full):
        from .vec import BridgeVecEnv

        venv = BridgeVecEnv(full, backend, n_envs, kwargs)
        venv.seed(seed)
    else:
        venv = make_vec_env(_EnvFactory(full, backend, kwargs), n_envs=n_envs, seed=seed,
                            vec_env_cls=SubprocVecEnv if vec == "subproc" else DummyVecEnv)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=cfg.norm_reward, clip_obs=cfg.clip_obs,
                        gamma=cfg.gamma)
    model = PPO(
        "MlpPolicy", venv, seed=seed, device="cpu", verbose=0, tensorboard_log=tensorboard,
        n_steps=n_steps, batch_size=cfg.batch_size, n_epochs=cfg.n_epochs,
        learning_rate=cfg.learning_rate, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        policy_kwargs={"net_arch": list(cfg.net_arch), "log_std_init": cfg.log_std_init},
    )
    return model, venv


class _EnvFactory:
    """Picklable env constructor, so that SubprocVecEnv can ship it to worker processes."""

    def __init__(self, name: str, backend: str, kwargs: dict):
        self.name, self.backend, self.kwargs = name, backend, kwargs

    def __call__(self):
        return make_env(self.name, self.backend, **self.kwargs)


def command_line() -> str:
    """The command that started this process, for the record in the manifest."""
    argv = list(sys.argv)
    if argv and Path(argv[0]).as_posix().endswith("commands/cli.py"):
        argv[0:1] = ["-m", "commands.cli"]  # how `python -m` shows up in sys.argv
    elif argv and Path(argv[0]).name == "physics-bridge":
        return " ".join(shlex.quote(a) for a in ["physics-bridge", *argv[1:]])
    return " ".join(shlex.quote(a) for a in ["python", *argv])

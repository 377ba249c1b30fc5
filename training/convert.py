"""Bundles from stable-baselines3 objects: after training, and once for an older SB3 run.

`bundle_from_model` takes a live PPO model (and its VecNormalize); `convert_policy` reads an SB3
run folder (policy.zip + vecnormalize.pkl), which unpickles code: it is for folders you trust,
run once, after which only the bundle is loaded.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from physics_bridge.errors import InvalidArgument

from .bundle import ACTOR, MANIFEST, NORM, Manifest, ObsNormalizer, PolicyFileError, write_bundle

__all__ = ["bundle_from_model", "convert_policy", "actor_state"]


def actor_state(sb3_policy) -> dict:
    """The deterministic actor's tensors of an SB3 ActorCriticPolicy: the policy branch of its
    MLP extractor and its action head (the value branch and log std are not needed to act)."""
    state = sb3_policy.state_dict()
    out = {k[len("mlp_extractor."):]: v for k, v in state.items()
           if k.startswith("mlp_extractor.policy_net.")}
    out.update({k: v for k, v in state.items() if k.startswith("action_net.")})
    return out


def _activation(sb3_policy) -> str:
    import torch

    fn = getattr(sb3_policy, "activation_fn", torch.nn.Tanh)
    names = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
    if fn not in names:
        raise InvalidArgument(f"activation {fn.__name__} is not supported in bundles; use "
                              "Tanh or ReLU")
    return names[fn]


def _net_arch(sb3_policy) -> tuple:
    return tuple(m.out_features for m in sb3_policy.mlp_extractor.policy_net
                 if hasattr(m, "out_features"))


def _normalizer(vecnormalize) -> ObsNormalizer | None:
    if vecnormalize is None or not getattr(vecnormalize, "norm_obs", False):
        return None
    rms = vecnormalize.obs_rms
    return ObsNormalizer(np.asarray(rms.mean, dtype=np.float64),
                         np.asarray(rms.var, dtype=np.float64), float(vecnormalize.clip_obs),
                         float(vecnormalize.epsilon))


def bundle_from_model(model, vecnormalize, folder, env_info: dict, provenance: dict) -> Path:
    """Write the bundle of a trained PPO model. env_info: env id, robot, control."""
    policy = model.policy
    space = model.action_space
    manifest = Manifest(
        env=env_info["env"], robot=env_info.get("robot"), control=env_info.get("control"),
        obs_size=int(np.prod(model.observation_space.shape)),
        action_size=int(np.prod(space.shape)),
        action_low=tuple(float(v) for v in np.ravel(space.low)),
        action_high=tuple(float(v) for v in np.ravel(space.high)),
        net_arch=_net_arch(policy), activation=_activation(policy), normalized=False,
        files={}, provenance=provenance, robot_kinematics=env_info.get("robot_kinematics"))
    return write_bundle(Path(folder), actor_state(policy), manifest, _normalizer(vecnormalize))


def _env_record(meta: dict, model, env: str | None, robot: str | None, zip_path: Path) -> dict:
    """The env the bundle is for (`--env`/`--robot`, else train.json's), built once: its record
    as train writes it (robot name and kinematics), and its sizes checked against the model's.
    Without them a bundle recorded env "unknown" and robot "panda" whatever the policy was, and
    no command would run it."""
    from envs.registration import env_id

    from . import make_env, robot_match

    name = env or meta.get("env")
    if not name:
        raise InvalidArgument(f"{zip_path.parent}: the SB3 run records no env; name the one it "
                              "was trained on with --env (e.g. --env Reach), and its robot with "
                              "--robot if it is not the Panda")
    kwargs = dict(meta.get("env_kwargs", {}))
    if robot is not None:
        kwargs["robot"] = robot
    full = env_id(name)
    probe = make_env(full, "mujoco", **kwargs)
    try:
        record = robot_match.env_record(full, probe)
        sizes = (int(np.prod(probe.observation_space.shape)),
                 int(np.prod(probe.action_space.shape)))
    finally:
        probe.close()
    theirs = (int(np.prod(model.observation_space.shape)), int(np.prod(model.action_space.shape)))
    if sizes != theirs:
        raise PolicyFileError(zip_path, f"takes {theirs[0]} observations and gives {theirs[1]} "
                              f"actions, where {full} on robot {record['robot']} has {sizes[0]} "
                              f"and {sizes[1]}", hint="Name the env and robot it was trained on "
                              "(--env, --robot)")
    return record


def convert_policy(src, out=None, env: str | None = None, robot: str | None = None) -> Path:
    """Convert an SB3 run folder (policy.zip, vecnormalize.pkl, train.json) into a bundle in
    `out` (default: `src` itself), for `env` on `robot` (default: train.json's env and robot).
    This UNPICKLES the zip and the pkl: trust the source."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    src = Path(src)
    zip_path = src / "policy.zip" if src.is_dir() else src
    if not zip_path.is_file():
        raise PolicyFileError(zip_path, "no SB3 policy.zip to convert",
                              hint="Pass the folder of an SB3 run")
    folder = Path(out) if out else zip_path.parent
    if (folder / MANIFEST).exists():
        raise PolicyFileError(folder, "already holds a policy bundle",
                              hint="Choose another --out folder")
    taken = [name for name in (ACTOR, NORM) if (folder / name).exists()]
    if taken:  # someone else's files of the same names: never written over
        raise PolicyFileError(folder, f"already holds {', '.join(taken)}, which the bundle "
                              "would replace", hint="Choose another --out folder")
    model = PPO.load(str(zip_path), device="cpu")
    norm_path = zip_path.parent / "vecnormalize.pkl"
    vecnormalize = None
    if norm_path.is_file():
        import pickle

        with open(norm_path, "rb") as fh:
            vecnormalize = pickle.load(fh)
        if not isinstance(vecnormalize, VecNormalize):
            raise PolicyFileError(norm_path, f"holds a {type(vecnormalize).__name__}, not "
                                  "SB3's VecNormalize", hint="Convert a folder written by SB3")
    meta_path = zip_path.parent / "train.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    info = _env_record(meta, model, env, robot, zip_path)
    provenance = {**meta, "converted_from": zip_path.name}
    return bundle_from_model(model, vecnormalize, folder, info, provenance)

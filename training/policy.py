"""A trained policy behind one `act(obs)` call, from an SB3 zip (plus its observation
statistics) or from an exported .onnx file.

A policy directory written by `physics-bridge train` holds `policy.zip`, `vecnormalize.pkl`
(SB3's VecNormalize statistics) and `train.json` (how it was made). POLICY arguments accept
that directory, the zip inside it, or an .onnx file.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physics_bridge.errors import InvalidArgument

POLICY_FILE = "policy.zip"
NORM_FILE = "vecnormalize.pkl"
META_FILE = "train.json"


@dataclass(frozen=True)
class ObsNormalizer:
    """VecNormalize's observation transform: clip((obs - mean) / sqrt(var + eps), ±clip)."""

    mean: np.ndarray
    var: np.ndarray
    clip: float
    epsilon: float

    def __post_init__(self):
        if self.mean.shape != self.var.shape:
            raise InvalidArgument(f"mean {self.mean.shape} and var {self.var.shape} differ")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        z = (obs - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(z, -self.clip, self.clip).astype(np.float32)

    @classmethod
    def load(cls, path: Path) -> ObsNormalizer | None:
        """Read the statistics from a VecNormalize pickle; None when it did not normalise obs."""
        with open(path, "rb") as f:
            vn = pickle.load(f)
        if not getattr(vn, "norm_obs", False):
            return None
        rms = vn.obs_rms
        return cls(np.asarray(rms.mean, dtype=np.float64), np.asarray(rms.var, dtype=np.float64),
                   float(vn.clip_obs), float(vn.epsilon))


def resolve(path) -> tuple[Path, Path | None]:
    """(policy file, VecNormalize file or None) for a directory, a zip or an .onnx path."""
    p = Path(path)
    if p.is_dir():
        p = p / POLICY_FILE
    if not p.exists():
        raise InvalidArgument(
            f"policy {path} not found; expected a directory from `physics-bridge train`, "
            f"an SB3 .zip or an .onnx file")
    if p.suffix == ".onnx":
        return p, None
    if p.suffix != ".zip":
        raise InvalidArgument(f"policy {p} must be an SB3 .zip or an .onnx file")
    # beside a zip: <stem>_vecnormalize.pkl, SB3 checkpoints' <prefix>_vecnormalize_<n>_steps.pkl,
    # or the run's vecnormalize.pkl
    checkpoint = p.stem.replace("_", "_vecnormalize_", 1) + ".pkl"
    for candidate in (p.with_name(p.stem + "_" + NORM_FILE), p.with_name(checkpoint),
                      p.with_name(NORM_FILE)):
        if candidate.exists():
            return p, candidate
    return p, None


def metadata(path) -> dict:
    """train.json next to the policy (how it was made), or {} when there is none."""
    p = Path(path)
    folder = p if p.is_dir() else p.parent
    meta = folder / META_FILE
    return json.loads(meta.read_text()) if meta.exists() else {}


class Policy:
    """Deterministic action for an observation: the mean of the policy's Gaussian, clipped
    to [low, high] of the action space, exactly as SB3's `predict(deterministic=True)`."""

    kind = ""

    def __init__(self, path: Path, low: np.ndarray, high: np.ndarray, obs_dim: int):
        self.path, self.low, self.high, self.obs_dim = path, low, high, obs_dim

    def act(self, obs) -> np.ndarray:
        """Action for one observation (shape (obs_dim,)) or a batch (shape (n, obs_dim))."""
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        x = x.reshape(-1, self.obs_dim) if single else x
        if x.shape[-1] != self.obs_dim:
            raise InvalidArgument(
                f"{self.path.name} expects observations of size {self.obs_dim}, got {x.shape}")
        a = np.clip(self.mean_action(x), self.low, self.high)
        return a[0] if single else a

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """Unclipped policy mean for a batch of raw (unnormalised) observations."""
        raise NotImplementedError


class SB3Policy(Policy):
    """A stable-baselines3 PPO zip plus its VecNormalize statistics."""

    kind = "sb3"

    def __init__(self, path: Path, norm_path: Path | None):
        from . import require_rl

        require_rl()
        import torch
        from stable_baselines3 import PPO

        self.model = PPO.load(str(path), device="cpu")
        self.normalizer = ObsNormalizer.load(norm_path) if norm_path else None
        self._torch = torch
        space = self.model.action_space
        super().__init__(path, space.low, space.high, int(np.prod(self.model.observation_space.shape)))

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return self.normalizer(obs) if self.normalizer else obs.astype(np.float32)

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        torch = self._torch
        with torch.no_grad():
            t = torch.as_tensor(self.normalize(obs), dtype=torch.float32)
            dist = self.model.policy.get_distribution(t)
            return dist.distribution.mean.numpy().astype(np.float64)


class OnnxPolicy(Policy):
    """An .onnx file written by `physics-bridge export` (observation normalisation inside)."""

    kind = "onnx"

    def __init__(self, path: Path):
        try:
            import onnxruntime as ort
        except ModuleNotFoundError:
            from physics_bridge.errors import BackendNotAvailable
            from . import RL_EXTRA_HINT
            raise BackendNotAvailable(f"onnxruntime not installed; {RL_EXTRA_HINT}") from None
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        low = np.array(json.loads(meta["action_low"]))
        high = np.array(json.loads(meta["action_high"]))
        self.input_name = self.session.get_inputs()[0].name
        super().__init__(path, low, high, int(self.session.get_inputs()[0].shape[1]))

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        (out,) = self.session.run(None, {self.input_name: obs.astype(np.float32)})
        return out.astype(np.float64)


def load_policy(path) -> Policy:
    """Load a policy directory, SB3 zip or .onnx file behind `act(obs)`."""
    p, norm = resolve(path)
    if p.suffix == ".onnx":
        return OnnxPolicy(p)
    return SB3Policy(p, norm)

"""ONNX export of a trained policy: observation normalisation plus the deterministic action
(the mean of the policy's Gaussian) in one graph, checked against torch.

The graph has one input `obs` (batch, obs_dim) float32 with raw observations and one output
`action` (batch, act_dim), the unclipped mean. Its metadata holds the action bounds, which
`policy.OnnxPolicy.act` clips to, as SB3's `predict` does.
"""

from __future__ import annotations

import json
import logging
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physics_bridge.errors import InvalidArgument
from . import require_rl

log = logging.getLogger(__name__)

PARITY_TOLERANCE = 1e-5
OPSET = 17


@dataclass(frozen=True)
class ExportResult:
    """Where the model went, its parity with torch, and onnxruntime's cost per step."""

    path: Path
    max_abs_diff: float
    n_checked: int
    inference_us_per_step: float
    size_bytes: int

    @property
    def parity_ok(self) -> bool:
        return self.max_abs_diff <= PARITY_TOLERANCE


def _module(policy):
    """torch Module: raw obs -> normalised obs -> policy mean, in float32."""
    import torch

    class DeterministicActor(torch.nn.Module):
        def __init__(self, sb3_policy, normalizer):
            super().__init__()
            self.features = sb3_policy.features_extractor
            self.mlp = sb3_policy.mlp_extractor
            self.action_net = sb3_policy.action_net
            if normalizer is None:
                n = sb3_policy.observation_space.shape[0]
                mean, scale, clip = np.zeros(n), np.ones(n), np.inf
            else:
                mean = normalizer.mean
                scale = 1.0 / np.sqrt(normalizer.var + normalizer.epsilon)
                clip = normalizer.clip
            self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
            self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))
            self.clip = float(min(clip, 3.0e38))

        def forward(self, obs):
            x = torch.clamp((obs - self.mean) * self.scale, -self.clip, self.clip)
            latent_pi = self.mlp.forward_actor(self.features(x))
            return self.action_net(latent_pi)

    return DeterministicActor(policy.model.policy, policy.normalizer).eval()


def sample_observations(policy, n: int, seed: int = 0) -> np.ndarray:
    """n observations spread like the training data: mean +- 3 std of the saved statistics
    (uniform in [-1, 1] when the policy has none)."""
    rng = np.random.default_rng(seed)
    dim = policy.obs_dim
    if policy.normalizer is None:
        return rng.uniform(-1, 1, size=(n, dim)).astype(np.float32)
    std = np.sqrt(policy.normalizer.var)
    return (policy.normalizer.mean + std * rng.uniform(-3, 3, size=(n, dim))).astype(np.float32)


def export(policy_path, onnx_path, n_check: int = 1000, seed: int = 0,
           timing_steps: int = 2000) -> ExportResult:
    """Write `onnx_path` from an SB3 policy and check it on n_check observations.

    Parity is max |onnx - torch| over the actions of n_check observations; raises
    InvalidArgument if the source is already ONNX.
    """
    require_rl()
    import onnx
    import onnxruntime as ort
    import torch

    from .policy import SB3Policy, resolve

    src, norm = resolve(policy_path)
    if src.suffix == ".onnx":
        raise InvalidArgument(f"{src} is already ONNX; export takes an SB3 policy")
    policy = SB3Policy(src, norm)
    module = _module(policy)
    out = Path(onnx_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, policy.obs_dim, dtype=torch.float32)
    # The TorchScript exporter needs no onnxscript and handles an MLP exactly; torch marks it
    # deprecated, which is noise for the user of this command.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", FutureWarning)
        torch.onnx.export(module, (dummy,), str(out), input_names=["obs"],
                          output_names=["action"],
                          dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
                          opset_version=OPSET, dynamo=False)
    model = onnx.load(str(out))
    for key, value in (("action_low", json.dumps(policy.low.tolist())),
                       ("action_high", json.dumps(policy.high.tolist())),
                       ("source", src.name),
                       ("output", "policy mean (deterministic action) before clipping")):
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    onnx.save(model, str(out))

    obs = sample_observations(policy, n_check, seed)
    torch_actions = policy.mean_action(obs)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    session = ort.InferenceSession(str(out), opts, providers=["CPUExecutionProvider"])
    (onnx_actions,) = session.run(None, {"obs": obs})
    # also one at a time, the way a controller calls it
    single = np.concatenate([session.run(None, {"obs": obs[i:i + 1]})[0]
                             for i in range(min(n_check, 200))])
    diff = max(float(np.abs(onnx_actions - torch_actions).max()),
               float(np.abs(single - torch_actions[:len(single)]).max()))
    one = obs[:1]
    for _ in range(100):
        session.run(None, {"obs": one})
    t0 = time.perf_counter()
    for _ in range(timing_steps):
        session.run(None, {"obs": one})
    per_step = (time.perf_counter() - t0) / timing_steps
    return ExportResult(out, diff, n_check, per_step * 1e6, out.stat().st_size)

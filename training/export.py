"""ONNX export of a policy bundle: observation normalisation plus the deterministic action (the
mean of the policy's Gaussian) in one graph, checked against torch.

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

from physics_bridge.errors import InvalidArgument, OutputError
from physics_bridge.outputs import output_file, register, replacing, same_file

from . import require_rl
from .bundle import MANIFEST, ONNX, add_file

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


def sample_observations(policy, n: int, seed: int = 0) -> np.ndarray:
    """n observations spread like the training data: mean +- 3 std of the saved statistics
    (uniform in [-1, 1] when the policy has none)."""
    rng = np.random.default_rng(seed)
    dim = policy.obs_dim
    if policy.normalizer is None:
        return rng.uniform(-1, 1, size=(n, dim)).astype(np.float32)
    std = np.sqrt(policy.normalizer.var)
    return (policy.normalizer.mean + std * rng.uniform(-3, 3, size=(n, dim))).astype(np.float32)


def export(policy_path, onnx_path=None, n_check: int = 1000, seed: int = 0,
           timing_steps: int = 2000) -> ExportResult:
    """Write ONNX from a policy bundle (default: policy.onnx inside it) and check it on n_check
    observations: parity is max |onnx - torch| over their actions."""
    require_rl()
    import onnx
    import onnxruntime as ort
    import torch

    from .policy import TorchPolicy, resolve

    if isinstance(n_check, bool) or not isinstance(n_check, (int, np.integer)) or n_check < 1:
        raise InvalidArgument(f"--n-check must be a whole number >= 1 of observations, got "
                              f"{n_check!r}")
    src = resolve(policy_path)
    if src.suffix == ".onnx":
        raise InvalidArgument(f"{src} is already ONNX; export takes a policy bundle")
    out = Path(onnx_path) if onnx_path else src / ONNX
    if out.suffix != ".onnx":
        raise InvalidArgument(f"{out}: the output must end in .onnx")
    into_bundle = same_file(out.parent, src) and out.name == ONNX
    inputs = [p for p in src.iterdir() if p.is_file() and not (into_bundle and p.name == ONNX)]
    out = output_file(out, inputs, "--onnx")
    if not into_bundle and (out.parent / MANIFEST).is_file():
        raise OutputError(f"--onnx {out} is inside another policy bundle ({out.parent}); its "
                          "manifest would no longer match it. Choose a folder outside bundles")
    policy = TorchPolicy(src)
    with replacing(out) as tmp:
        module = policy.module
        dummy = torch.zeros(1, policy.obs_dim, dtype=torch.float32)
        # The TorchScript exporter needs no onnxscript and handles an MLP exactly; torch marks
        # it deprecated, which is noise for the user of this command.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", FutureWarning)
            torch.onnx.export(module, (dummy,), str(tmp), input_names=["obs"],
                              output_names=["action"],
                              dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
                              opset_version=OPSET, dynamo=False)
        model = onnx.load(str(tmp))
        kinematics = getattr(policy.manifest, "robot_kinematics", None)
        for key, value in (("action_low", json.dumps(policy.low.tolist())),
                           ("action_high", json.dumps(policy.high.tolist())),
                           ("source", src.name),
                           ("output", "policy mean (deterministic action) before clipping"),
                           # the arm it was trained on, so that the file alone, away from its
                           # bundle, still refuses another arm of the same sizes
                           *((("robot_kinematics", json.dumps(kinematics)),) if kinematics
                             else ())):
            entry = model.metadata_props.add()
            entry.key, entry.value = key, value
        onnx.checker.check_model(model)
        onnx.save(model, str(tmp))

        obs = sample_observations(policy, int(n_check), seed)
        torch_actions = policy.mean_action(obs)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        session = ort.InferenceSession(str(tmp), opts, providers=["CPUExecutionProvider"])
        (onnx_actions,) = session.run(None, {"obs": obs})
        # also one at a time, the way a controller calls it
        single = np.concatenate([session.run(None, {"obs": obs[i:i + 1]})[0]
                                 for i in range(min(len(obs), 200))])
        diff = max(float(np.abs(onnx_actions - torch_actions).max()),
                   float(np.abs(single - torch_actions[:len(single)]).max()))
        one = obs[:1]
        for _ in range(100):
            session.run(None, {"obs": one})
        t0 = time.perf_counter()
        for _ in range(timing_steps):
            session.run(None, {"obs": one})
        per_step = (time.perf_counter() - t0) / timing_steps
    if into_bundle:
        add_file(src, ONNX)  # the bundle's manifest records the ONNX file's sha256
        register(src, "train", ONNX)  # and a train output folder counts it as its own
    return ExportResult(out, diff, int(n_check), per_step * 1e6, out.stat().st_size)


def check_onnx(policy_path, n_check: int = 1000, seed: int = 0,
               timing_steps: int = 2000) -> dict | None:
    """Parity and cost of a bundle's own policy.onnx against its torch actor, without writing
    anything: {"max_abs_diff", "n_checked", "us_per_step", "parity_ok"}, or None when the
    bundle has no ONNX file (or torch or onnxruntime is missing)."""
    try:
        import onnxruntime as ort  # noqa: F401
        import torch  # noqa: F401
    except ModuleNotFoundError:
        return None
    from .bundle import verify_files
    from .policy import OnnxPolicy, TorchPolicy, resolve

    src = resolve(policy_path)
    if src.suffix == ".onnx" or not (src / ONNX).is_file():
        return None
    torch_policy = TorchPolicy(src)
    verify_files(src, torch_policy.manifest, [ONNX])
    onnx_policy = OnnxPolicy(src / ONNX, torch_policy.manifest)
    obs = sample_observations(torch_policy, int(n_check), seed)
    diff = float(np.abs(onnx_policy.mean_action(obs) - torch_policy.mean_action(obs)).max())
    one = obs[:1]
    for _ in range(100):
        onnx_policy.mean_action(one)
    t0 = time.perf_counter()
    for _ in range(timing_steps):
        onnx_policy.mean_action(one)
    per_step = (time.perf_counter() - t0) / timing_steps
    return {"max_abs_diff": diff, "n_checked": int(n_check), "us_per_step": per_step * 1e6,
            "parity_ok": diff <= PARITY_TOLERANCE}

"""A trained policy behind one `act(obs)` call, loaded from a bundle or an ONNX file.

POLICY arguments accept a bundle folder (see `training.bundle`), the name of a bundled policy
(`reach_pybullet`), or an `.onnx` file written by `physics-bridge export`. Nothing loaded here
can execute code: weights are read with `torch.load(weights_only=True)`, statistics from JSON,
ONNX by onnxruntime. SB3 `.zip` and `.pkl` files are refused with the conversion command.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from physics_bridge.errors import BackendNotAvailable, InvalidArgument, describe

from . import robot_match
from .bundle import (ACTOR, MANIFEST, ONNX, Manifest, ObsNormalizer, PolicyFileError,
                     bundled_policy, read_normalizer, verify_files)

log = logging.getLogger(__name__)

__all__ = ["Policy", "TorchPolicy", "OnnxPolicy", "load_policy", "resolve", "actor_module"]


def resolve(path) -> Path:
    """The bundle folder or .onnx file that `path` (or a bundled name) stands for."""
    p = Path(path)
    if not p.exists() and "/" not in str(path) and not p.suffix:
        return bundled_policy(str(path))
    if p.is_dir():
        return p
    if not p.exists():
        raise PolicyFileError(p, "not found", hint="Pass a folder from `physics-bridge train`, "
                              "a bundled policy name, or an .onnx file from `export`")
    if p.suffix == ".onnx":
        return p
    if p.name == MANIFEST:
        return p.parent
    if p.suffix in (".zip", ".pkl"):
        raise PolicyFileError(p, f"{p.suffix} files from stable-baselines3 unpickle arbitrary "
                              "code when loaded, so they are not read",
                              hint="If you trust it, convert its folder once with "
                              "`physics-bridge convert-policy DIR`")
    raise PolicyFileError(p, "not a policy", hint="Pass a policy folder or an .onnx file")


class Policy:
    """Deterministic action for an observation: the mean of the policy's Gaussian, clipped
    to the action bounds, as SB3's `predict(deterministic=True)` gives it."""

    kind = ""

    def __init__(self, path: Path, manifest: Manifest | None, low: np.ndarray,
                 high: np.ndarray, obs_dim: int):
        self.path, self.manifest = path, manifest
        self.low, self.high, self.obs_dim = low, high, obs_dim

    def check_env(self, env, robot_arg: str = "--robot") -> None:
        """Raise PolicyFileError when `env` is not the env this policy was trained for;
        robot_arg is how the command the user ran names its robot."""
        if self.manifest is not None:
            self.manifest.check_env(env, self.path, robot_arg=robot_arg)
        else:
            obs = int(np.prod(env.observation_space.shape))
            act = int(np.prod(env.action_space.shape))
            if obs != self.obs_dim or act != self.low.size:
                raise PolicyFileError(self.path, f"does not fit the env: observation size "
                                      f"{obs} (policy: {self.obs_dim}); action size {act} "
                                      f"(policy: {self.low.size})",
                                      hint="Use the env it was trained on")
            kinematics = getattr(self, "kinematics", None)  # an exported file's own record
            if kinematics is not None and getattr(env.unwrapped, "engine", None) is not None:
                differences = robot_match.differences(kinematics, env)
                if differences:
                    raise PolicyFileError(self.path, "does not fit the env: " + "; ".join(
                        differences), hint=f"Run it on the robot ({robot_arg}) it was "
                        "trained for")

    def warn_of_another_task(self, env) -> None:
        """Log a warning, before the episodes, when `env` fits the policy but starts from
        another home pose or draws its goals from another region than it was trained on."""
        kinematics = getattr(self, "kinematics", None)
        differences = (self.manifest.task_differences(env) if self.manifest is not None
                       else robot_match.task_differences(kinematics, env)
                       if kinematics is not None else [])
        if differences:
            log.warning("%s: %s; the policy was trained on its own, so success here measures "
                        "another task", self.path, "; ".join(differences))

    def act(self, obs) -> np.ndarray:
        """Action for one observation (shape (obs_dim,)) or a batch (shape (n, obs_dim))."""
        try:
            x = np.asarray(obs, dtype=np.float32)
        except (TypeError, ValueError):
            raise InvalidArgument(f"{self.path.name}: observation is not numeric") from None
        single = x.ndim == 1
        if x.shape[-1:] != (self.obs_dim,) or x.ndim > 2:
            raise InvalidArgument(
                f"{self.path.name} expects observations of size {self.obs_dim}, got {x.shape}")
        if not np.isfinite(x).all():
            raise InvalidArgument(f"{self.path.name}: observation contains NaN or inf")
        a = np.clip(self.mean_action(x.reshape(-1, self.obs_dim)), self.low, self.high)
        return a[0] if single else a

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """Unclipped policy mean for a batch of raw (unnormalised) observations."""
        raise NotImplementedError


def actor_module(net_arch, obs_dim: int, act_dim: int, activation: str,
                 normalizer: ObsNormalizer | None):
    """The torch module raw obs -> normalised obs -> MLP -> action mean, in float32. Its
    state_dict keys are those of SB3's `mlp_extractor.policy_net` and `action_net`."""
    import torch

    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[activation]

    class Actor(torch.nn.Module):
        def __init__(self):
            super().__init__()
            layers, width = [], obs_dim
            for n in net_arch:
                layers += [torch.nn.Linear(width, n), act()]
                width = n
            self.policy_net = torch.nn.Sequential(*layers)
            self.action_net = torch.nn.Linear(width, act_dim)
            if normalizer is None:
                mean, scale, clip = np.zeros(obs_dim), np.ones(obs_dim), 3.0e38
            else:
                mean = normalizer.mean
                scale = 1.0 / np.sqrt(normalizer.var + normalizer.epsilon)
                clip = float(min(normalizer.clip, 3.0e38))
            self.register_buffer("obs_mean", torch.as_tensor(mean, dtype=torch.float32),
                                 persistent=False)
            self.register_buffer("obs_scale", torch.as_tensor(scale, dtype=torch.float32),
                                 persistent=False)
            self.clip = clip

        def forward(self, obs):
            x = torch.clamp((obs - self.obs_mean) * self.obs_scale, -self.clip, self.clip)
            return self.action_net(self.policy_net(x))

    return Actor()


class TorchPolicy(Policy):
    """A bundle's actor weights in torch."""

    kind = "torch"

    def __init__(self, folder: Path):
        try:
            import torch
        except ModuleNotFoundError:
            from . import RL_EXTRA_HINT
            raise BackendNotAvailable(f"torch not installed; {RL_EXTRA_HINT}") from None
        manifest = Manifest.read(folder)
        verify_files(folder, manifest, [ACTOR])
        self.normalizer = read_normalizer(folder, manifest)
        try:
            state = torch.load(folder / ACTOR, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many types on a damaged or hostile file
            raise PolicyFileError(folder / ACTOR, f"not a plain tensor state_dict "
                                  f"({describe(exc)})", hint="Re-export the policy") from None
        # The MLP alone acts here, after the normalisation in float64 (as VecNormalize does it,
        # so actions match SB3's bit for bit); `module` holds both, in float32, for export.
        self.mlp = actor_module(manifest.net_arch, manifest.obs_size, manifest.action_size,
                                manifest.activation, None)
        self.module = actor_module(manifest.net_arch, manifest.obs_size, manifest.action_size,
                                   manifest.activation, self.normalizer)
        try:
            for module in (self.mlp, self.module):
                module.load_state_dict(state)
                module.eval()
        except (RuntimeError, TypeError, AttributeError, ValueError) as exc:
            raise PolicyFileError(folder / ACTOR, f"weights do not fit the manifest's network "
                                  f"({describe(exc)})", hint="Re-export the policy") from None
        if not all(bool(torch.isfinite(v).all()) for v in self.mlp.state_dict().values()):
            raise PolicyFileError(folder / ACTOR, "holds NaN or infinite weights",
                                  hint="Re-export the policy from a run that did not diverge")
        self._torch = torch
        super().__init__(folder, manifest, np.array(manifest.action_low),
                         np.array(manifest.action_high), manifest.obs_size)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return self.normalizer(obs) if self.normalizer else obs.astype(np.float32)

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        torch = self._torch
        with torch.no_grad():
            return self.mlp(torch.as_tensor(self.normalize(obs))).numpy().astype(np.float64)


class OnnxPolicy(Policy):
    """An .onnx file written by `physics-bridge export` (observation normalisation inside)."""

    kind = "onnx"

    def __init__(self, path: Path, manifest: Manifest | None = None):
        try:
            import onnxruntime as ort
        except ModuleNotFoundError:
            from . import RL_EXTRA_HINT
            raise BackendNotAvailable(f"onnxruntime not installed; {RL_EXTRA_HINT}") from None
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(path), opts,
                                                providers=["CPUExecutionProvider"])
            meta = self.session.get_modelmeta().custom_metadata_map
            low = np.array(json.loads(meta["action_low"]), dtype=float)
            high = np.array(json.loads(meta["action_high"]), dtype=float)
            inputs = self.session.get_inputs()
            self.input_name = inputs[0].name
            obs_dim = int(inputs[0].shape[1])
            if low.ndim != 1 or low.shape != high.shape or not np.all(low < high):
                raise ValueError("action_low/action_high metadata are not matching bounds")
            # one call now, so that a graph whose shapes contradict its metadata fails here,
            # naming the file, and not in the middle of an episode
            (probe,) = self.session.run(None, {self.input_name: np.zeros((1, obs_dim),
                                                                         np.float32)})
            if np.shape(probe) != (1, low.size):
                raise ValueError(f"the graph maps ({1}, {obs_dim}) to {np.shape(probe)}, not "
                                 f"(1, {low.size}) actions")
            # files exported before the record was kept have none: checked by sizes alone
            self.kinematics = (robot_match.parsed(json.loads(meta["robot_kinematics"]))
                               if "robot_kinematics" in meta else None)
        except Exception as exc:  # onnxruntime raises its own types on a damaged model
            raise PolicyFileError(path, f"not an ONNX policy from `physics-bridge export` "
                                  f"({type(exc).__name__}: {describe(exc)})",
                                  hint="Export it again from its bundle") from None
        super().__init__(path, manifest, low, high, obs_dim)

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        (out,) = self.session.run(None, {self.input_name: obs.astype(np.float32)})
        return out.astype(np.float64)


def load_policy(path) -> Policy:
    """A bundle folder (torch if installed, else its policy.onnx), a bundled name, or .onnx."""
    p = resolve(path)
    if p.suffix == ".onnx":
        return OnnxPolicy(p)
    manifest = Manifest.read(p)
    try:
        import torch  # noqa: F401
    except ModuleNotFoundError:
        if ONNX in manifest.files:  # an install without torch can still run the bundle
            verify_files(p, manifest, [ONNX])
            return OnnxPolicy(p / ONNX, manifest)
    return TorchPolicy(p)

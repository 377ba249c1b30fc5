"""Policy bundles: a folder that describes a trained policy and loads without running any code.

    manifest.json   what the policy is for (env id, robot, control mode, observation and action
                    sizes, action bounds, the robot's kinematics: `robot_match`), its network
                    (architecture, activation), a sha256 per file, and how it was made
                    (command, seed, steps, wall time, versions)
    actor.pt        the deterministic actor's weights: a torch state_dict of plain tensors,
                    read with torch.load(weights_only=True)
    obs_norm.json   the observation statistics (mean, var, clip, epsilon), when normalised
    policy.onnx     the same actor with the normalisation inside (written by `export`)

Stable-baselines3's own `.zip` and VecNormalize's `.pkl` unpickle arbitrary objects when loaded,
so a folder received from someone else could run any command; they are never read here.
`physics-bridge convert-policy` turns a trusted SB3 run into a bundle once.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from physics_bridge.errors import DamagedInstallation, InvalidArgument, ModelLoadError, describe
from physics_bridge.installation import data_path, installation, shipped
from physics_bridge.outputs import write_file

from . import robot_match

FORMAT = "physics_bridge.policy/1"
MANIFEST, ACTOR, NORM, ONNX = "manifest.json", "actor.pt", "obs_norm.json", "policy.onnx"
ACTIVATIONS = ("tanh", "relu")
# Sizes a manifest may declare: beyond them it is damaged or hostile (a declared observation
# size of 1e9 would make torch allocate a 256 GB first layer before any check could fail).
MAX_SIZE = 65_536
MAX_LAYERS = 16
MAX_UNITS = 4096


def net_arch_problem(net_arch) -> str | None:
    """Why `net_arch` is no network a bundle may hold (None if it is one): one rule for the
    manifests read and the networks train and imitate build, so no run makes a policy that
    validate and export refuse, or asks for more memory than the machine has."""
    layers = list(net_arch) if isinstance(net_arch, (list, tuple)) else None
    if layers is None or len(layers) > MAX_LAYERS or not all(
            isinstance(n, int) and not isinstance(n, bool) and 0 < n <= MAX_UNITS
            for n in layers):
        shown = layers[:8] if layers is not None else net_arch
        return (f"net_arch {shown!r} must be at most {MAX_LAYERS} layers of 1..{MAX_UNITS} "
                "units")
    return None


class PolicyFileError(ModelLoadError):
    """A policy folder or file that is missing, damaged, unsafe or for another env."""


@dataclass(frozen=True)
class ObsNormalizer:
    """VecNormalize's observation transform: clip((obs - mean) / sqrt(var + eps), ±clip)."""

    mean: np.ndarray
    var: np.ndarray
    clip: float
    epsilon: float

    def __post_init__(self):
        if self.mean.shape != self.var.shape or self.mean.ndim != 1:
            raise InvalidArgument(f"mean {self.mean.shape} and var {self.var.shape} must be "
                                  "equal 1-D shapes")
        # finite in float32 too: the exported ONNX graph computes in float32, where a mean
        # of 1e300 is inf and every action NaN
        big = float(np.finfo(np.float32).max)
        if not (np.isfinite(self.mean).all() and np.isfinite(self.var).all()
                and (np.abs(self.mean) < big).all() and (self.var + self.epsilon < big).all()
                and (self.var >= 0).all() and self.clip > 0 and self.epsilon > 0):
            raise InvalidArgument("normalisation statistics must be finite (within float32's "
                                  "±3.4e38, as the ONNX graph computes), var >= 0, clip and "
                                  "epsilon > 0")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        z = (obs - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(z, -self.clip, self.clip).astype(np.float32)

    def to_json(self) -> dict:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "clip": self.clip,
                "epsilon": self.epsilon}

    @classmethod
    def from_json(cls, data: dict, path) -> "ObsNormalizer":
        try:
            return cls(np.asarray(data["mean"], dtype=np.float64),
                       np.asarray(data["var"], dtype=np.float64), float(data["clip"]),
                       float(data["epsilon"]))
        except (KeyError, TypeError, ValueError, OverflowError, InvalidArgument) as exc:
            raise PolicyFileError(path, f"not valid normalisation statistics ({describe(exc)})",
                                  hint="Expected JSON with mean, var, clip and epsilon; "
                                  "re-export the policy") from None


@dataclass(frozen=True)
class Manifest:
    """What a bundle holds; `check_env` compares it with an env before any episode runs."""

    env: str
    robot: str | None
    control: str | None
    obs_size: int
    action_size: int
    action_low: tuple
    action_high: tuple
    net_arch: tuple
    activation: str
    normalized: bool
    files: dict          # file name -> sha256
    provenance: dict     # how it was made
    # the robot's kinematics (`robot_match`), compared with the env's before any episode;
    # None in bundles written before it was recorded, which are matched by robot name only
    robot_kinematics: dict | None = None

    def to_json(self) -> dict:
        return {"format": FORMAT, "env": self.env, "robot": self.robot, "control": self.control,
                "obs_size": self.obs_size, "action_size": self.action_size,
                "action_low": list(self.action_low), "action_high": list(self.action_high),
                "net_arch": list(self.net_arch), "activation": self.activation,
                "normalized": self.normalized, "files": self.files,
                "provenance": self.provenance,
                **({} if self.robot_kinematics is None
                   else {"robot_kinematics": self.robot_kinematics})}

    @classmethod
    def read(cls, folder: Path) -> "Manifest":
        path = folder / MANIFEST
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise PolicyFileError(folder, f"no {MANIFEST}: not a policy bundle",
                                  hint=_CONVERT_HINT) from None
        except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
            raise PolicyFileError(path, f"unreadable manifest ({describe(exc)})",
                                  hint="Re-export or re-train the policy") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise PolicyFileError(path, f"format {data.get('format') if isinstance(data, dict) else None!r}"
                                  f" is not {FORMAT!r}", hint=_CONVERT_HINT)
        try:
            m = cls(_text(data["env"]), _optional_text(data.get("robot")),
                    _optional_text(data.get("control")),
                    _whole(data["obs_size"]), _whole(data["action_size"]),
                    tuple(_number(v) for v in _items(data["action_low"])),
                    tuple(_number(v) for v in _items(data["action_high"])),
                    tuple(_whole(v) for v in _items(data["net_arch"])), _text(data["activation"]),
                    _flag(data["normalized"]), _files(data["files"]),
                    dict(data.get("provenance", {})),
                    None if data.get("robot_kinematics") is None
                    else robot_match.parsed(data["robot_kinematics"]))
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise PolicyFileError(path, f"manifest field missing or malformed ({describe(exc)})",
                                  hint="Re-export or re-train the policy") from None
        problems = []
        if m.activation not in ACTIVATIONS:
            problems.append(f"activation {m.activation!r} is not one of {ACTIVATIONS}")
        if not (1 <= m.obs_size <= MAX_SIZE and 1 <= m.action_size <= MAX_SIZE):
            problems.append(f"obs_size {m.obs_size} and action_size {m.action_size} must be in "
                            f"1..{MAX_SIZE}")
        if len(m.action_low) != m.action_size or len(m.action_high) != m.action_size:
            problems.append(f"action bounds have {len(m.action_low)} and {len(m.action_high)} "
                            f"values for {m.action_size} actions")
        elif not all(lo < hi for lo, hi in zip(m.action_low, m.action_high)):
            problems.append("an action's low bound is not below its high bound")
        if net_arch_problem(m.net_arch):
            problems.append(net_arch_problem(m.net_arch))
        if problems:
            raise PolicyFileError(path, "inconsistent manifest: " + "; ".join(problems),
                                  hint="Re-export or re-train the policy")
        return m

    def check_env(self, env, path="policy", what: str = "the env",
                  robot_arg: str = "--robot") -> None:
        """Raise PolicyFileError when the env is not the one the policy was trained for;
        robot_arg is how the command the user ran names its robot."""
        u = env.unwrapped
        problems = []
        obs = int(np.prod(env.observation_space.shape))
        act = int(np.prod(env.action_space.shape))
        if obs != self.obs_size:
            problems.append(f"observation size {obs} (policy: {self.obs_size})")
        if act != self.action_size:
            problems.append(f"action size {act} (policy: {self.action_size})")
        spec_id = getattr(getattr(env, "spec", None), "id", None) or getattr(
            getattr(u, "spec", None), "id", None)
        if spec_id and spec_id != self.env:
            problems.append(f"env {spec_id} (policy: {self.env})")
        robot = getattr(getattr(u, "robot", None), "name", None)
        renamed = bool(self.robot and robot and robot != self.robot)
        if self.robot_kinematics is not None and getattr(u, "engine", None) is not None:
            # a model file's robot name is its stem: the same name is not the same arm, and
            # the same arm saved under another name (urdf-fix renames UF_ROBOT.urdf) is no other
            # arm. The recorded kinematics decide; the names only label the message
            differences = robot_match.differences(self.robot_kinematics, env)
            label = f"robot {robot} (policy: {self.robot})" if renamed else f"robot {robot}"
            problems += [f"{label}: {d}" for d in differences]
        elif renamed:  # a bundle without the record: its robot's name is all there is
            problems.append(f"robot {robot} (policy: {self.robot})")
        control = getattr(u, "control", None)
        if self.control and control and control != self.control:
            problems.append(f"control {control} (policy: {self.control})")
        if problems:
            raise PolicyFileError(path, f"does not fit {what}: " + "; ".join(problems),
                                  hint=f"Run it on the env, robot ({robot_arg}) and control mode "
                                  "it was trained for")

    def task_differences(self, env) -> list[str]:
        """Where the env's start pose or goal region is not the policy's (`robot_match`)."""
        if self.robot_kinematics is None or getattr(env.unwrapped, "home", None) is None:
            return []
        return robot_match.task_differences(self.robot_kinematics, env)


def _text(v) -> str:
    if not isinstance(v, str):
        raise TypeError(f"expected a string, got {type(v).__name__}")
    return v


def _optional_text(v) -> str | None:
    return None if v is None else _text(v)


def _whole(v) -> int:
    # JSON's 1e400 is inf and true is a number to Python: neither is a size
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"expected a whole number, got {v!r}")
    return v


def _number(v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"expected a finite number, got {v!r}")
    return float(v)


def _items(v) -> list:
    if not isinstance(v, list):
        raise TypeError(f"expected a list, got {type(v).__name__}")
    return v


def _flag(v) -> bool:
    if not isinstance(v, bool):
        raise TypeError(f"expected true or false, got {v!r}")
    return v


def _files(v) -> dict:
    if not isinstance(v, dict) or not all(isinstance(k, str) and isinstance(d, str)
                                          for k, d in v.items()):
        raise TypeError("files must map file names to sha256 strings")
    return dict(v)


_CONVERT_HINT = ("A folder from `physics-bridge train` holds manifest.json; an older SB3 run "
                 "(policy.zip + vecnormalize.pkl) can be converted once with `physics-bridge "
                 "convert-policy DIR`, which trusts its input")


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def verify_files(folder: Path, manifest: Manifest, names) -> None:
    """Each named file exists and matches the manifest's sha256."""
    for name in names:
        path = folder / name
        if not path.is_file():
            raise PolicyFileError(path, "missing from the policy bundle",
                                  hint="Copy the whole folder, or re-export the policy")
        expected = manifest.files.get(name)
        if expected is not None and sha256(path) != expected:
            raise PolicyFileError(path, "does not match the sha256 in manifest.json (the file "
                                  "was changed or damaged)", hint="Re-export the policy")


def write_bundle(folder: Path, actor_state: dict, manifest: Manifest,
                 normalizer: ObsNormalizer | None) -> Path:
    """Write actor.pt, obs_norm.json and manifest.json (last, with the sha256 of the others)."""
    import io

    import torch

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save({k: v.detach().cpu().clone() for k, v in actor_state.items()}, buf)
    write_file(folder / ACTOR, buf.getvalue())
    files = {ACTOR: sha256(folder / ACTOR)}
    if normalizer is not None:
        write_file(folder / NORM, (json.dumps(normalizer.to_json(), indent=1) + "\n").encode())
        files[NORM] = sha256(folder / NORM)
    if (folder / ONNX).is_file() and ONNX in manifest.files:
        files[ONNX] = sha256(folder / ONNX)
    final = Manifest(**{**manifest.__dict__, "files": files,
                        "normalized": normalizer is not None})
    write_file(folder / MANIFEST, (json.dumps(final.to_json(), indent=2) + "\n").encode())
    return folder


def add_file(folder: Path, name: str) -> None:
    """Record a file written beside an existing bundle (policy.onnx) in its manifest."""
    manifest = Manifest.read(folder)
    files = {**manifest.files, name: sha256(folder / name)}
    final = Manifest(**{**manifest.__dict__, "files": files})
    write_file(folder / MANIFEST, (json.dumps(final.to_json(), indent=2) + "\n").encode())


def read_normalizer(folder: Path, manifest: Manifest) -> ObsNormalizer | None:
    if not manifest.normalized:
        return None
    path = folder / NORM
    verify_files(folder, manifest, [NORM])
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise PolicyFileError(path, f"unreadable ({describe(exc)})",
                              hint="Re-export the policy") from None
    norm = ObsNormalizer.from_json(data, path)
    if norm.mean.shape != (manifest.obs_size,):
        raise PolicyFileError(path, f"statistics for {norm.mean.size} observations, the "
                              f"manifest says {manifest.obs_size}", hint="Re-export the policy")
    return norm


BUNDLED = "policies"  # the shipped bundles' folder inside the training package


def bundled_policies() -> list[str]:
    """Names of the policies this installation ships (`reach_pybullet`, ...)."""
    return [n for n in shipped("training", BUNDLED) if not Path(n).suffix]  # folders, not READMEs


def bundled_policy(name: str) -> Path:
    """The folder of a policy shipped with this package, its files checked against its
    manifest: a lost or altered file is a damaged installation, named with the fix."""
    names = bundled_policies()
    if name not in names:
        raise PolicyFileError(f"bundled policy {name!r}", f"not found (bundled: "
                              f"{', '.join(names) or 'none'})", hint="Pass a policy folder "
                              "from `physics-bridge train`, an .onnx file from `export`, or "
                              "one of the bundled names")
    folder = data_path("training", BUNDLED, name, MANIFEST).parent
    for file, digest in Manifest.read(folder).files.items():
        path = data_path("training", BUNDLED, name, file)
        if sha256(path) != digest:
            raise DamagedInstallation(path, "differs from the sha256 in its manifest",
                                      installation().fix(path))
    return folder

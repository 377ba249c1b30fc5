"""Robot profiles: per-joint damping, frictionloss and armature (and optional limits), per-link
density, read from YAML or JSON.

    robot: panda
    source: where the numbers come from
    density: 1000            # [kg/m³], optional default for inertials computed from geometry
    joints:
      panda_joint1: {damping: 1.0, frictionloss: 0.27, armature: 0.1}
    links:
      panda_hand: {density: 1500}
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from physics_bridge.errors import ModelLoadError

__all__ = ["Profile", "load_profile"]

JOINT_KEYS = {"damping", "frictionloss", "armature", "effort", "velocity"}
LINK_KEYS = {"density"}


@dataclass(frozen=True)
class Profile:
    name: str
    source: str
    joints: dict = field(default_factory=dict)   # joint -> {key: float}
    links: dict = field(default_factory=dict)    # link -> {"density": float}
    density: float | None = None


def _numbers(path, where, table, allowed):
    out = {}
    if not isinstance(table, dict):
        raise ModelLoadError(path, f"{where} must be a mapping of names to values")
    for name, values in table.items():
        if not isinstance(values, dict):
            raise ModelLoadError(path, f"{where}.{name} must be a mapping such as "
                                 "{damping: 1.0}")
        unknown = set(values) - allowed
        if unknown:
            raise ModelLoadError(path, f"{where}.{name} has unknown keys {sorted(unknown)}",
                                 hint=f"Valid keys: {', '.join(sorted(allowed))}")
        clean = {}
        for key, v in values.items():
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ModelLoadError(path, f"{where}.{name}.{key}={v!r} is not a number") from None
            if not math.isfinite(v) or v < 0 or (key == "density" and v == 0):
                raise ModelLoadError(path, f"{where}.{name}.{key}={v} must be finite and >= 0")
            clean[key] = v
        out[str(name)] = clean
    return out


def load_profile(path) -> Profile:
    """Read a profile file; raises ModelLoadError with the file and key on bad content."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelLoadError(path, f"cannot read profile: {exc}", hint="Check the path") from None
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml
            data = yaml.safe_load(text)
    except Exception as exc:  # yaml and json raise their own types
        raise ModelLoadError(path, f"profile is not valid YAML/JSON: {exc}") from None
    if not isinstance(data, dict):
        raise ModelLoadError(path, "profile must be a mapping with a 'joints' table")
    density = data.get("density")
    if density is not None:
        try:
            density = float(density)
        except (TypeError, ValueError):
            raise ModelLoadError(path, f"density={density!r} is not a number") from None
        if not (math.isfinite(density) and density > 0):
            raise ModelLoadError(path, f"density={density} must be > 0 kg/m³")
    return Profile(name=str(data.get("robot", path.stem)), source=str(data.get("source", "")),
                   joints=_numbers(path, "joints", data.get("joints") or {}, JOINT_KEYS),
                   links=_numbers(path, "links", data.get("links") or {}, LINK_KEYS),
                   density=density)

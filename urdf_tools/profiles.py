"""Robot profiles: per-joint damping, frictionloss and armature (and optional limits), per-link
density, read from YAML or JSON. `--profile` takes a file or the name of a profile shipped in
`urdf_tools/data/profiles/` (`panda`).

    robot: panda
    source: where the numbers come from
    density: 1000            # [kg/m³], optional default for inertials computed from geometry
    joints:
      panda_joint1: {damping: 1.0, frictionloss: 0.27, armature: 0.1}
    links:
      panda_hand: {density: 1500}
"""

from __future__ import annotations

import difflib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from physics_bridge.errors import ModelLoadError
from physics_bridge.installation import data_path, shipped

__all__ = ["Profile", "load_profile", "bundled_profiles", "resolve_profile"]

BUNDLED = ("data", "profiles")  # inside the urdf_tools package
SUFFIXES = (".yaml", ".yml", ".json")

TOP_KEYS = {"robot", "source", "density", "joints", "links"}
JOINT_KEYS = {"damping", "frictionloss", "armature", "effort", "velocity"}
LINK_KEYS = {"density"}


@dataclass(frozen=True)
class Profile:
    name: str
    source: str
    joints: dict = field(default_factory=dict)   # joint -> {key: float}
    links: dict = field(default_factory=dict)    # link -> {"density": float}
    density: float | None = None
    path: str = ""  # the file it was read from, for messages

    def check_names(self, joints, links) -> None:
        """Refuse a joint or link the model does not have: its values would be dropped in
        silence, and a misspelt name or another robot's profile is what it usually means."""
        for kind, table, names in (("joint", self.joints, list(joints)),
                                   ("link", self.links, list(links))):
            missing = [n for n in table if n not in names]
            if not missing:
                continue
            near = {n: difflib.get_close_matches(n, names, n=1) for n in missing}
            said = ", ".join(f"{n!r}" + (f" (did you mean {near[n][0]!r}?)" if near[n] else "")
                             for n in missing)
            raise ModelLoadError(self.path or self.name,
                                 f"{kind}s: {said} {'is' if len(missing) == 1 else 'are'} not "
                                 f"in the model, whose {kind}s are {', '.join(names)}",
                                 hint=f"Use the model's {kind} names, or the profile made for "
                                 "this robot")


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


def _bundled_files() -> dict[str, str]:
    return {Path(n).stem: n for n in shipped("urdf_tools", *BUNDLED)
            if Path(n).suffix.lower() in SUFFIXES}


def bundled_profiles() -> list[str]:
    """Names of the profiles this installation ships."""
    return sorted(_bundled_files())


def resolve_profile(spec) -> Path:
    """The file that `spec` names: a path as given, or a bundled profile by name. A bare word
    with no suffix and no such file is a name; `./panda` forces the file."""
    path = Path(spec)
    text = str(spec)
    if path.exists() or path.suffix or "/" in text or os.sep in text:
        return path
    files = _bundled_files()
    if text not in files:
        raise ModelLoadError(text, "neither a profile file nor a bundled profile",
                             hint=f"Bundled profiles: {', '.join(sorted(files)) or 'none'}; "
                             "or pass the path of a YAML/JSON profile")
    return data_path("urdf_tools", *BUNDLED, files[text])  # a lost file names the reinstall


def load_profile(spec) -> Profile:
    """Read a profile file, or a bundled profile by name; raises ModelLoadError with the file
    and key on bad content."""
    path = resolve_profile(spec)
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
    # an unknown key is a table the repair would silently skip: a joint written at the top
    # level instead of under joints:, or a misspelled 'joints'
    unknown = sorted(str(k) for k in data if k not in TOP_KEYS)
    if unknown:
        raise ModelLoadError(path, f"unknown top-level key{'s' if len(unknown) > 1 else ''} "
                             f"{unknown}; expected only {', '.join(sorted(TOP_KEYS))}",
                             hint="Put per-joint values under 'joints:' (e.g. joints: "
                             "{joint1: {damping: 1.0}}) and per-link density under 'links:', "
                             "or fix the key's spelling")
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
                   density=density, path=str(path))

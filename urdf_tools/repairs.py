"""Repair stage: minimal, explicit changes, each driven by a finding and recorded as a Change.

Repairs run in two passes. The first fixes structure, tags, limits, joint dynamics and meshes;
the tree is then checked again so that the second pass computes inertials on the geometry as it
will be written (after a unit fix, for instance).
"""

from __future__ import annotations

import copy
import logging
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping

import numpy as np

from physics_bridge.errors import InvalidArgument
from physics_bridge.model.inertia import (geometry_inertial, geometry_solids, is_valid_inertia,
                                          nearest_valid_inertia, principal_moments)
from physics_bridge.model.urdf import root_link_first, write_inertial

from .changes import Change, named_element
from .checks import CheckResult, Finding, check
from .decompose import decompose_collisions
from .load import LoadedURDF

log = logging.getLogger(__name__)

__all__ = ["Change", "RepairOptions", "RepairResult", "repair", "STRUCTURE_REPAIRS",
           "JUDGED_INERTIA", "KEPT_IN_REFERENCE"]

FRAME_MASS = 1e-3        # [kg] for a moving link with no geometry and no inertial
# findings about a valid inertial that only look wrong next to the geometry
JUDGED_INERTIA = frozenset({"MASS_IMPLAUSIBLE", "COM_OUTSIDE", "INERTIA_IMPLAUSIBLE"})
# what a reference model (RepairOptions.reference) keeps: the judged inertials, and links that
# collide with nothing (an MJCF geom with contype = conaffinity = 0 is meant to be seen only)
KEPT_IN_REFERENCE = JUDGED_INERTIA | {"COLLISION_MISSING"}
FRAME_INERTIA = 1e-7     # [kg·m²]
# A mass computed from the geometry replaces the file's only when it is plausible for this
# robot: no heavier than the other links together or than 10 x the heaviest of them, and no
# lighter than a thousandth of the lightest. A 2 m collision sphere on an arm link gives 33 t at
# 1000 kg/m³: that says the geometry is wrong, not the mass.
MASS_CEILING_FACTOR = 10.0
MASS_FLOOR_FRACTION = 1e-3
# the findings whose repair computes values from the link's geometry
_FROM_GEOMETRY = frozenset({"INERTIAL_MISSING", "MASS_INVALID", "INERTIA_INVALID",
                            "MASS_IMPLAUSIBLE", "COM_OUTSIDE", "INERTIA_IMPLAUSIBLE"})
# links whose declared mass cannot serve as a reference for the others
_UNTRUSTED_MASS = frozenset({"MASS_INVALID", "MASS_IMPLAUSIBLE", "INERTIAL_MISSING",
                             "INERTIA_INVALID"})


@dataclass(frozen=True)
class RepairOptions:
    density: float = 1000.0                       # [kg/m³]
    profile: Any = None                           # profiles.Profile or None
    decompose: bool = False
    progress: bool = False
    # the model is the reference for how the robot moves and collides (a URDF converted from
    # an MJCF's compiled model): the repairs that would change that (KEPT_IN_REFERENCE) are
    # reported, not applied
    reference: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.density) and self.density > 0):
            raise InvalidArgument(f"density must be > 0 kg/m³, got {self.density}")


@dataclass(frozen=True)
class RepairResult:
    loaded: LoadedURDF                 # the repaired tree (mesh paths absolute)
    changes: tuple[Change, ...]
    armature: Mapping[str, float] = field(default_factory=dict)   # MJCF-only joint values
    # problems met while repairing: a repair refused because its result was implausible
    findings: tuple[Finding, ...] = ()


def _fmt(x: float) -> str:
    return f"{float(x):.9g}"


def _copy(loaded: LoadedURDF) -> LoadedURDF:
    """Deep copy of the tree, carrying the line numbers over to the copied elements."""
    root = copy.deepcopy(loaded.root)
    lines = {}
    for a, b in zip(loaded.root.iter(), root.iter()):
        if id(a) in loaded.lines:
            lines[id(b)] = loaded.lines[id(a)]
    return replace(loaded, root=root, lines=lines).reparsed()


# ---- structure repairs: one function per finding code ---------------------------------------

def _remove_mimic(root, joint, f: Finding, changes):
    joint.remove(joint.find("mimic"))
    changes.append(Change(f.code, f.element, "removed <mimic>", f.before, None))


def _swap_limits(root, joint, f: Finding, changes):
    limit = joint.find("limit")
    lo, hi = f.before
    limit.set("lower", _fmt(hi))
    limit.set("upper", _fmt(lo))
    changes.append(Change(f.code, f.element, "swapped lower and upper", [lo, hi], [hi, lo]))


def _add_limit(root, joint, f: Finding, changes):
    if joint.get("type") != "revolute":
        return  # a prismatic joint's travel cannot be guessed
    ET.SubElement(joint, "limit", lower=_fmt(-math.pi), upper=_fmt(math.pi), effort="0",
                  velocity="0")
    changes.append(Change(f.code, f.element, "added a ±π position limit (effort and velocity "
                          "left unlimited)", None, [-math.pi, math.pi]))


def _replace_bad_limits(root, joint, f: Finding, changes):
    limit = joint.find("limit")
    for attr in ("lower", "upper", "effort", "velocity"):
        raw = limit.get(attr)
        if raw is None:
            continue
        try:
            ok = math.isfinite(float(raw))
        except ValueError:
            ok = False
        if not ok:
            default = {"lower": -math.pi, "upper": math.pi}.get(attr, 0.0)
            if joint.get("type") == "prismatic" and attr in ("lower", "upper"):
                default = 0.0
            limit.set(attr, _fmt(default))
            changes.append(Change(f.code, f"{f.element}@{attr}", "replaced an unreadable value",
                                  raw, default))


def _zero_bad_dynamics(root, joint, f: Finding, changes):
    dyn = joint.find("dynamics")
    for attr in f.before:
        dyn.set(attr, "0")
        changes.append(Change(f.code, f"{f.element}@{attr}", "set to 0", f.before[attr], 0.0))


def _collision_from_visual(root, link, f: Finding, changes):
    for vis in link.findall("visual"):
        col = copy.deepcopy(vis)
        col.tag = "collision"
        for mat in col.findall("material"):
            col.remove(mat)
        col.attrib.pop("name", None)
        link.append(col)
    changes.append(Change(f.code, f.element, "copied the visual geometry to <collision>", None,
                          len(link.findall("collision"))))


def _scale_mm_meshes(root, link, f: Finding, changes):
    for mesh in link.iter("mesh"):
        scale = [float(x) for x in (mesh.get("scale") or "1 1 1").split()]
        new = [s * 1e-3 for s in scale]
        mesh.set("scale", " ".join(_fmt(s) for s in new))
        changes.append(Change(f.code, f"link[{f.name}]/mesh", "scaled by 0.001 (mm to m)",
                              scale, new))


def _root_link_first(root, link, f: Finding, changes):
    if root_link_first(root):
        changes.append(Change(f.code, f.element, "moved the root link before the other links",
                              None, 0))


# finding code -> (element the repair edits, repair). Codes not listed get no structural
# repair here (inertials are the second pass; the rest are reported, not guessed).
STRUCTURE_REPAIRS: dict[str, tuple[str, Callable]] = {
    "MIMIC_BROKEN": ("joint", _remove_mimic),
    "LIMIT_INVERTED": ("joint", _swap_limits),
    "LIMIT_MISSING": ("joint", _add_limit),
    "LIMIT_INVALID": ("joint", _replace_bad_limits),
    "DYNAMICS_INVALID": ("joint", _zero_bad_dynamics),
    "COLLISION_MISSING": ("link", _collision_from_visual),
    "MESH_UNITS": ("link", _scale_mm_meshes),
    "LINK_ORDER": ("link", _root_link_first),
}


def _pass_structure(work: LoadedURDF, result: CheckResult, options: RepairOptions, changes):
    root = work.root
    for tag, code in (("gazebo", "GAZEBO_TAG"), ("transmission", "TRANSMISSION_TAG")):
        elems = root.findall(tag)
        for e in elems:
            root.remove(e)
        if elems:
            changes.append(Change(code, f"robot/{tag}", "removed", len(elems), 0))
    # Absolute mesh paths from here on; the writer makes them relative to the output.
    for m in work.meshes:
        if m.exists:
            m.element.set("filename", str(m.path))
    done = set()
    for f in result.findings:
        if f.code not in STRUCTURE_REPAIRS or (options.reference and f.code in KEPT_IN_REFERENCE):
            continue
        tag, fix = STRUCTURE_REPAIRS[f.code]
        # a link repair acts on the whole link: once, however many of its parts were flagged
        key = (f.code, f.name) if tag == "link" else (f.code, f.element)
        if not f.element.startswith(f"{tag}[") or key in done:
            continue
        done.add(key)
        elem = named_element(root, tag, f.name)
        if elem is not None:
            fix(root, elem, f, changes)
    _apply_profile(root, result, options, changes)


def _apply_profile(root, result: CheckResult, options: RepairOptions, changes):
    """Joint dynamics and limits from a profile. Without one, the documented rule is: keep what
    the file says and leave missing values at 0, the default of both engines."""
    profile = options.profile
    if profile is None:
        return
    profile.check_names((j.get("name") for j in root.findall("joint")),
                        (link.get("name") for link in root.findall("link")))
    for name, values in profile.joints.items():
        joint = named_element(root, "joint", name)
        dyn = joint.find("dynamics")
        if dyn is None and ({"damping", "frictionloss"} & set(values)):
            dyn = ET.SubElement(joint, "dynamics")
        for key, attr in (("damping", "damping"), ("frictionloss", "friction")):
            if key in values:
                before = dyn.get(attr)
                dyn.set(attr, _fmt(values[key]))
                changes.append(Change("PROFILE", f"joint[{name}]/dynamics@{attr}",
                                      f"set from profile {profile.name}",
                                      None if before is None else float(before),
                                      float(values[key])))
        limit = joint.find("limit")
        if limit is None and ({"effort", "velocity"} & set(values)):
            # a continuous joint needs no bounds; the repairs gave any other joint its limit
            limit = ET.SubElement(joint, "limit")
        for key in ("effort", "velocity"):
            if key in values:
                before = limit.get(key)
                limit.set(key, _fmt(values[key]))
                changes.append(Change("PROFILE", f"joint[{name}]/limit@{key}",
                                      f"set from profile {profile.name}", before,
                                      float(values[key])))


def _density(options: RepairOptions, link: str) -> float:
    if options.profile is not None:
        return float(options.profile.links.get(link, {}).get("density", options.profile.density
                                                              or options.density))
    return options.density


def _mass_bounds(result: CheckResult, name: str) -> tuple[float, float] | None:
    """(lightest, heaviest) plausible mass [kg] for link `name`, from the declared masses of the
    other links whose inertials raise no doubt; None when there are none to compare with."""
    doubtful = {f.name for f in result.findings if f.code in _UNTRUSTED_MASS}
    others = [link.mass for n, link in result.links.items()
              if n != name and n not in doubtful and link.mass is not None
              and math.isfinite(link.mass) and link.mass > 0]
    if not others:
        return None
    return (MASS_FLOOR_FRACTION * min(others),
            max(float(sum(others)), MASS_CEILING_FACTOR * max(others)))


def _implausible(result: CheckResult, name: str, mass: float, density: float):
    """A Finding when `mass` (from the geometry at `density`) cannot be this link's, else None."""
    bounds = _mass_bounds(result, name)
    if bounds is None or bounds[0] <= mass <= bounds[1]:
        return None
    lo, hi = bounds
    side = (f"more than the rest of the robot plausibly weighs ({hi:.4g} kg)" if mass > hi
            else f"less than {MASS_FLOOR_FRACTION:g} x the lightest other link ({lo:.4g} kg)")
    return Finding("GEOMETRY_IMPLAUSIBLE", "error", f"link[{name}]/collision",
                   f"the collision geometry gives {mass:.4g} kg at {density:g} kg/m³, {side}: "
                   "its size or units look wrong, so no inertial was computed from it; fix the "
                   "geometry, or give the link a measured <inertial>", mass, name=name)


def _pass_inertia(work: LoadedURDF, result: CheckResult, options: RepairOptions, changes,
                  problems: list[Finding]):
    by_link: dict[str, list[Finding]] = {}
    for f in result.findings:
        if f.name and f.element.startswith(f"link[{f.name}]"):
            by_link.setdefault(f.name, []).append(f)
    for name, fs in by_link.items():
        codes = {f.code for f in fs}
        if options.reference:
            codes -= KEPT_IN_REFERENCE
        info = result.links.get(name)
        link = named_element(work.root, "link", name)
        if info is None or link is None:
            continue
        where = f"link[{name}]/inertial"
        parts = [g.as_part() for g in (info.collision or info.visual)]
        solids = geometry_solids(parts) if parts else None
        density = _density(options, name)
        bounded = None  # the geometry's inertial at a plausible mass, when its own is not
        if solids and codes & _FROM_GEOMETRY:
            geo = geometry_inertial(solids, density=density)
            doubt = _implausible(result, name, geo.mass, density)
            if doubt is not None:
                problems.append(doubt)
                lo, hi = _mass_bounds(result, name)
                bounded = geometry_inertial(solids, mass=min(max(geo.mass, lo), hi))
                solids = None  # absurd geometry: keep what the file says, repair nothing from it
        before = {"mass": info.mass,
                  "com": None if info.com is None else info.com.tolist(),
                  "principal": None if info.tensor is None
                  else principal_moments(info.tensor).tolist()}
        if "INERTIAL_MISSING" in codes or "MASS_INVALID" in codes or "INERTIA_INVALID" in codes:
            code = sorted(codes & {"INERTIAL_MISSING", "MASS_INVALID", "INERTIA_INVALID"})[0]
            frame_only = any(f.code == "INERTIAL_MISSING" and f.severity == "info" for f in fs)
            if frame_only:
                write_inertial(link, 0.0, (0, 0, 0), np.zeros((3, 3)))
                changes.append(Change(code, where, "wrote an explicit zero inertial", None,
                                      {"mass": 0.0}))
                continue
            mass = info.mass if (info.mass is not None and info.mass > 0
                                 and "MASS_INVALID" not in codes) else None
            if bounded is not None and mass is None:
                # nothing declared to keep: the geometry's shape at the nearest plausible mass
                write_inertial(link, bounded.mass, bounded.com, bounded.matrix)
                changes.append(Change(code, where, f"computed from the collision geometry with "
                                      f"the mass bounded to {bounded.mass:.4g} kg (see "
                                      "GEOMETRY_IMPLAUSIBLE)", before,
                                      {"mass": bounded.mass, "com": list(bounded.com),
                                       "principal": principal_moments(bounded.matrix).tolist()}))
                continue
            if solids:
                ref = geometry_inertial(solids, mass=mass, density=density)
                com = info.com if (mass is not None and info.com is not None
                                   and "COM_OUTSIDE" not in codes) else ref.com
                write_inertial(link, ref.mass, com, ref.matrix)
                how = "from the collision geometry" + ("" if mass else f" at {density:g} kg/m³")
                changes.append(Change(code, where, f"computed {how}", before,
                                      {"mass": ref.mass, "com": list(com),
                                       "principal": principal_moments(ref.matrix).tolist()}))
            else:
                m = mass or FRAME_MASS
                write_inertial(link, m, (0, 0, 0) if info.com is None else info.com,
                                np.eye(3) * FRAME_INERTIA * m / FRAME_MASS)
                changes.append(Change(code, where, "no geometry: wrote a small point inertial",
                                      before, {"mass": m}))
            continue
        if "INERTIA_MASSLESS" in codes:
            write_inertial(link, 0.0, info.com, np.zeros((3, 3)))
            changes.append(Change("INERTIA_MASSLESS", where, "zeroed the inertia of a massless "
                                  "link", before, {"mass": 0.0, "principal": [0.0, 0.0, 0.0]}))
            continue
        mass, com, tensor = info.mass, info.com, info.tensor
        touched = []
        if "MASS_IMPLAUSIBLE" in codes and solids:
            mass = geometry_inertial(solids, density=density).mass
            tensor = tensor * (mass / info.mass)
            touched.append(("MASS_IMPLAUSIBLE", f"mass from geometry at {density:g} kg/m³"))
        if "COM_OUTSIDE" in codes and solids:
            com = np.asarray(geometry_inertial(solids, mass=mass).com)
            touched.append(("COM_OUTSIDE", "COM moved to the geometry's centroid"))
        if "INERTIA_IMPLAUSIBLE" in codes and solids:
            tensor = geometry_inertial(solids, mass=mass).matrix
            touched.append(("INERTIA_IMPLAUSIBLE", "inertia from the collision geometry at the "
                            "URDF mass"))
        elif codes & {"INERTIA_NOT_PD", "INERTIA_TRIANGLE"} or (
                "INERTIA_IMPLAUSIBLE" in codes and not solids
                and not is_valid_inertia(tensor)):
            code = ("INERTIA_TRIANGLE" if "INERTIA_TRIANGLE" in codes else "INERTIA_NOT_PD"
                    if "INERTIA_NOT_PD" in codes else "INERTIA_IMPLAUSIBLE")
            new = nearest_valid_inertia(tensor)
            touched.append((code, "nearest valid tensor (principal axes kept, moments moved by "
                            f"{np.abs(principal_moments(new) - principal_moments(tensor)).max():.3g}"
                            " kg·m² at most)"))
            tensor = new
        if touched:
            write_inertial(link, mass, com, tensor)
            after = {"mass": mass, "com": np.asarray(com).tolist(),
                     "principal": principal_moments(tensor).tolist()}
            for code, action in touched:
                changes.append(Change(code, where, action, before, after))


def repair(loaded: LoadedURDF, result: CheckResult | None = None,
           options: RepairOptions | None = None) -> RepairResult:
    """Apply every repair the findings call for to a copy of the tree; the input is untouched."""
    options = options or RepairOptions()
    result = result or check(loaded)
    work = _copy(loaded)
    changes: list[Change] = []
    _pass_structure(work, result, options, changes)
    work = work.reparsed()
    if options.decompose:
        decompose_collisions(work, result, changes, progress=options.progress)
        work = work.reparsed()
    second = check(work)
    problems: list[Finding] = []
    _pass_inertia(work, second, options, changes, problems)
    armature = {}
    if options.profile is not None:
        armature = {n: float(v["armature"]) for n, v in options.profile.joints.items()
                    if "armature" in v}
    return RepairResult(work.reparsed(), tuple(changes), armature, tuple(problems))

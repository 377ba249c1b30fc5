"""Write the calibrated model: the input model with a diagnosis's findings added.

  into the model file   joint_friction (its mean Coulomb level and viscous term into the joint's
                        friction and damping), armature, payload_mass (a link of its own, welded
                        to the flange), link_mass_error (the link's mass and inertia scaled)
                        URDF: <dynamics friction damping armature>; MJCF: joint attributes
  into the profile      actuation_delay (with the sub-sample alignment), torque_saturation,
                        encoder_offset, joint_elasticity, backlash, base_tilt (gravity in the
                        base frame), and the shape of a fitted friction law (its Coulomb level
                        per direction and transition velocity); `<stem>.drive.json` beside
                        the model, which make_engine and the diagnosis apply
"""

from __future__ import annotations

import dataclasses
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from physics_bridge import load_robot_model
from physics_bridge.drive_profile import find_profile, profile_path
from physics_bridge.errors import InvalidArgument
from physics_bridge.model.inertia import nearest_valid_inertia
from physics_bridge.model.urdf import write_inertial
from physics_bridge.outputs import write_file
from .findings_profile import profile_from_findings
from .log_io import LogError

PAYLOAD_RADIUS = 0.005   # [m] the fitted payload is a point mass: a 5 mm sphere's inertia


def _fmt(x: float) -> str:
    return f"{float(x):.9g}"


def _payload_tensor(mass: float, params) -> np.ndarray:
    """The fitted principal moments as a tensor the engines accept: a 5 mm sphere's inertia
    added (a point mass is not a body), then the nearest tensor that obeys the triangle
    inequality."""
    tensor = np.diag(params.get("inertia", [0.0, 0.0, 0.0])) + \
        0.4 * mass * PAYLOAD_RADIUS ** 2 * np.eye(3)
    return nearest_valid_inertia(tensor)


def _urdf(model, findings) -> str:
    root = ET.fromstring(model.source_text)
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {lk.get("name"): lk for lk in root.findall("link")}
    spec = {j.name: j for j in model.joints}

    def dynamics(name):
        el = joints[name].find("dynamics")
        if el is None:
            el = ET.SubElement(joints[name], "dynamics")
        return el

    for f in findings:
        p, name = f["params"], f["joint"]
        if f["effect"] == "joint_friction":
            el = dynamics(name)
            el.set("friction", _fmt(spec[name].friction + p["coulomb"]))
            el.set("damping", _fmt(spec[name].damping + p["viscous"]))
            spec[name] = dataclasses.replace(spec[name], friction=spec[name].friction
                                             + p["coulomb"], damping=spec[name].damping
                                             + p["viscous"])
        elif f["effect"] == "armature":
            el = dynamics(name)
            el.set("armature", _fmt(spec[name].armature + p["inertia"]))
            spec[name] = dataclasses.replace(spec[name], armature=spec[name].armature
                                             + p["inertia"])
        elif f["effect"] == "link_mass_error":
            old = model.inertials.get(f["link"])
            if old is None:
                raise InvalidArgument(f"link {f['link']!r} has no <inertial> to scale")
            # the engines scale the inertia with the mass (set_link_mass), as the fit did
            write_inertial(links[f["link"]], old.mass * p["ratio"], old.com,
                           old.matrix * p["ratio"])
        elif f["effect"] == "payload_mass":
            mass, com = float(p["mass"]), [float(c) for c in p["com"]]
            link = ET.SubElement(root, "link", name="fitted_payload")
            write_inertial(link, mass, (0.0, 0.0, 0.0), _payload_tensor(mass, p))
            joint = ET.SubElement(root, "joint", name="fitted_payload_mount", type="fixed")
            ET.SubElement(joint, "parent", link=f["link"])
            ET.SubElement(joint, "child", link="fitted_payload")
            ET.SubElement(joint, "origin", xyz=" ".join(_fmt(c) for c in com), rpy="0 0 0")
    ET.indent(root, space="  ")
    return '<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _mjcf(model, findings, out_dir: Path) -> str:
    root = ET.fromstring(model.source_text)
    if out_dir.resolve() != model.path.parent:
        # asset folders stay where they are: point the copy at them
        compiler = root.find("compiler")
        if compiler is None:
            compiler = ET.Element("compiler")
            root.insert(0, compiler)
        for key in ("meshdir", "texturedir", "assetdir"):
            folder = compiler.get(key)
            if folder is not None and not Path(folder).is_absolute():
                compiler.set(key, str((model.path.parent / folder).resolve()))
        if compiler.get("meshdir") is None and compiler.get("assetdir") is None:
            compiler.set("meshdir", str(model.path.parent))
    joints = {j.get("name"): j for j in root.iter("joint")}
    bodies = {b.get("name"): b for b in root.iter("body")}
    spec = {j.name: j for j in model.joints}
    for f in findings:
        p, name = f["params"], f["joint"]
        if f["effect"] == "joint_friction":
            joints[name].set("frictionloss", _fmt(spec[name].friction + p["coulomb"]))
            joints[name].set("damping", _fmt(spec[name].damping + p["viscous"]))
        elif f["effect"] == "armature":
            joints[name].set("armature", _fmt(spec[name].armature + p["inertia"]))
        elif f["effect"] == "link_mass_error":
            inertial = bodies[f["link"]].find("inertial")
            if inertial is None:
                raise InvalidArgument(f"body {f['link']!r} has no <inertial> to scale (its "
                                      "inertia comes from its geoms)")
            inertial.set("mass", _fmt(float(inertial.get("mass")) * p["ratio"]))
            for key in ("diaginertia", "fullinertia"):
                if inertial.get(key):
                    values = [float(v) * p["ratio"] for v in inertial.get(key).split()]
                    inertial.set(key, " ".join(_fmt(v) for v in values))
        elif f["effect"] == "payload_mass":
            mass = float(p["mass"])
            body = ET.SubElement(bodies[f["link"]], "body", name="fitted_payload",
                                 pos=" ".join(_fmt(c) for c in p["com"]))
            ET.SubElement(body, "inertial", pos="0 0 0", mass=_fmt(mass),
                          diaginertia=" ".join(_fmt(i) for i in
                                               np.diag(_payload_tensor(mass, p))))
    return ET.tostring(root, encoding="unicode") + "\n"


# marks a drive profile this module wrote: a later --write-model may replace it, and only it
WRITTEN_BY = "physics-bridge diagnose --write-model"


def is_own_profile(path) -> bool:
    """A drive profile written by --write-model (its `written_by` says so)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(data, dict) and data.get("written_by") == WRITTEN_BY


def check_output(model_path, out) -> Path:
    """The calibrated model's path, checked before any work: it keeps the input's format and
    is not the input model."""
    out = Path(out)
    suffix = ".urdf" if load_robot_model(model_path).format == "urdf" else ".xml"
    if out.suffix.lower() not in (suffix, ".urdf" if suffix == ".urdf" else ".mjcf"):
        raise LogError(f"--write-model {out}: the calibrated model keeps the input's format; "
                       f"name it *{suffix}")
    if out.resolve() == Path(model_path).resolve():
        raise LogError(f"--write-model {out}: refusing to overwrite the input model; choose "
                       "another name")
    return out


def write_model(model_path, diagnosis, out) -> tuple[Path, Path]:
    """Write the model with `diagnosis`'s findings to `out` (same format as the input) and its
    drive profile beside it, each through a temporary file and a rename; returns (model file,
    profile file)."""
    out = check_output(model_path, out)
    model = load_robot_model(model_path)
    findings = diagnosis.findings
    text = _urdf(model, findings) if model.format == "urdf" else _mjcf(model, findings,
                                                                      out.parent)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_file(out, text)
    base = find_profile(model_path) if Path(model_path).is_file() else None
    profile = profile_from_findings(findings, base, diagnosis.gap.get(
        "alignment_per_joint", diagnosis.gap.get("alignment", 0.0)))
    path = profile_path(out)
    write_file(path, json.dumps({**profile.to_dict(), "written_by": WRITTEN_BY}, indent=2) + "\n")
    return out, path

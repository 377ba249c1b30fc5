"""The URDF twin of an MJCF robot: converted once per content, cached, and loaded with the MJCF
model's joint values, so that an engine that reads URDF only (PyBullet) runs the same robot.

The cache entry is keyed by the bytes of the MJCF, of every file it includes and of every
asset it names (meshes, textures, height fields, skins), by the converter's options and by
the MuJoCo version; it is written to a temporary folder and renamed into place, so a reader
never sees half a conversion and concurrent processes converting the same file do not clash.

The twin takes over the MJCF RobotModel's joints (limits, effort, damping, friction, armature,
couplings) and home: a model with a feature switched off (`neutralise`) stays switched off in
both engines. Limits are also written into the twin's URDF text, which PyBullet reads them from.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np

from ..cache import cache_root, content_key
from ..errors import ModelLoadError
from .mjcf_to_urdf import ConversionOptions, MjcfConversion, convert_mjcf
from .mjcf_unsupported import Unsupported
from .robot import RobotModel

__all__ = ["ENGINE_OPTIONS", "converted", "urdf_twin", "mjcf_files"]

log = logging.getLogger(__name__)

CONVERTER_VERSION = "4"  # bump when the converter's output changes, so old entries are unused
# Sites stay out of the engine's twin: MuJoCo's RobotModel has bodies only, so both engines
# then know the same links (plus the twin's dummy links).
ENGINE_OPTIONS = ConversionOptions(sites=False)
_INCLUDE = re.compile(rb"<include\s+[^>]*file\s*=\s*[\"']([^\"']+)[\"']")


def mjcf_files(path: Path) -> list[Path]:
    """The MJCF, the files it includes (recursively) and the asset files it names."""
    path = Path(path).resolve()
    files, todo = [], [path]
    while todo:
        current = todo.pop()
        if current in files or not current.is_file():
            continue
        files.append(current)
        for ref in _INCLUDE.findall(current.read_bytes()):
            name = ref.decode(errors="replace")
            for base in (path.parent, current.parent):  # MuJoCo: relative to the main file
                if (base / name).is_file():
                    todo.append((base / name).resolve())
                    break
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except ValueError:
        return files  # the compile will report it
    root = Path(spec.modelfiledir or path.parent)
    groups = ((spec.meshdir, [m.file for m in spec.meshes]),
              (spec.meshdir, [h.file for h in spec.hfields]),
              (spec.meshdir, [s.file for s in spec.skins]),
              (spec.texturedir, [t.file for t in spec.textures]))
    for folder, names in groups:
        for name in names:
            if name:
                candidate = root / (folder or "") / name
                if candidate.is_file():
                    files.append(candidate.resolve())
    return files


def _key(path: Path, options: ConversionOptions) -> str:
    parts = [CONVERTER_VERSION, mujoco.__version__, options.key()]
    for f in mjcf_files(path):
        parts += [f.name, f.read_bytes()]
    return content_key(*parts)


def _from_folder(folder: Path) -> MjcfConversion:
    data = json.loads((folder / "conversion.json").read_text())
    return MjcfConversion(
        source=Path(data["source"]), urdf=folder / data["urdf"],
        meshes=tuple(folder / "meshes" / n for n in data["meshes"]),
        joint_names=tuple(data["joints"]), link_of_body=data["link_of_body"],
        root_link=data["root_link"],
        unsupported=tuple(Unsupported(**u) for u in data["unsupported"]),
        extras=data["extras"], seconds=data["seconds"])


def converted(path, options: ConversionOptions = ENGINE_OPTIONS) -> MjcfConversion:
    """The conversion of the MJCF at `path`, from the cache or made now."""
    path = Path(path).resolve()
    folder = cache_root("mjcf") / _key(path, options)
    if (folder / "conversion.json").is_file():
        try:
            return _from_folder(folder)
        except (ValueError, KeyError, TypeError, OSError):
            log.debug("ignoring unreadable cached conversion %s", folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    try:
        conversion = convert_mjcf(path, tmp, options=options)
        (tmp / "conversion.json").write_text(json.dumps(conversion.to_dict(), indent=1,
                                                        default=_jsonable))
        try:
            os.rename(tmp, folder)
        except OSError:  # another process finished the same conversion first
            if not (folder / "conversion.json").is_file():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    log.info("%s converted to URDF in %.1f s (%s)", path, conversion.seconds, folder)
    return _from_folder(folder)


def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _write_limits(root: ET.Element, model: RobotModel) -> None:
    """Each movable joint's limits as the model has them (PyBullet reads them from the file)."""
    joints = {j.name: j for j in model.joints}
    for el in root.findall("joint"):
        spec = joints.get(el.get("name"))
        if spec is None or el.get("type") == "fixed":
            continue
        limit = el.find("limit")
        if limit is None:
            limit = ET.SubElement(el, "limit", {"effort": "0", "velocity": "0"})
        if np.isfinite(spec.lower) and np.isfinite(spec.upper):
            if el.get("type") == "continuous":
                el.set("type", "revolute")
            limit.set("lower", repr(float(spec.lower)))
            limit.set("upper", repr(float(spec.upper)))
        elif el.get("type") == "revolute":
            el.set("type", "continuous")
        elif el.get("type") == "prismatic":
            # lower > upper is Bullet's "no limit"
            limit.set("lower", "1")
            limit.set("upper", "-1")


def urdf_twin(model: RobotModel) -> RobotModel:
    """The URDF RobotModel of an MJCF RobotModel (see the module doc); raises
    MjcfConversionError for what URDF cannot express."""
    from .loader import load_robot_model

    if model.format != "mjcf":
        return model
    conversion = converted(model.path)
    # the twin's joint values are replaced by the MJCF's below: the reader's notes on the
    # URDF (an effort of 0 is "no limit") would name a cache file for the MJCF's own choices
    loader_log = logging.getLogger(load_robot_model.__module__)
    level = loader_log.level
    loader_log.setLevel(logging.ERROR)
    try:
        twin = load_robot_model(conversion.urdf, home=model.home)
    finally:
        loader_log.setLevel(level)
    names = tuple(j.name for j in twin.joints)
    if names != model.joint_names:
        raise ModelLoadError(model.path, f"the URDF twin has joints {names}, the MJCF "
                             f"{model.joint_names}", "joint",
                             "Report this with the file: the converter lost a joint")
    joints = tuple(dataclasses.replace(
        mine, lower=src.lower, upper=src.upper, effort=src.effort, velocity=src.velocity,
        damping=src.damping, friction=src.friction, armature=src.armature, mimic=src.mimic)
        for mine, src in zip(twin.joints, model.joints))
    root = ET.fromstring(twin.source_text)
    _write_limits(root, dataclasses.replace(twin, joints=joints))
    return dataclasses.replace(twin, name=model.name, joints=joints,
                               source_text=ET.tostring(root, encoding="unicode"),
                               converted_from=model.path)

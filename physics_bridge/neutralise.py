"""A robot model with one feature switched off in every engine, to measure what that feature
contributes to a disagreement between engines (see `agreement.explain`).

Each rule edits the RobotModel's joints, which both adapters read, and the description text
where an engine reads the feature from the file itself: MuJoCo's importer turns a <mimic> into
an equality, and PyBullet takes position limits from the URDF. (An MJCF file is loaded from
its path, so there only the joint values change.)
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np

from .engine import Feature
from .errors import InvalidArgument
from .model import RobotModel

__all__ = ["NEUTRALISABLE", "uses", "neutralised", "SWITCHED_OFF"]

# how each feature is switched off, in the words of a report ("... with friction off")
SWITCHED_OFF = {
    Feature.JOINT_FRICTION: "friction off",
    Feature.JOINT_DAMPING: "damping off",
    Feature.ARMATURE: "armature 0 in MuJoCo",
    Feature.EFFORT_LIMITS: "effort unclipped",
    Feature.MIMIC_JOINTS: "mimic joints free",
    Feature.POSITION_LIMITS: "position limits off",
}
NEUTRALISABLE = tuple(SWITCHED_OFF)


def uses(model: RobotModel, feature: Feature) -> bool:
    """True when the model has something for `feature` to act on."""
    feature = Feature(feature)
    if feature is Feature.JOINT_FRICTION:
        return bool(np.any(model.friction > 0))
    if feature is Feature.JOINT_DAMPING:
        return bool(np.any(model.damping > 0))
    if feature is Feature.ARMATURE:
        return bool(np.any(model.armature > 0))
    if feature is Feature.EFFORT_LIMITS:
        return bool(np.any(np.isfinite(model.effort_limits)))
    if feature is Feature.MIMIC_JOINTS:
        return any(j.mimic is not None for j in model.joints)
    if feature is Feature.POSITION_LIMITS:
        return bool(np.any(np.isfinite(model.lower) | np.isfinite(model.upper)))
    return False


def _edit_urdf(model: RobotModel, edit) -> str:
    if model.format != "urdf":
        return model.source_text
    root = ET.fromstring(model.source_text)
    movable = set(model.joint_names)
    for joint in root.findall("joint"):
        if joint.get("name") in movable:
            edit(joint)
    return ET.tostring(root, encoding="unicode")


def _no_mimic(joint) -> None:
    for mimic in joint.findall("mimic"):
        joint.remove(mimic)


def _no_limits(joint) -> None:
    if joint.get("type") == "revolute":
        joint.set("type", "continuous")
    elif joint.get("type") == "prismatic" and joint.find("limit") is not None:
        # lower > upper is Bullet's "no limit"; MuJoCo takes its limits from the model
        joint.find("limit").set("lower", "1")
        joint.find("limit").set("upper", "-1")


def neutralised(model: RobotModel, feature: Feature) -> RobotModel:
    """A copy of `model` with `feature` switched off in both engines."""
    feature = Feature(feature)
    if feature not in SWITCHED_OFF:
        raise InvalidArgument(f"feature {feature.value!r} cannot be switched off in a model; "
                              f"these can: {', '.join(f.value for f in NEUTRALISABLE)}")
    change, text = {}, model.source_text
    if feature is Feature.JOINT_FRICTION:
        change = {"friction": 0.0}
    elif feature is Feature.JOINT_DAMPING:
        change = {"damping": 0.0}
    elif feature is Feature.ARMATURE:
        change = {"armature": 0.0}
    elif feature is Feature.EFFORT_LIMITS:
        change = {"effort": float("inf")}
    elif feature is Feature.MIMIC_JOINTS:
        change = {"mimic": None}
        text = _edit_urdf(model, _no_mimic)
    elif feature is Feature.POSITION_LIMITS:
        change = {"lower": -float("inf"), "upper": float("inf")}
        text = _edit_urdf(model, _no_limits)
    joints = tuple(dataclasses.replace(j, **change) for j in model.joints)
    return dataclasses.replace(model, joints=joints, source_text=text)

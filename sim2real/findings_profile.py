"""The drive profile a diagnosis's findings imply: what of them a model file cannot hold
(delay, torque limits, the encoder side, a tilted mounting, the shape of a friction law)."""

from __future__ import annotations

import dataclasses

import numpy as np

from physics_bridge.drive_profile import DriveProfile, JointDrive

READING_SIDE = ("encoder_offset", "joint_elasticity", "backlash")


def _tilted_gravity(angle_x: float, angle_y: float) -> tuple:
    cx, sx, cy, sy = np.cos(angle_x), np.sin(angle_x), np.cos(angle_y), np.sin(angle_y)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return tuple(float(g) for g in (ry @ rx).T @ np.array([0.0, 0.0, -9.81]))


def profile_from_findings(findings, base: DriveProfile | None = None,
                          alignment: float | dict = 0.0, effects=None) -> DriveProfile:
    """`base` (a model's own profile, or None) with `findings` (JSON finding dicts; only those
    of `effects` when given) added. Without a delay finding, the sub-sample alignment the
    residual used becomes the delay: it is part of how this robot's logs line up. `alignment`
    is one shift for every joint, or one per joint (joint name -> s, as `gap` reports it):
    then the delay takes their median and each joint's `timing` the rest, so that the written
    profile lines the log up as the diagnosis did."""
    joints = dict(base.joints) if base else {}
    delay = base.delay if base else 0.0
    gravity = base.gravity if base else None

    def update(name, **changes):
        joints[name] = dataclasses.replace(joints.get(name, JointDrive()), **changes)

    delay_found = False
    for f in findings:
        if effects is not None and f["effect"] not in effects:
            continue
        p, j = f["params"], f["joint"]
        if f["effect"] == "actuation_delay":
            delay, delay_found = float(p["delay"]), True
        elif f["effect"] == "torque_saturation":
            update(j, torque_limit=float(p["limit"]))
        elif f["effect"] == "encoder_offset":
            update(j, encoder_offset=joints.get(j, JointDrive()).encoder_offset + p["offset"])
        elif f["effect"] == "joint_elasticity":
            update(j, compliance=float(p["compliance"]), compliance_lag=float(p["take_up_time"]))
        elif f["effect"] == "backlash":
            update(j, backlash=float(p["width"]), backlash_form=p["form"],
                   backlash_threshold=float(p["threshold"]), backlash_lead=float(p["lead"]),
                   backlash_take_up=float(p["take_up_time"]),
                   compliance=float(p.get("compliance", 0.0)))
        elif f["effect"] == "base_tilt":
            gravity = _tilted_gravity(p["angle_x"], p["angle_y"])
        elif f["effect"] == "joint_friction" and p.get("form") == "smooth":
            # a dry friction is the model file's own kind; a smooth law needs its shape here
            update(j, friction_coulomb_pos=float(p["coulomb_pos"]),
                   friction_coulomb_neg=float(p["coulomb_neg"]),
                   friction_velocity=float(p["transition_velocity"]))
    per_joint = alignment if isinstance(alignment, dict) else {}
    typical = float(np.median(list(per_joint.values()))) if per_joint else float(alignment)
    beyond = 0.0
    if delay_found:
        beyond = float(next(f["params"].get("beyond_alignment", 0.0) for f in findings
                            if f["effect"] == "actuation_delay"))
    else:
        # the sub-sample alignment the residual used is part of how this robot's log lines up
        delay = max(delay, typical)
    for name, shift in per_joint.items():
        timing = float(shift) + beyond - delay
        if abs(timing) > 1e-7:  # a joint that lines up with the delay needs no entry
            update(name, timing=timing)
    return DriveProfile(delay, gravity, joints)

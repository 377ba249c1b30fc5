"""The observation vector: its layout declared once, as typed fields, and the robot part.

Every entry of the observation belongs to an `ObsField` (name, size, unit, scale): the value
stored is the physical quantity divided by `scale`. The env's `obs_layout` is the robot part
(`robot_fields`) followed by the task's own fields; the observation size, the README table
(`python -m envs`), the robustness tests' position noise and the tests' slices are
all derived from it.

The end-effector orientation is the first two columns of its rotation matrix rather than a
quaternion: they are continuous and have no sign ambiguity (q and -q are the same orientation,
and the Panda's home pose sits at w = 0, where engines may pick either sign). The whole vector
is clipped to +-OBS_LIMIT and stored as float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physics_bridge.errors import InvalidArgument

VELOCITY_SCALE = 2.0  # [rad/s]
POSITION_SCALE = 1.0  # [m]
RELATIVE_SCALE = 0.25  # [m], for vectors between the end effector and a target or object
LINEAR_VELOCITY_SCALE = 0.5  # [m/s], for object and obstacle velocities
OBS_LIMIT = 10.0


@dataclass(frozen=True)
class ObsField:
    """size consecutive entries holding `name` in `unit`, divided by `scale`."""

    name: str
    size: int
    unit: str = ""       # "m", "rad/s", "m/s", "" for dimensionless
    scale: float = 1.0

    def __post_init__(self):
        if self.size < 1 or not self.scale > 0:
            raise InvalidArgument(f"observation field {self.name!r}: size must be >= 1 and "
                                  f"scale > 0, got {self.size}, {self.scale}")

    @property
    def scaling(self) -> str:
        if not self.unit:
            return "–"
        return f"/ {self.scale:g} {self.unit}"


@dataclass(frozen=True)
class ObsLayout:
    """The fields of an observation, in order."""

    fields: tuple[ObsField, ...]

    def __post_init__(self):
        names = [f.name for f in self.fields]
        if len(set(names)) != len(names):
            raise InvalidArgument(f"observation field names repeat: {names}")

    @property
    def size(self) -> int:
        return sum(f.size for f in self.fields)

    def slice(self, name: str) -> slice:
        """Where field `name` sits in the vector."""
        start = 0
        for f in self.fields:
            if f.name == name:
                return slice(start, start + f.size)
            start += f.size
        raise InvalidArgument(f"no observation field {name!r}; fields: "
                              f"{', '.join(f.name for f in self.fields)}")

    def indices(self, unit: str) -> tuple[np.ndarray, np.ndarray]:
        """(indices, scale) of every entry measured in `unit` (e.g. every position, 'm')."""
        idx, scale, start = [], [], 0
        for f in self.fields:
            if f.unit == unit:
                idx += range(start, start + f.size)
                scale += [f.scale] * f.size
            start += f.size
        return np.array(idx, dtype=int), np.array(scale, dtype=float)

    def markdown(self) -> str:
        """The layout as a markdown table (the README's)."""
        rows = ["| slice | content | scaling |", "|---|---|---|"]
        start = 0
        for f in self.fields:
            span = f"{start}" if f.size == 1 else f"{start}-{start + f.size - 1}"
            rows.append(f"| {span} | {f.name} | {f.scaling} |")
            start += f.size
        return "\n".join(rows)


def robot_fields(n_arm: int, with_gripper: bool) -> tuple[ObsField, ...]:
    """The robot part, for an arm with n_arm arm joints (gripper joints excluded)."""
    fields = (
        ObsField("sin q (arm joints)", n_arm),
        ObsField("cos q (arm joints)", n_arm),
        ObsField("dq (arm joints)", n_arm, "rad/s", VELOCITY_SCALE),
        ObsField("end-effector position (base frame)", 3, "m", POSITION_SCALE),
        ObsField("end-effector rotation: first two columns of R", 6),
    )
    if with_gripper:
        fields += (ObsField("gripper opening (0 closed .. 1 open)", 1),)
    return fields


def write_observation(out: np.ndarray, q_arm, dq_arm, ee_pos, ee_rot, gripper_opening=None,
                      task_values=()) -> None:
    """Write the whole observation into `out`: the robot part in the order of `robot_fields`,
    then the task's values. The trigonometry and the velocity scaling stay numpy calls (numpy's
    sin/cos need not round like the math module's); the rest is one assignment of plain floats,
    each the same single operation as the array code it replaces (x / scale, a copy)."""
    n = len(q_arm)
    np.sin(q_arm, out=out[:n])
    np.cos(q_arm, out=out[n:2 * n])
    np.divide(dq_arm, VELOCITY_SCALE, out=out[2 * n:3 * n])
    r = ee_rot.tolist()
    rest = [p / POSITION_SCALE for p in ee_pos.tolist()]
    rest += (r[0][0], r[1][0], r[2][0], r[0][1], r[1][1], r[2][1])  # the first two columns
    if gripper_opening is not None:
        rest.append(gripper_opening)
    out[3 * n:] = rest + list(task_values)


def finalize(obs: np.ndarray, scratch: np.ndarray | None = None) -> np.ndarray:
    """Clip to the observation space and cast to its dtype (a new array); `scratch`, a float64
    array of obs's shape, holds the clipped values instead of a temporary."""
    clipped = np.maximum(obs, -OBS_LIMIT, out=scratch)
    return np.minimum(clipped, OBS_LIMIT, out=clipped).astype(np.float32)

"""The observation vector shared by every task: its robot part, scales, and layout bookkeeping.

Layout of the robot part, for an arm with n arm joints (gripper joints excluded):

| slice            | content                                              | scaling                  |
|------------------|------------------------------------------------------|--------------------------|
| [0, n)           | sin(q_i) of the arm joints                           | none (in [-1, 1])        |
| [n, 2n)          | cos(q_i) of the arm joints                           | none (in [-1, 1])        |
| [2n, 3n)         | dq_i of the arm joints                               | / VELOCITY_SCALE (2 rad/s) |
| [3n, 3n+3)       | end-effector position in the base (world) frame      | / POSITION_SCALE (1 m)   |
| [3n+3, 3n+9)     | end-effector orientation: first two columns of R     | none (in [-1, 1])        |
| [3n+9]           | gripper opening, only when the task uses the gripper | 0 closed .. 1 fully open |

The rotation-matrix columns are used instead of a quaternion because they are continuous and
have no sign ambiguity (q and -q are the same orientation, and the Panda's home pose sits at
w = 0, where engines may pick either sign). Each task appends its own part, documented in its
class docstring. The whole vector is clipped to +-OBS_LIMIT and stored as float32.
"""

from __future__ import annotations

import math

import numpy as np

VELOCITY_SCALE = 2.0  # [rad/s]
POSITION_SCALE = 1.0  # [m]
RELATIVE_SCALE = 0.25  # [m], for vectors between the end effector and a target or object
LINEAR_VELOCITY_SCALE = 0.5  # [m/s], for object and obstacle velocities
OBS_LIMIT = 10.0


def quat_to_matrix(quat) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    # plain floats: arithmetic on numpy scalars costs several times more, on every step
    w, x, y, z = np.asarray(quat, dtype=float).tolist()
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def robot_observation(q_arm, dq_arm, ee_pos, ee_rot, gripper_opening=None) -> np.ndarray:
    """The robot part of the observation, in the layout of the module docstring."""
    parts = [np.sin(q_arm), np.cos(q_arm), np.asarray(dq_arm) / VELOCITY_SCALE,
             np.asarray(ee_pos) / POSITION_SCALE, ee_rot[:, 0], ee_rot[:, 1]]
    if gripper_opening is not None:
        parts.append([gripper_opening])
    return np.concatenate(parts)


def robot_observation_size(n_arm: int, with_gripper: bool) -> int:
    return 3 * n_arm + 9 + (1 if with_gripper else 0)


def finalize(obs: np.ndarray) -> np.ndarray:
    """Clip to the observation space and cast to its dtype."""
    return np.clip(obs, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)

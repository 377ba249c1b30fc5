"""Reach: move the end effector to a random target in the workspace."""

from __future__ import annotations

import math

import numpy as np

from . import observation as ob
from .core import BridgeEnv, StepResult, Task

SUCCESS_DISTANCE = 0.02  # [m]


class ReachTask(Task):
    """Target sampling, observation and scoring of Reach."""

    name = "Reach"
    max_episode_steps = 50  # 2 s at 25 Hz
    obs_fields = (
        ob.ObsField("goal - end effector", 3, "m", ob.RELATIVE_SCALE),
        ob.ObsField("goal position (base frame)", 3, "m", ob.POSITION_SCALE),
    )

    def __init__(self):
        self.goal = np.zeros(3)

    def doubts(self, robot) -> list[str]:
        # a box whose half-diagonal is within twice the success radius puts many goals within
        # reach of the start: success there says little (a model whose joints cannot move, or
        # a very small arm, gets such a box derived)
        half = float(np.linalg.norm(robot.goal_half_extent))
        if half >= 2 * SUCCESS_DISTANCE:
            return []
        return [f"the goal region is {2 * half * 100:.1f} cm across (half extents "
                f"{', '.join(f'{100 * h:.1f}' for h in robot.goal_half_extent)} cm), against a "
                f"{100 * SUCCESS_DISTANCE:.0f} cm success radius: many goals are reached at the "
                "start, so success measures little. Check the joint ranges and the reach in the "
                "model (`physics-bridge check`), or set goal_half_extent"]

    @staticmethod
    def sample_goal(env: BridgeEnv, rng: np.random.Generator) -> np.ndarray:
        """A target drawn uniformly in the robot's goal box (RobotSpec.goal_centre and
        goal_half_extent: positions its end effector reaches)."""
        half = np.array(env.robot.goal_half_extent, dtype=float)
        return np.array(env.robot.goal_centre, dtype=float) + rng.uniform(-half, half)

    def reset(self, env: BridgeEnv, rng: np.random.Generator) -> None:
        self.goal = self.sample_goal(env, rng)

    def observation(self, env: BridgeEnv) -> np.ndarray:
        pos, _ = env.ee_pose()
        return np.concatenate([(self.goal - pos) / ob.RELATIVE_SCALE,
                               self.goal / ob.POSITION_SCALE])

    def observation_values(self, env: BridgeEnv) -> list:
        # observation()'s entries as plain floats, with the same operation on each
        pos, goal = env.ee_pose()[0].tolist(), self.goal.tolist()
        return ([(g - p) / ob.RELATIVE_SCALE for g, p in zip(goal, pos)]
                + [g / ob.POSITION_SCALE for g in goal])

    def evaluate(self, env: BridgeEnv) -> StepResult:
        pos, _ = env.ee_pose()
        d = self.goal - pos
        distance = math.sqrt(d.dot(d))  # what np.linalg.norm computes, without its wrapper
        success = distance < SUCCESS_DISTANCE
        return StepResult(distance=distance, success=success, terminated=success,
                          info={"goal": self.goal.copy()})


class ReachEnv(BridgeEnv):
    """Reach a random target with the end effector; success within 2 cm ends the episode.

    Observation (float32, clipped to +-10): the robot part documented in `envs.observation`
    (for the Panda: 7 sin q, 7 cos q, 7 dq / 2 rad/s, EE position / 1 m, 6 EE rotation-matrix
    entries = 30 values), then goal - EE / 0.25 m (3) and the goal position / 1 m (3); 36 in all.
    Action: 7 joint-position deltas of up to 0.05 rad (joint_delta), or an EE displacement of up
    to 5 cm per step (ee_delta, 3 values). The fingers stay open.
    Reward: dense -distance [m], or sparse -1 until success. Time limit: 50 steps (2 s).
    """

    task_class = ReachTask

    def __init__(self, backend: str = "mujoco", robot="panda",
                 control: str = "joint_delta", reward: str = "dense",
                 render_mode: str | None = None, randomize=None, **kwargs):
        super().__init__(self.task_class(), backend=backend, robot=robot, control=control,
                         reward=reward, render_mode=render_mode, randomize=randomize, **kwargs)

    @property
    def goal(self) -> np.ndarray:
        return self.task.goal

"""Pick: grasp a 5 cm, 100 g cube from the ground and hold it 10 cm up for 0.5 s."""

from __future__ import annotations

import math

import numpy as np

import physics_bridge as pb
from physics_bridge.frames import quat_to_matrix

from . import observation as ob
from .core import BridgeEnv, StepResult, Task

CUBE = "cube"
CUBE_SIZE = 0.05  # [m]
CUBE_MASS = 0.1  # [kg]
CUBE_FRICTION = 1.0
# Cube centres are drawn uniformly in a box on the ground, yaw 0 (aligned with the hand): the
# robot's RobotSpec.cube_region, or else the footprint of its goal box, at most this large [m].
CUBE_HALF_EXTENT = np.array([0.1, 0.15])
LIFT_HEIGHT = 0.10  # [m] above the resting height
HOLD_TIME = 0.5  # [s]
# A drop: the cube was lifted at least CARRIED [m] in a grasp, then fell back below LANDED [m]
CARRIED, LANDED = 0.02, 0.01


class PickTask(Task):
    """Cube placement, observation and scoring of Pick."""

    name = "Pick"
    max_episode_steps = 100  # 4 s at 25 Hz
    uses_gripper = True
    outcome_flags = ("dropped",)
    cube_name = CUBE
    obs_fields = (
        ob.ObsField("cube - end effector", 3, "m", ob.RELATIVE_SCALE),
        ob.ObsField("cube position (base frame)", 3, "m", ob.POSITION_SCALE),
        ob.ObsField("cube rotation: first two columns of R", 6),
        ob.ObsField("cube linear velocity", 3, "m/s", ob.LINEAR_VELOCITY_SCALE),
        ob.ObsField("lift goal - cube", 3, "m", ob.RELATIVE_SCALE),
    )

    def __init__(self):
        self.rest_position = np.array([0.5, 0.0, CUBE_SIZE / 2])
        self.held_steps = 0
        self.hold_steps_needed = 1
        self.carried = self.dropped = False

    @property
    def goal(self) -> np.ndarray:
        return self.rest_position + np.array([0.0, 0.0, LIFT_HEIGHT])

    def objects(self, robot):
        return [pb.Box(CUBE, mass=CUBE_MASS, position=tuple(self.rest_position),
                       friction=CUBE_FRICTION, size=(CUBE_SIZE,) * 3, rgba=(0.9, 0.2, 0.2, 1.0))]

    @staticmethod
    def cube_region(robot) -> tuple[np.ndarray, np.ndarray]:
        if robot.cube_region:
            centre, half = robot.cube_region
            return np.array(centre, dtype=float), np.array(half, dtype=float)
        half = np.minimum(np.array(robot.goal_half_extent[:2], dtype=float), CUBE_HALF_EXTENT)
        return np.array(robot.goal_centre[:2], dtype=float), half

    def reset(self, env: BridgeEnv, rng: np.random.Generator) -> None:
        centre, half = self.cube_region(env.robot)
        xy = centre + rng.uniform(-half, half)
        self.rest_position = np.array([xy[0], xy[1], CUBE_SIZE / 2])
        env.engine.set_object_pose(CUBE, self.rest_position, (1.0, 0.0, 0.0, 0.0))
        self.held_steps = 0
        self.hold_steps_needed = int(np.ceil(HOLD_TIME / env.dt_control - 1e-9))
        self.carried = self.dropped = False

    def cube_pose(self, env: BridgeEnv) -> pb.Pose:
        """The cube's pose, read once per control step."""
        return env.cached("cube_pose", lambda: env.engine.object_pose(CUBE))

    def observation(self, env: BridgeEnv) -> np.ndarray:
        pos, _ = env.ee_pose()
        cube = env.engine.object_pose(CUBE)
        rot = quat_to_matrix(cube.quaternion)
        vel, _ = env.engine.object_velocity(CUBE)
        return np.concatenate([(cube.position - pos) / ob.RELATIVE_SCALE,
                               cube.position / ob.POSITION_SCALE, rot[:, 0], rot[:, 1],
                               vel / ob.LINEAR_VELOCITY_SCALE,
                               (self.goal - cube.position) / ob.RELATIVE_SCALE])

    def observation_values(self, env: BridgeEnv) -> list:
        # observation()'s entries as plain floats, with the same operation on each
        rel = ob.RELATIVE_SCALE
        pos = env.ee_pose()[0].tolist()
        cube = self.cube_pose(env)
        c, rot = cube.position.tolist(), quat_to_matrix(cube.quaternion).T[:2].ravel().tolist()
        vel = env.engine.object_velocity(CUBE)[0].tolist()
        rest = self.rest_position.tolist()
        goal = [rest[0] + 0.0, rest[1] + 0.0, rest[2] + LIFT_HEIGHT]  # what `goal` adds
        return ([(a - p) / rel for a, p in zip(c, pos)] + [a / ob.POSITION_SCALE for a in c]
                + rot + [v / ob.LINEAR_VELOCITY_SCALE for v in vel]
                + [(g - a) / rel for g, a in zip(goal, c)])

    def evaluate(self, env: BridgeEnv) -> StepResult:
        pos, _ = env.ee_pose()
        cube = self.cube_pose(env).position
        touching = env.robot_touches(CUBE)
        grasped = set(env.robot.finger_links) <= touching
        lift = float(cube[2] - self.rest_position[2])
        if env.steps == 0:
            self.held_steps = 0
        elif lift >= LIFT_HEIGHT:
            self.held_steps += 1
        else:
            self.held_steps = 0
        success = self.held_steps >= self.hold_steps_needed
        self.carried = self.carried or (grasped and lift >= CARRIED)
        self.dropped = self.dropped or (self.carried and lift < LANDED)
        # sqrt(d.dot(d)) is what np.linalg.norm computes, without its wrapper
        to_goal = self.goal - cube
        to_goal = math.sqrt(to_goal.dot(to_goal))
        reach = cube - pos
        reach = math.sqrt(reach.dot(reach))
        return StepResult(distance=to_goal, success=success, terminated=success,
                          shaped_distance=reach + to_goal,
                          info={"cube_contact": bool(touching), "grasped": bool(grasped),
                                "lift": lift, "dropped": self.dropped,
                                "held_time": self.held_steps * env.dt_control})


class PickEnv(BridgeEnv):
    """Pick up a 5 cm, 100 g cube from the ground, lift it 10 cm and hold it there for 0.5 s.

    Observation (float32, clipped to +-10): the robot part of `envs.observation` with the
    gripper opening (31 values for the Panda), then cube - EE / 0.25 m (3), cube position / 1 m
    (3), cube rotation-matrix columns (6), cube velocity / 0.5 m/s (3) and lift goal - cube /
    0.25 m (3); 49 in all.
    Action: 7 joint deltas (or 3 EE deltas) plus one gripper command, -1 closed .. 1 open.
    Reward: dense -(|cube - EE| + |goal - cube|) [m], or sparse -1 until success.
    Success (ends the episode): the cube has been >= 10 cm above its resting height for
    0.5 s (13 control steps). Time limit: 100 steps (4 s). Needs a robot with a gripper.
    """

    task_class = PickTask

    def __init__(self, backend: str = "mujoco", robot="panda",
                 control: str = "joint_delta", reward: str = "dense",
                 render_mode: str | None = None, randomize=None, **kwargs):
        super().__init__(self.task_class(), backend=backend, robot=robot, control=control,
                         reward=reward, render_mode=render_mode, randomize=randomize, **kwargs)

"""ReachAvoid: reach a target while a kinematic ball crosses the workspace on a random path."""

from __future__ import annotations

import numpy as np

import physics_bridge as pb

from . import observation as ob
from .core import BridgeEnv, StepResult
from .reach import ReachTask, SUCCESS_DISTANCE

OBSTACLE = "obstacle"
OBSTACLE_RADIUS = 0.05  # [m]
SPEED_RANGE = (0.15, 0.35)  # [m/s]
CROSSING_TIME_RANGE = (0.4, 1.4)  # [s] when the ball passes its crossing point
MIN_HEIGHT = OBSTACLE_RADIUS + 0.03  # [m] the ball never touches the ground
COLLISION_PENALTY = -10.0
# [m] from the ball's surface to every link origin of the robot over the first START_STEPS
# steps: link origins sit up to ~12 cm from the surfaces of the Panda's links
START_CLEARANCE = 0.15
START_STEPS = 3
MAX_PATH_DRAWS = 50


class ReachAvoidTask(ReachTask):
    """A Reach target plus a static (mass 0) ball moved along a line every control step.

    The path is a straight line at constant speed through a crossing point drawn on the
    segment between the end effector's home position and the goal, in a random horizontal
    direction, so the ball cuts the direct route at a random time.
    """

    name = "ReachAvoid"
    max_episode_steps = 75  # 3 s at 25 Hz
    obs_fields = ReachTask.obs_fields + (
        ob.ObsField("obstacle - end effector", 3, "m", ob.RELATIVE_SCALE),
        ob.ObsField("obstacle velocity", 3, "m/s", ob.LINEAR_VELOCITY_SCALE),
        ob.ObsField("obstacle clearance to the arm", 1, "m", ob.RELATIVE_SCALE),
    )

    def __init__(self):
        super().__init__()
        self.crossing = np.array([0.4, 0.0, 0.4])
        self.velocity = np.zeros(3)
        self.crossing_time = 1.0
        self.collided = False

    def objects(self, robot):
        return [pb.Sphere(OBSTACLE, mass=0.0, position=(2.0, 2.0, 2.0), radius=OBSTACLE_RADIUS,
                          rgba=(0.2, 0.4, 0.9, 1.0))]

    def obstacle_position(self, t: float) -> np.ndarray:
        pos = self.crossing + self.velocity * (t - self.crossing_time)
        pos[2] = max(pos[2], MIN_HEIGHT)
        return pos

    def reset(self, env: BridgeEnv, rng: np.random.Generator) -> None:
        super().reset(env, rng)
        start, _ = env.ee_pose()
        links = [env.engine.link_pose(n).position for n in env.engine.link_names]
        # A path whose start lies inside the arm would drop the static ball into a link at the
        # first step: the contact solver then throws the arm away (and the run diverges). Draw
        # again until the ball starts clear; the draws stay on the seeded stream.
        for _ in range(MAX_PATH_DRAWS):
            frac = rng.uniform(0.3, 0.7)
            self.crossing = start + frac * (self.goal - start) + rng.uniform(-0.03, 0.03, size=3)
            angle = rng.uniform(0.0, 2.0 * np.pi)
            speed = rng.uniform(*SPEED_RANGE)
            self.velocity = speed * np.array([np.cos(angle), np.sin(angle), 0.0])
            self.crossing_time = rng.uniform(*CROSSING_TIME_RANGE)
            early = [self.obstacle_position(k * env.dt_control) for k in range(START_STEPS + 1)]
            if min(np.linalg.norm(p - b) for p in links for b in early) - OBSTACLE_RADIUS \
                    > START_CLEARANCE:
                break
        self.collided = False
        env.engine.set_object_pose(OBSTACLE, self.obstacle_position(0.0))

    def before_physics(self, env: BridgeEnv) -> None:
        # the ball sits where it will be at the end of the control step
        env.engine.set_object_pose(OBSTACLE, self.obstacle_position((env.steps + 1)
                                                                     * env.dt_control))

    def clearance(self, env: BridgeEnv) -> float:
        """Distance [m] from the ball's surface to the nearest arm link origin or the EE."""
        return env.cached("obstacle_clearance", lambda: self._clearance(env))

    def _clearance(self, env: BridgeEnv) -> float:
        centre = env.engine.object_pose(OBSTACLE).position
        links = env.robot.clearance_links or (env.robot.ee_link,)
        positions = np.array([env.engine.link_pose(n).position for n in links])
        return float(np.sqrt(((positions - centre) ** 2).sum(axis=1).min())) - OBSTACLE_RADIUS

    def observation(self, env: BridgeEnv) -> np.ndarray:
        pos, _ = env.ee_pose()
        centre = env.engine.object_pose(OBSTACLE).position
        return np.concatenate([super().observation(env),
                               (centre - pos) / ob.RELATIVE_SCALE,
                               self.velocity / ob.LINEAR_VELOCITY_SCALE,
                               [self.clearance(env) / ob.RELATIVE_SCALE]])

    def evaluate(self, env: BridgeEnv) -> StepResult:
        pos, _ = env.ee_pose()
        distance = float(np.linalg.norm(self.goal - pos))
        contact = bool(env.robot_contacts_with(OBSTACLE))
        self.collided = self.collided or (contact and env.steps > 0)
        success = distance < SUCCESS_DISTANCE and not self.collided
        return StepResult(distance=distance, success=success,
                          terminated=success or self.collided,
                          penalty=COLLISION_PENALTY if contact and env.steps > 0 else 0.0,
                          info={"goal": self.goal.copy(), "obstacle_contact": contact,
                                "clearance": self.clearance(env)})


class ReachAvoidEnv(BridgeEnv):
    """Reach a random target (2 cm) while a 5 cm-radius ball crosses the direct route.

    Observation (float32, clipped to +-10): Reach's 36 values (robot part, goal - EE, goal),
    then obstacle - EE / 0.25 m (3), obstacle velocity / 0.5 m/s (3) and the clearance between
    the ball's surface and the nearest arm link origin / 0.25 m (1); 43 in all for the Panda.
    Action and reward as Reach; robot-obstacle contact ends the episode with a -10 penalty.
    Success (ends the episode): the target reached with no contact. Time limit: 75 steps (3 s).
    The ball is static (mass 0) and moved kinematically with set_object_pose every step.
    """

    task_class = ReachAvoidTask

    def __init__(self, backend: str = "mujoco", robot="panda",
                 control: str = "joint_delta", reward: str = "dense",
                 render_mode: str | None = None, randomize=None, **kwargs):
        super().__init__(self.task_class(), backend=backend, robot=robot, control=control,
                         reward=reward, render_mode=render_mode, randomize=randomize, **kwargs)

    @property
    def goal(self) -> np.ndarray:
        return self.task.goal

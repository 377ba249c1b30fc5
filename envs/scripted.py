"""A scripted (not learned) IK controller for the tasks: the feasibility reference.

It reads the end-effector pose and the engine Jacobian through the env's physics_bridge engine,
solves damped least squares for the joint step that moves the end effector towards a waypoint
while holding the top-down home orientation, and sends that step as a `joint_delta` action.
Pick runs a small state machine: above the cube, down, close, lift, hold.

Command line: `python examples/scripted_controller.py --env Pick --backend pybullet`.
"""

from __future__ import annotations

import numpy as np

from .core import damped_least_squares, orientation_error
from .registration import make

POSITION_GAIN = 0.5  # fraction of the remaining EE error asked for per control step
MAX_EE_STEP = 0.04  # [m] per control step


class IKController:
    """Joint-delta actions that drive the end effector to waypoints (one episode at a time)."""

    def __init__(self, env):
        self.env = env.unwrapped
        self.phase = "approach"
        self.timer = 0

    def reset(self):
        self.phase = "approach"
        self.timer = 0

    def _joint_action(self, target: np.ndarray, hold_orientation: bool) -> np.ndarray:
        env = self.env
        pos, rot = env.ee_pose()
        err = POSITION_GAIN * (target - pos)
        norm = np.linalg.norm(err)
        if norm > MAX_EE_STEP:
            err *= MAX_EE_STEP / norm
        jac = env.engine.jacobian(env.robot.ee_link, env.state.q)[:, env.arm_index]
        if hold_orientation:
            err = np.concatenate([err, 0.5 * orientation_error(rot, env.home_rot)])
        else:
            jac = jac[:3]
        dq = damped_least_squares(jac, err, damping=0.02) / env.robot.joint_delta
        # scale the whole step, not each joint, so the end effector keeps its direction
        return dq / max(1.0, float(np.max(np.abs(dq))))

    def act(self) -> np.ndarray:
        task = self.env.task
        if task.name == "Pick":
            return self._pick()
        if task.name == "ReachAvoid":
            return self._joint_action(self._avoiding_waypoint(), hold_orientation=True)
        # A top-down hand keeps the Panda's elbow and wrist well conditioned for low targets;
        # the iiwa's wrist limit (2.09 rad) makes the same constraint infeasible there, and an
        # arm without a redundant joint cannot hold it over its whole goal region.
        robot = self.env.robot
        return self._joint_action(task.goal, hold_orientation=robot.has_gripper
                                  and self.env.n_arm >= 7)

    def _avoiding_waypoint(self) -> np.ndarray:
        """The goal, pushed away from each ball (the moving one where it will be two steps on)
        that comes within 20 cm of the hand."""
        env, task = self.env, self.env.task
        pos, _ = env.ee_pose()
        ball = env.engine.object_pose("obstacle").position + task.velocity * 2 * env.dt_control
        target = task.goal.copy()
        for centre in (ball, task.post):
            away = pos - centre
            gap = np.linalg.norm(away)
            if gap < 0.20:
                target = pos + (target - pos) * 0.3 + away / gap * 0.06
        return target

    def _pick(self) -> np.ndarray:
        env, task = self.env, self.env.task
        cube = env.engine.object_pose(task.cube_name).position
        pos, _ = env.ee_pose()
        grip = 1.0
        self.timer += 1
        if self.phase == "approach":
            target = cube + np.array([0.0, 0.0, 0.10])
            if np.linalg.norm(target - pos) < 0.01:
                self.phase, self.timer = "descend", 0
        elif self.phase == "descend":
            target = cube + np.array([0.0, 0.0, 0.0])
            if np.linalg.norm(target - pos) < 0.008 or self.timer > 25:
                self.phase, self.timer = "close", 0
        elif self.phase == "close":
            target, grip = task.rest_position.copy(), -1.0
            if self.timer >= 8:
                self.phase, self.timer = "lift", 0
        else:
            target, grip = task.rest_position + np.array([0.0, 0.0, 0.16]), -1.0
            target[:2] = task.rest_position[:2]
        return np.append(self._joint_action(target, hold_orientation=True), grip)


def final_infos(env, controller, seeds) -> list[dict]:
    """Run `controller` (anything with reset() and act()) for one episode per seed; the info
    of each episode's last step."""
    infos = []
    for seed in seeds:
        env.reset(seed=int(seed))
        controller.reset()
        while True:
            _, _, terminated, truncated, info = env.step(controller.act())
            if terminated or truncated:
                break
        infos.append(info)
    return infos


def run(name: str, backend: str, episodes: int, seed: int = 0, robot="panda",
        **env_kwargs) -> float:
    """Success rate of the scripted controller over `episodes` seeds (seed, seed+1, ...);
    `robot` is a bundled name, a RobotSpec or a model file."""
    env = make(name, backend=backend, robot=robot, **env_kwargs)
    try:
        infos = final_infos(env, IKController(env), range(seed, seed + episodes))
    finally:
        env.close()
    return sum(bool(i["is_success"]) for i in infos) / episodes

"""The thin core every task shares: it composes a robot, a task and a physics_bridge engine.

Nothing here (or in any task) is engine-specific: the engine is built with
`physics_bridge.make_engine` and driven only through its interface, so a policy trained in one
backend runs unchanged in the other.

A control step: clip the action to [-1, 1], delay it by the latency in control steps (domain
randomisation), map it to joint-position targets (joint deltas, or end-effector deltas through
damped least squares on the engine's Jacobian), hold them with `apply_pd_control` (gravity
compensated) for `substeps` physics steps of `dt`, then observe and score.
"""

from __future__ import annotations

import abc
import dataclasses
import logging
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import physics_bridge as pb
from physics_bridge import InvalidArgument
from physics_bridge.engine import GROUND
from physics_bridge.frames import quat_to_matrix
from physics_bridge.robots import RobotSpec, robot_spec

from . import observation as ob
from . import randomization as rz

log = logging.getLogger(__name__)
_DOUBTS_SAID: set = set()  # (task, robot file, doubt) already logged in this process

CONTROLS = ("joint_delta", "ee_delta")
REWARDS = ("dense", "sparse")
EE_STEP = 0.05  # [m] largest end-effector displacement one ee_delta action asks for
DLS_DAMPING = 0.05  # damped least squares lambda
ORIENTATION_GAIN = 0.5  # fraction of the orientation error corrected per ee_delta step
# The PD target integrates the actions but may lead the measured joints by at most this much
# [rad]: without the bound a blocked arm would wind the target up without limit.
TARGET_LEAD = 0.15


def damped_least_squares(jac: np.ndarray, err: np.ndarray, damping: float = DLS_DAMPING):
    """dq = J^T (J J^T + damping^2 I)^-1 err: the joint step that best moves the frame by err."""
    jjt = jac @ jac.T
    return jac.T @ np.linalg.solve(jjt + damping**2 * np.eye(jjt.shape[0]), err)


def orientation_error(rot: np.ndarray, rot_des: np.ndarray) -> np.ndarray:
    """Small-angle rotation vector [rad] that takes rot to rot_des, in the world frame."""
    return 0.5 * sum(np.cross(rot[:, i], rot_des[:, i]) for i in range(3))


RESET_OPTIONS = ("joint_spread",)


def _reset_spread(options) -> float:
    """The `joint_spread` reset option [rad], checked: options is None or a dict of known keys."""
    if options is None:
        return 0.0
    if not isinstance(options, dict):
        raise InvalidArgument(f"reset options must be a dict such as {{'joint_spread': 0.15}}, "
                              f"got {type(options).__name__} {options!r}")
    unknown = sorted(str(k) for k in options if k not in RESET_OPTIONS)
    if unknown:
        raise InvalidArgument(f"unknown reset option(s) {unknown}; valid: "
                              f"{', '.join(RESET_OPTIONS)}")
    spread = options.get("joint_spread", 0.0)
    if isinstance(spread, bool) or not isinstance(spread, (int, float, np.integer, np.floating)) \
            or not (np.isfinite(spread) and 0 <= spread <= np.pi):
        raise InvalidArgument(f"reset option joint_spread must be a number of radians in "
                              f"[0, pi], got {spread!r}")
    return float(spread)


@dataclass
class StepResult:
    """What a task reports after a control step."""

    distance: float
    success: bool
    terminated: bool = False
    penalty: float = 0.0  # added to the reward (for example on a forbidden contact)
    shaped_distance: float | None = None  # what the dense reward negates, if not `distance`
    info: dict = field(default_factory=dict)


class Task(abc.ABC):
    """What differs between tasks: scene objects, goal sampling, task observation, scoring."""

    name: str = ""
    max_episode_steps: int = 50
    uses_gripper: bool = False
    # the task part of the observation, after the robot part (envs.observation)
    obs_fields: tuple = ()
    # dense reward: minus this times the mean squared change of the commanded action, for
    # smooth joint motion (0: no penalty)
    action_rate_weight: float = 0.0
    # info keys holding whether something went wrong in the episode so far (a collision, a
    # dropped object); validation reports the share of episodes that end with each one set
    outcome_flags: tuple = ()

    def objects(self, robot: RobotSpec) -> list[pb.SceneObject]:
        return []

    def doubts(self, robot: RobotSpec) -> list[str]:
        """What makes this task on `robot` less than it looks (logged once per robot file when
        an env is built): e.g. a goal region no larger than the success radius."""
        return []

    @abc.abstractmethod
    def reset(self, env: "BridgeEnv", rng: np.random.Generator) -> None: ...

    def before_physics(self, env: "BridgeEnv") -> None:
        """Called before every control step's substeps (moves kinematic obstacles)."""

    @abc.abstractmethod
    def observation(self, env: "BridgeEnv") -> np.ndarray: ...

    def observation_values(self, env: "BridgeEnv"):
        """What the env writes after the robot part every step: `observation`'s values (an
        array or a list of floats). A task may compute them more cheaply, as plain floats with
        the same operation on each entry; tests/test_env_fast_path.py compares the two bitwise."""
        return self.observation(env)

    @abc.abstractmethod
    def evaluate(self, env: "BridgeEnv") -> StepResult: ...


def _contiguous(idx: np.ndarray):
    """A slice when the indices are contiguous: slicing a small array costs far less than
    fancy indexing, and the per-step code indexes joints several times."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _gripper_targets(model, gripper_idx: np.ndarray):
    """value -> per-gripper-joint targets: the leaders at value, each mimic follower where its
    leader puts it (the Panda's second finger follows the first one to one)."""
    names = model.joint_names
    rule = []
    for i in gripper_idx:
        mimic = model.joints[i].mimic
        leader = names.index(mimic[0]) if mimic is not None and mimic[0] in names else None
        rule.append((1.0, 0.0) if leader is None or leader not in gripper_idx
                    else (mimic[1], mimic[2]))
    mult, offset = (np.array(v, dtype=float) for v in zip(*rule)) if rule else (0.0, 0.0)

    def targets(value: float) -> np.ndarray:
        return mult * value + offset
    return targets


class BridgeEnv(gym.Env):
    """A Gymnasium env made of a robot, a task and a physics_bridge engine (see module doc)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, task: Task, backend: str = "mujoco", robot="panda",
                 control: str = "joint_delta", reward: str = "dense",
                 render_mode: str | None = None, randomize=None, dt: float = 0.002,
                 substeps: int = 20, render_size: tuple = (320, 240),
                 robot_options: dict | None = None):
        pb.engine_class(backend)  # an unknown or missing engine fails here, naming the installed
        if control not in CONTROLS:
            raise InvalidArgument(f"unknown control {control!r}; valid: {', '.join(CONTROLS)}")
        if reward not in REWARDS:
            raise InvalidArgument(f"unknown reward {reward!r}; valid: {', '.join(REWARDS)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InvalidArgument(f"unknown render_mode {render_mode!r}; valid: None, "
                                  f"{', '.join(self.metadata['render_modes'])}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) \
                or substeps < 1:
            raise InvalidArgument(f"substeps must be a whole number >= 1, got {substeps!r}")
        self.task = task
        # a bundled name, a RobotSpec, or a model file whose spec is derived (and cached);
        # robot_options override any RobotSpec field (ee_link=, gripper_joints=, home=, ...)
        self.robot = robot_spec(robot, dt=dt, **(robot_options or {}))
        if task.uses_gripper and not self.robot.has_gripper:
            raise InvalidArgument(f"task {task.name!r} needs a gripper; robot "
                                  f"{self.robot.name!r} has none (use robot='panda', or name "
                                  "the finger joints with robot_options={'gripper_joints': ...})")
        for doubt in task.doubts(self.robot):
            if (task.name, self.robot.file, doubt) not in _DOUBTS_SAID:  # not once per env
                _DOUBTS_SAID.add((task.name, self.robot.file, doubt))
                log.warning("%s on %s: %s", task.name, self.robot.name, doubt)
        self.backend, self.control, self.reward_type = backend, control, reward
        self.render_mode = render_mode
        try:
            size = tuple(render_size)
        except TypeError:
            size = ()
        if len(size) != 2 or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                                     and 16 <= v <= 2048 for v in size):
            raise InvalidArgument(f"render_size must be (width, height) in whole pixels, "
                                  f"16..2048 each, got {render_size!r}")
        self.render_size = tuple(int(v) for v in size)
        self.substeps = int(substeps)
        self.randomization = rz.Randomization.from_arg(randomize)
        self.engine = pb.make_engine(backend, self.robot.path, objects=task.objects(self.robot),
                                     dt=dt, ground=True, self_collision=False,
                                     home=list(self.robot.start))
        self.dt_control = dt * self.substeps
        eng = self.engine
        self._arm = np.array([eng.joint_names.index(j) for j in self.robot.arm_joints],
                             dtype=int)
        self.n_arm = int(self._arm.size)
        self.arm_index = self._arm.copy()  # the arm joints' positions in the engine's order
        self.home = np.array(self.robot.start, dtype=float)
        self.lower = np.array(eng.model.lower, dtype=float)
        self.upper = np.array(eng.model.upper, dtype=float)
        self._gripper_idx = np.array([eng.joint_names.index(j) for j in self.robot.gripper_joints],
                                     dtype=int)
        self._gripper_targets = _gripper_targets(eng.model, self._gripper_idx)
        kp, kd = self.robot.gains()
        self.nominal = rz.Nominal(
            # the fixed root link is left out: its mass does not act on anything, and PyBullet
            # reports 0 kg for a fixed base where MuJoCo reports the URDF mass
            link_masses={n: eng.link_mass(n) for n in eng.link_names
                         if n != eng.model.root_link and eng.link_mass(n) > 0},
            frictions={n: 1.0 for n in eng.link_names} | {o.name: o.friction
                                                          for o in eng.objects.values()},
            joint_damping=np.array(eng.model.damping, dtype=float),
            joint_friction=np.array(eng.model.friction, dtype=float),
            kp=kp, kd=kd)
        self.params = self.nominal.as_sample()
        self._randomized_last = False
        eng.reset()
        self.home_rot = quat_to_matrix(eng.link_pose(self.robot.ee_link).quaternion)

        n_act = (self.n_arm if control == "joint_delta" else 3) + (1 if task.uses_gripper else 0)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        self.obs_layout = ob.ObsLayout(ob.robot_fields(self.n_arm, task.uses_gripper)
                                       + tuple(task.obs_fields))
        self.observation_space = gym.spaces.Box(-ob.OBS_LIMIT, ob.OBS_LIMIT,
                                                (self.obs_layout.size,), dtype=np.float32)
        self.max_episode_steps = task.max_episode_steps
        self._queue: deque = deque()
        self._q_ref = self.home.copy()
        self._cache: dict = {}
        self.steps = 0
        self.state = None
        self._contacts = None
        self._link_set = frozenset(eng.link_names)
        self._arm_ix, self._grip_ix = _contiguous(self._arm), _contiguous(self._gripper_idx)
        self._obs_buf = np.zeros(self.obs_layout.size)
        # the per-step joint arithmetic on plain floats (_joint_delta_targets)
        self._plain_joint_delta = control == "joint_delta" and type(self.robot.joint_delta) in (
            int, float)
        self._arm_list, self._grip_list = self._arm.tolist(), self._gripper_idx.tolist()
        self._obs_scratch = np.zeros(self.obs_layout.size)
        # info flags that only reports read (ground_contact) cost a contact query per step;
        # training's vector env turns them off (training.vec)
        self.report_info = True

    # ----- state the tasks read -------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        return self.state.q

    @property
    def pending_actions(self) -> tuple[np.ndarray, ...]:
        """The clipped actions waiting in the latency queue, oldest first: the next step
        applies the first of them (empty without latency). A controller that knows them can
        plan for the state they lead to."""
        return tuple(self._queue)

    @property
    def last_action(self) -> np.ndarray:
        """The clipped action the previous step received (zeros after reset), which the
        action-change charge compares against; one step late it is the action still queued.
        The env's own array: read it, do not write it."""
        return self._last_action

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position [m] and rotation matrix (cached until the state changes)."""
        pose = self._cache.get("ee_pose")  # `cached` spelt out: read several times a step
        if pose is None:
            pose = self._cache["ee_pose"] = self._read_ee_pose()
        return pose

    def _read_ee_pose(self):
        pose = self.engine.link_pose(self.robot.ee_link)
        return pose.position, quat_to_matrix(pose.quaternion)

    def cached(self, key: str, compute):
        """A value computed once per physics state: the cache is cleared whenever the engine
        steps or the scene is changed by reset."""
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    def gripper_opening(self) -> float:
        """Mean finger travel as a fraction of its range: 0 closed, 1 fully open."""
        lo, hi = self.robot.gripper_range
        # np.add.reduce(x) / n is what np.mean computes, without its wrapper
        fingers = self.state.q[self._grip_ix]
        return float((np.add.reduce(fingers) / fingers.size - lo) / (hi - lo))

    def contacts(self) -> list[pb.Contact]:
        """Every contact of the scene at the current state (cached for the control step)."""
        if self._contacts is None:
            self._contacts = self.engine.contact_forces()
        return self._contacts

    def robot_contacts_with(self, body: str) -> list[pb.Contact]:
        """Contacts between a robot link and `body` (an object name or 'ground')."""
        links = self._link_set
        out = []
        for c in self.contacts():
            if c.body_a == body and c.body_b in links or c.body_b == body and c.body_a in links:
                out.append(c)
        return out

    def robot_touches(self, body: str) -> frozenset:
        """The robot links in contact with `body` (an object name or 'ground'); empty if none.
        Cheaper than `robot_contacts_with`: no contact forces are computed."""
        key = f"touching:{body}"  # `cached` spelt out: called for every obstacle every step
        links = self._cache.get(key)
        if links is None:
            links = self._cache[key] = self.engine.touching(body) & self._link_set
        return links

    # ----- gymnasium API --------------------------------------------------------------------
    def _check_open(self) -> None:
        if self.engine is None:
            raise InvalidArgument(f"this {self.task.name} env is closed; make a new one with "
                                  "envs.make or gymnasium.make")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self.engine is None:
            self._check_open()
        spread = _reset_spread(options)
        super().reset(seed=seed)
        rng = self.np_random
        # The parameters come from their own stream, drawn first whether or not randomisation
        # is on, so a seed gives the same goal and scene with and without it.
        param_rng = np.random.default_rng(int(rng.integers(2**63)))
        if self.randomization is not None:
            self.params = rz.sample(self.randomization, self.nominal, param_rng)
            rz.apply(self.engine, self.params, self.nominal)
            self._randomized_last = True
        elif self._randomized_last:
            self.params = self.nominal.as_sample()
            rz.apply(self.engine, self.params, self.nominal)
            self._randomized_last = False
        self.state = self._reset_engine()
        start = self.home
        if spread > 0:
            # drawn from the parameter stream so the goal is the one the seed gives anyway
            start = self.home.copy()
            start[self._arm] += param_rng.uniform(-spread, spread, size=self.n_arm)
            start = np.clip(start, self.lower, self.upper)
            self.state = self.engine.reset(start, None)
        self._hold(start)
        self._queue = deque([np.zeros(self.action_space.shape, dtype=float)] * self.params.latency)
        self.steps = 0
        self._contacts = None
        self._cache = {}
        self._last_action = np.zeros(self.action_space.shape)
        self.action_change = np.zeros(self.action_space.shape)
        self.task.reset(self, rng)
        self._contacts = None
        self._cache = {}
        self._ee_ref = self.ee_pose()[0]
        obs = self._observe()
        result = self.task.evaluate(self)
        return obs, self._info(result)

    def step(self, action):
        if self.engine is None:
            self._check_open()
        shape = self.action_space.shape
        try:
            action = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise InvalidArgument(f"action must be {shape[0]} numbers in [-1, 1], got "
                                  f"{action!r}") from None
        if action.size != shape[0]:
            raise InvalidArgument(f"action must be {shape[0]} numbers in [-1, 1] ({self.control}"
                                  f"), got shape {action.shape}")
        if action.shape != shape:
            action = action.reshape(shape)
        values = action.tolist()
        # checked before clipping, which would turn inf into a valid ±1; the sum of the
        # entries is finite only if every entry is (physics_bridge.engine's _joint_vector says
        # why), and the exact test decides the rare huge actions whose sum overflows
        if not math.isfinite(sum(values)) and not np.isfinite(action).all():
            raise InvalidArgument(f"action contains NaN or inf: {action}")
        # np.minimum(np.maximum(action, -1.0), 1.0) on the plain floats: every entry is finite,
        # and `a if a > b else b` returns the second operand on a tie, as numpy does
        action = np.array([(v if v < 1.0 else 1.0) if v > -1.0 else -1.0 for v in values])
        self.action_change = action - self._last_action
        self._last_action = action
        self._queue.append(action)
        action = self._queue.popleft()
        q_des, dq_des = self._targets(action)
        self._hold(q_des, dq_des)
        self.task.before_physics(self)
        self.state = self.engine.step(self.substeps)
        self._contacts = None
        self._cache = {}
        self.steps += 1
        result = self.task.evaluate(self)
        obs = self._observe()
        if self.reward_type == "dense":
            reward = -(result.distance if result.shaped_distance is None
                       else result.shaped_distance)
            if self.task.action_rate_weight:
                change = self.action_change
                reward -= self.task.action_rate_weight * float(change.dot(change)) / change.size
        else:
            reward = 0.0 if result.success else -1.0
        reward += result.penalty
        terminated = bool(result.terminated)
        truncated = self.steps >= self.max_episode_steps and not terminated
        return obs, float(reward), terminated, truncated, self._info(result)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        w, h = self.render_size
        return self.engine.render(width=w, height=h, eye=(1.7, 1.2, 1.1), target=(0.3, 0.0, 0.35), fovy=45.0)

    def close(self):
        if getattr(self, "engine", None) is not None:
            self.engine.close()
            self.engine = None

    def set_pd_gains(self, kp=None, kd=None) -> None:
        """Replace this episode's PD gains (per joint) and hold the current target with them;
        for tests that perturb the controller after reset."""
        self.params = dataclasses.replace(
            self.params, kp=self.params.kp if kp is None else np.asarray(kp, dtype=float),
            kd=self.params.kd if kd is None else np.asarray(kd, dtype=float))
        self._hold(self._q_ref)

    # ----- internals ------------------------------------------------------------------------
    def _reset_engine(self) -> pb.JointState:
        """Reset the engine; physics_bridge guarantees that an episode does not depend on the
        ones before it (contact caches are dropped on reset in every backend)."""
        return self.engine.reset(self.home, None)

    def _hold(self, q_des: np.ndarray, dq_des: np.ndarray | None = None) -> None:
        self._q_ref = q_des
        self.engine.apply_pd_control(q_des, dq_des, self.params.kp, self.params.kd,
                                     gravity_compensation=True)

    def _targets(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """PD position and velocity targets for one action (see `_general_targets`)."""
        if self._plain_joint_delta:
            return self._joint_delta_targets(action)
        return self._general_targets(action)

    def _joint_delta_targets(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`_general_targets` for joint_delta control with one joint_delta for every joint, on
        plain floats: a handful of joints cost less as Python floats than as a dozen numpy
        calls. Each entry gets the same IEEE operations in the same order; np.maximum(a, b)
        and np.minimum(a, b) are written `a if a > b else b` and `a if a < b else b`, which
        return the second operand on a tie as numpy does (+0.0 against -0.0), and every input
        is finite (the action is checked, the engine checks the state), so NaN never enters.
        tests/test_env_fast_path.py compares the two bitwise."""
        q, q_des = self.state.q.tolist(), self._q_ref.tolist()
        dq_des = [0.0] * len(q_des)
        act = action.tolist()
        delta, period = self.robot.joint_delta, self.dt_control
        for j, i in enumerate(self._arm_list):
            step = delta * act[j]
            low, high, v = q[i] - TARGET_LEAD, q[i] + TARGET_LEAD, q_des[i]
            v = v if v > low else low
            v = v if v < high else high
            q_des[i] = v + step
            dq_des[i] = step / period
        if self.robot.has_gripper:
            if self.task.uses_gripper:
                lo, hi = self.robot.gripper_range
                fingers = self._gripper_targets(lo + (act[self.n_arm] + 1.0) / 2.0 * (hi - lo))
            else:
                fingers = self.home[self._grip_ix]
            for i, v in zip(self._grip_list, fingers.tolist()):
                q_des[i] = v
        clipped = []
        for i, (v, low, high) in enumerate(zip(q_des, self.lower.tolist(), self.upper.tolist())):
            c = v if v > low else low
            c = c if c < high else high
            if c != v:
                dq_des[i] = 0.0  # no feed-forward into a joint limit
            clipped.append(c)
        return np.array(clipped), np.array(dq_des)

    def _general_targets(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """PD position and velocity targets for one action.

        The arm's position target integrates the commanded joint steps (bounded to lead the
        measured joints by TARGET_LEAD), and the step divided by the control period is fed
        forward as the velocity target, so a constant action moves the joints by the full
        commanded step per control period instead of lagging behind a PD held at q + step.
        """
        q = self.state.q
        n, arm = self.n_arm, self._arm_ix
        q_des = self._q_ref.copy()
        dq_des = np.zeros(q.shape)  # zeros_like's wrapper costs more than the array
        if self.control == "joint_delta":
            step = self.robot.joint_delta * action[:n]
            qa = q[arm]
            # np.minimum(np.maximum(...)) is np.clip's arithmetic without its Python wrapper
            q_des[arm] = np.minimum(np.maximum(q_des[arm], qa - TARGET_LEAD),
                                    qa + TARGET_LEAD) + step
            dq_des[arm] = step / self.dt_control
            grip = action[n] if self.task.uses_gripper else None
        else:
            # The EE position reference integrates the commanded displacements; the joint
            # target corrects the whole remaining error (so the path does not drift), and the
            # commanded displacement alone is fed forward as the velocity target.
            pos, rot = self.ee_pose()
            jac = self.engine.jacobian(self.robot.ee_link, q)[:, arm]
            move = EE_STEP * action[:3]
            self._ee_ref = np.clip(self._ee_ref, pos - EE_STEP, pos + EE_STEP) + move
            err = np.concatenate([self._ee_ref - pos,
                                  ORIENTATION_GAIN * orientation_error(rot, self.home_rot)])
            limit = 4 * self.robot.joint_delta
            q_des[arm] = q[arm] + np.clip(damped_least_squares(jac, err), -limit, limit)
            feed = damped_least_squares(jac, np.concatenate([move, np.zeros(3)]))
            dq_des[arm] = np.clip(feed, -limit, limit) / self.dt_control
            grip = action[3] if self.task.uses_gripper else None
        if self.robot.has_gripper:
            gi = self._grip_ix
            if grip is None:
                q_des[gi] = self.home[gi]
            else:
                lo, hi = self.robot.gripper_range
                q_des[gi] = self._gripper_targets(lo + (grip + 1.0) / 2.0 * (hi - lo))
        clipped = np.minimum(np.maximum(q_des, self.lower), self.upper)
        dq_des[clipped != q_des] = 0.0  # no feed-forward into a joint limit
        return clipped, dq_des

    def _observe(self) -> np.ndarray:
        # written into one buffer in the order of the layout (envs.observation.robot_fields,
        # then the task's fields): the same values as concatenating the parts, fewer arrays
        arm = self._arm_ix
        pos, rot = self.ee_pose()
        buf = self._obs_buf
        grip = self.gripper_opening() if self.task.uses_gripper else None
        ob.write_observation(buf, self.state.q[arm], self.state.dq[arm], pos, rot, grip,
                             self.task.observation_values(self))
        obs = buf
        if self.params.obs_noise_std > 0:
            obs = obs + self.np_random.normal(0.0, self.params.obs_noise_std, size=obs.shape)
        return ob.finalize(obs, self._obs_scratch)

    def _info(self, result: StepResult) -> dict[str, Any]:
        info = {"is_success": bool(result.success), "distance": float(result.distance),
                "latency_steps": int(self.params.latency)}
        if self.report_info:
            info["ground_contact"] = bool(self.robot_touches(GROUND))
        info.update(result.info)
        return info

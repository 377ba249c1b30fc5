"""ReachAvoid: reach a target past two obstacles, a ball that crosses the workspace on a random
path and a static one beside the direct route, keeping clear of both and moving smoothly."""

from __future__ import annotations

import math

import numpy as np

import physics_bridge as pb
from physics_bridge import InvalidArgument

from . import observation as ob
from .core import BridgeEnv, StepResult
from .reach import ReachTask, SUCCESS_DISTANCE

OBSTACLE = "obstacle"  # the moving ball
POST = "post"          # the static ball
OBSTACLE_RADIUS = 0.05  # [m]
POST_RADIUS = 0.04  # [m]
SPEED_RANGE = (0.15, 0.35)  # [m/s]
CLIMB_RANGE = (-0.3, 0.3)  # [rad] elevation of the ball's path over the horizontal
CROSSING_TIME_RANGE = (0.4, 1.4)  # [s] when the ball passes its crossing point
MIN_HEIGHT = OBSTACLE_RADIUS + 0.03  # [m] the ball never touches the ground
# [m] from the ball's surface to every link origin of the robot over the first START_STEPS
# steps: link origins sit up to ~12 cm from the surfaces of the Panda's links
START_CLEARANCE = 0.15
START_STEPS = 3
# [m] the ball's centre keeps this far from the vertical axis of the arm's base up to the
# shoulder: the links there cannot move out of its way, so such a path tests nothing
BASE_CLEARANCE = OBSTACLE_RADIUS + 0.15
POST_ROUTE = (0.35, 0.75)  # where along the direct route the post stands (fraction)
POST_OFFSET = (0.0, 0.07)  # [m] its centre's distance from the route
POST_WIDEN = 0.15  # [m] added to the largest offset, gradually, when draws keep failing
POST_PARKED = (2.0, -2.0, 2.0)  # [m] out of every arm's reach
BALL_PARKED = (-2.0, 2.0, 2.0)   # [m] likewise, for a ball no path of which starts clear
# [m] from the post's centre to the goal and to the 15 cm of hand above it (the hand reaches
# the goal from above), and from its surface to every link origin at the start
POST_GOAL_CLEARANCE = POST_RADIUS + 0.07
POST_HAND_HEIGHT = 0.15
POST_START_CLEARANCE = 0.15
MAX_PATH_DRAWS = 50
# Reward. Contact costs COLLISION_PENALTY for every step it lasts and rules out success, but
# does not end the episode: ending it there paid better than reaching (the -distance of the
# remaining steps was saved), and a run trained that way stayed clear of everything, goal
# included (2% success; later, 0 to 2% over 120k steps when the contact also cost the
# remaining steps' distance).
COLLISION_PENALTY = -2.0
CLEARANCE_MARGIN = 0.10  # [m] from an obstacle's surface to the arm's centre line
CLEARANCE_WEIGHT = 0.1   # reward per step at zero clearance, per obstacle, falling linearly
ACTION_RATE_WEIGHT = 0.05
BODIES, RADII = (OBSTACLE, POST), (OBSTACLE_RADIUS, POST_RADIUS)
LAST_ACTION = "last sent action"
PANDA_ACTION_SIZE = 7  # the size the class-level layout (python -m envs, the README) shows


def avoid_fields(action_size: int) -> tuple:
    """ReachAvoid's task part of the observation for an action of `action_size` entries."""
    return ReachTask.obs_fields + (
        ob.ObsField("ball - end effector", 3, "m", ob.RELATIVE_SCALE),
        ob.ObsField("ball velocity", 3, "m/s", ob.LINEAR_VELOCITY_SCALE),
        ob.ObsField("ball - nearest point of the arm", 3, "m", ob.RELATIVE_SCALE),
        ob.ObsField("ball clearance to the arm", 1, "m", ob.RELATIVE_SCALE),
        ob.ObsField("post - end effector", 3, "m", ob.RELATIVE_SCALE),
        ob.ObsField("post - nearest point of the arm", 3, "m", ob.RELATIVE_SCALE),
        ob.ObsField("post clearance to the arm", 1, "m", ob.RELATIVE_SCALE),
        # The action the policy sent at the previous step (clipped; zeros after reset). With
        # latency it is what is still queued, so a policy can tell what the arm will do next
        # and infer the delay from how the arm answered, as real-robot policies commonly do.
        ob.ObsField(LAST_ACTION, action_size),
    )


def segment_distance(points: np.ndarray, centre: np.ndarray) -> tuple[float, np.ndarray]:
    """Distance [m] from `centre` to the polyline through `points` (k, 3), and the nearest
    point on it."""
    a = points[:-1]
    ab = points[1:] - a
    if not len(ab):
        d = centre - points[0]
        return math.sqrt(d.dot(d)), points[0]
    length2 = (ab * ab).sum(axis=1)
    length2[length2 == 0.0] = 1.0
    t = ((centre - a) * ab).sum(axis=1) / length2
    near = a + np.clip(t, 0.0, 1.0, out=t)[:, None] * ab
    gap = near - centre
    d2 = (gap * gap).sum(axis=1)
    k = int(d2.argmin())
    return math.sqrt(d2[k]), near[k]


def segments_distance(points: np.ndarray, centres) -> tuple[list, list]:
    """`segment_distance` for several centres (each 3 floats) at once: the distances [m] and
    the nearest points, as lists of floats, bitwise what `segment_distance` gives for each.

    Written on plain floats: for a polyline of a few points a numpy call (broadcast, reduced)
    costs more than the arithmetic, and the arm's clearance to both obstacles is needed every
    step. Each value gets the same IEEE operations in the same order as in the array code:
    numpy sums the three products of a row of a (k, 3) array as (x + y) + z; np.clip(t, 0, 1)
    keeps t unless it lies outside [0, 1] (so -0.0 stays -0.0, as here); argmin picks the first
    smallest entry (a strict < here). Positions are finite, so no NaN reaches the comparisons.
    tests/test_env_fast_path.py compares the two on random and degenerate polylines."""
    if len(points) < 2:
        nearest = [segment_distance(points, np.asarray(c, dtype=float)) for c in centres]
        return [d for d, _ in nearest], [p.tolist() for _, p in nearest]
    pts = points.tolist()
    segments = []
    for (a0, a1, a2), (b0, b1, b2) in zip(pts, pts[1:]):
        d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
        length2 = (d0 * d0 + d1 * d1) + d2 * d2
        segments.append((a0, a1, a2, d0, d1, d2, 1.0 if length2 == 0.0 else length2))
    distances, nearest = [], []
    for c0, c1, c2 in centres:
        best = near = None
        for a0, a1, a2, d0, d1, d2, length2 in segments:
            t = (((c0 - a0) * d0 + (c1 - a1) * d1) + (c2 - a2) * d2) / length2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            n0, n1, n2 = a0 + t * d0, a1 + t * d1, a2 + t * d2
            g0, g1, g2 = n0 - c0, n1 - c1, n2 - c2
            gap2 = (g0 * g0 + g1 * g1) + g2 * g2
            if best is None or gap2 < best:
                best, near = gap2, [n0, n1, n2]
        distances.append(math.sqrt(best))
        nearest.append(near)
    return distances, nearest


def _touches_arm(env, body: str, position: np.ndarray) -> bool:
    """Does `body`, placed at `position`, touch the robot's collision geometry? The line
    tests see the arm as its skeleton; a bulky link (the Puma 560's shoulder) reaches
    further than their margin."""
    env.engine.set_object_pose(body, position)
    return bool(env.engine.touching(body) & set(env.engine.link_names))


def points_to_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances [m] from each of `points` (k, 3) to the segment a-b."""
    ab = b - a
    length2 = float(ab.dot(ab)) or 1.0
    t = np.clip((points - a) @ ab / length2, 0.0, 1.0)
    gap = a + t[:, None] * ab - points
    return np.sqrt((gap * gap).sum(axis=1))


class ReachAvoidTask(ReachTask):
    """A Reach target, a static (mass 0) ball moved along a line every control step, and a
    static ball ("post") standing beside the direct route.

    The moving ball's path is a straight line at constant speed through a crossing point drawn
    near the segment between the end effector's start and the goal, in a random direction
    (up to 17 degrees off the horizontal), so the ball cuts the direct route at a random time.
    Every draw comes from the episode's seeded generator, so each seed is one layout.
    """

    name = "ReachAvoid"
    max_episode_steps = 75  # 3 s at 25 Hz
    action_rate_weight = ACTION_RATE_WEIGHT
    outcome_flags = ("collided",)
    # for the Panda's 7-joint action; objects() sets the instance's for the robot in use
    obs_fields = avoid_fields(PANDA_ACTION_SIZE)

    def __init__(self, control: str = "joint_delta"):
        super().__init__()
        self.control = control
        self.crossing = np.array([0.4, 0.0, 0.4])
        self.velocity = np.zeros(3)
        self.crossing_time = 1.0
        self.post = np.array(POST_PARKED)
        self.collided = False

    def objects(self, robot):
        # the env asks for the scene before it lays out the observation, so the last action's
        # size is known here: one entry per arm joint (joint_delta) or the 3 of ee_delta
        self.obs_fields = avoid_fields(len(robot.arm_joints) if self.control == "joint_delta"
                                       else 3)
        return [pb.Sphere(OBSTACLE, mass=0.0, position=(2.0, 2.0, 2.0), radius=OBSTACLE_RADIUS,
                          rgba=(0.2, 0.4, 0.9, 1.0)),
                pb.Sphere(POST, mass=0.0, position=POST_PARKED, radius=POST_RADIUS,
                          rgba=(0.9, 0.6, 0.1, 1.0))]

    def obstacle_position(self, t: float) -> np.ndarray:
        # crossing + velocity * (t - crossing_time), entry by entry on plain floats (the same
        # operations as the array expression; cheaper for three entries, every step)
        dt = t - self.crossing_time
        pos = [c + v * dt for c, v in zip(self.crossing.tolist(), self.velocity.tolist())]
        pos[2] = max(pos[2], MIN_HEIGHT)
        return np.array(pos)

    # ----- layout ---------------------------------------------------------------------------
    def reset(self, env: BridgeEnv, rng: np.random.Generator) -> None:
        super().reset(env, rng)
        start, _ = env.ee_pose()
        links = env.engine.link_positions(env.engine.link_names)
        skeleton = self.skeleton(env)
        self._draw_ball(env, rng, start, links, skeleton)
        self._draw_post(env, rng, start, links, skeleton)
        self.collided = False
        env.engine.set_object_pose(OBSTACLE, self.obstacle_position(0.0))
        env.engine.set_object_pose(POST, self.post)

    @staticmethod
    def skeleton(env: BridgeEnv) -> np.ndarray:
        """The arm as a polyline: the origins of the root link and of every link an arm joint
        moves, to the end effector. A start test against the link origins alone let a ball
        sit on a long link between two of them (UR10's 0.6 m upper arm: 4 of 20 seeds began
        inside the arm, and MuJoCo's contact threw it while PyBullet's did not)."""
        model = env.engine.model
        chain = [model.root_link] + [j.child for j in model.joints
                                     if j.name in env.robot.arm_joints] + [env.robot.ee_link]
        return env.engine.link_positions(list(dict.fromkeys(chain)))

    def _draw_ball(self, env, rng, start, links, skeleton) -> None:
        # A path whose start lies inside the arm would drop the static ball into a link at the
        # first step: the contact solver then throws the arm away (and the run diverges); one
        # through the base column cannot be avoided. Draw again until neither holds; the
        # draws stay on the seeded stream.
        column = self.base_column(env)
        times = np.arange(0, self.max_episode_steps + 1, 3) * env.dt_control
        for _ in range(MAX_PATH_DRAWS):
            frac = rng.uniform(0.3, 0.7)
            self.crossing = start + frac * (self.goal - start) + rng.uniform(-0.03, 0.03, size=3)
            angle = rng.uniform(0.0, 2.0 * np.pi)
            climb = rng.uniform(*CLIMB_RANGE)
            speed = rng.uniform(*SPEED_RANGE)
            self.velocity = speed * np.array([np.cos(angle) * np.cos(climb),
                                              np.sin(angle) * np.cos(climb), np.sin(climb)])
            self.crossing_time = rng.uniform(*CROSSING_TIME_RANGE)
            early = np.array([self.obstacle_position(k * env.dt_control)
                              for k in range(START_STEPS + 1)])
            gap = np.sqrt(((links[:, None] - early[None]) ** 2).sum(axis=2)).min()
            # both tests must pass; the cheap one first, the path only for a clear start
            if not gap - OBSTACLE_RADIUS > START_CLEARANCE:
                continue
            if not min(segment_distance(skeleton, p)[0] for p in early) - OBSTACLE_RADIUS \
                    > START_CLEARANCE:
                continue
            path = self.crossing + self.velocity * (times[:, None] - self.crossing_time)
            path[:, 2] = np.maximum(path[:, 2], MIN_HEIGHT)
            near_base = float(points_to_segment(path, column[0], column[1]).min())
            if near_base > BASE_CLEARANCE and not _touches_arm(env, OBSTACLE,
                                                               self.obstacle_position(0.0)):
                break
        else:
            # no path fits this start (a compact arm folded across the route): the ball is
            # parked out of reach, still, as the post is, rather than left inside the arm
            self.crossing, self.velocity = np.array(BALL_PARKED), np.zeros(3)

    @staticmethod
    def base_column(env: BridgeEnv) -> np.ndarray:
        """From the root link's origin to the shoulder: the origin of the link the second arm
        joint moves, which lies on that joint's axis and so stays put whatever the arm does."""
        model = env.engine.model
        arm = [j for j in model.joints if j.name in env.robot.arm_joints]
        shoulder = arm[min(1, len(arm) - 1)].child
        return np.array([env.engine.link_pose(model.root_link).position,
                         env.engine.link_pose(shoulder).position])

    def _draw_post(self, env, rng, start, links, skeleton) -> None:
        """Beside the direct route; on a route too short to hold it clear of the start and the
        goal, further out on later draws, and parked out of reach if none fits."""
        route = self.goal - start
        length = float(np.linalg.norm(route))
        axis = route / length if length > 1e-9 else np.array([1.0, 0.0, 0.0])
        hand = np.array([self.goal, self.goal + [0.0, 0.0, POST_HAND_HEIGHT]])
        for k in range(MAX_PATH_DRAWS):
            side = rng.normal(size=3)
            side -= side.dot(axis) * axis
            side /= max(math.sqrt(side.dot(side)), 1e-9)  # np.linalg.norm's arithmetic
            widen = POST_WIDEN * k / MAX_PATH_DRAWS
            self.post = (start + rng.uniform(*POST_ROUTE) * route
                         + rng.uniform(POST_OFFSET[0], POST_OFFSET[1] + widen) * side)
            self.post[2] = max(self.post[2], POST_RADIUS + 0.03)
            clear_start = np.sqrt(((links - self.post) ** 2).sum(axis=1)).min() - POST_RADIUS
            # the start test first: it fails far more often (5 in 6 draws) and costs less
            if clear_start > POST_START_CLEARANCE \
                    and segment_distance(hand, self.post)[0] > POST_GOAL_CLEARANCE \
                    and segment_distance(skeleton, self.post)[0] - POST_RADIUS \
                    > POST_START_CLEARANCE and not _touches_arm(env, POST, self.post):
                return
        self.post = np.array(POST_PARKED)

    def before_physics(self, env: BridgeEnv) -> None:
        # the ball sits where it will be at the end of the control step
        env.engine.set_object_pose(OBSTACLE, self.obstacle_position((env.steps + 1)
                                                                     * env.dt_control))

    # ----- what the arm sees ----------------------------------------------------------------
    def arm_line(self, env: BridgeEnv) -> np.ndarray:
        """The arm's centre line: the origins of the robot's clearance links, base to hand."""
        links = env.robot.clearance_links or (env.robot.ee_link,)
        return env.cached("arm_line", lambda: env.engine.link_positions(links))

    def clearance(self, env: BridgeEnv, body: str = OBSTACLE) -> tuple[float, np.ndarray]:
        """(distance [m] from the surface of `body` to the arm's centre line, the vector from
        the nearest point of that line to the body's centre)."""
        if body not in BODIES:
            raise InvalidArgument(f"clearance is kept for the obstacles {', '.join(BODIES)}; "
                                  f"got {body!r}")
        _, gaps, dirs = self.clearances(env)
        i = BODIES.index(body)
        return gaps[i], np.array(dirs[i])

    def clearances(self, env: BridgeEnv) -> tuple[list, list, list]:
        """Both obstacles at once, once per control step, in BODIES order and as plain floats:
        their centres, surface clearances [m] to the arm line, and the vectors from the line's
        nearest points to the centres."""
        def compute():
            centres = [env.engine.object_pose(b).position.tolist() for b in BODIES]
            distances, near = segments_distance(self.arm_line(env), centres)
            return (centres, [d - r for d, r in zip(distances, RADII)],
                    [[c - n for c, n in zip(cs, ns)] for cs, ns in zip(centres, near)])
        return env.cached("clearances", compute)

    def observation(self, env: BridgeEnv) -> np.ndarray:
        pos, _ = env.ee_pose()
        ball = env.engine.object_pose(OBSTACLE).position
        ball_gap, ball_dir = self.clearance(env, OBSTACLE)
        post_gap, post_dir = self.clearance(env, POST)
        return np.concatenate([super().observation(env),
                               (ball - pos) / ob.RELATIVE_SCALE,
                               self.velocity / ob.LINEAR_VELOCITY_SCALE,
                               ball_dir / ob.RELATIVE_SCALE, [ball_gap / ob.RELATIVE_SCALE],
                               (self.post - pos) / ob.RELATIVE_SCALE,
                               post_dir / ob.RELATIVE_SCALE, [post_gap / ob.RELATIVE_SCALE],
                               env.last_action])

    def observation_values(self, env: BridgeEnv) -> list:
        # observation()'s entries as plain floats, with the same operation on each
        pos = env.ee_pose()[0].tolist()
        centres, (ball_gap, post_gap), dirs = self.clearances(env)
        rel, vel = ob.RELATIVE_SCALE, ob.LINEAR_VELOCITY_SCALE
        (ball, _), (ball_dir, post_dir), post = centres, dirs, self.post.tolist()
        return (super().observation_values(env)
                + [(b - p) / rel for b, p in zip(ball, pos)]
                + [v / vel for v in self.velocity.tolist()]
                + [d / rel for d in ball_dir] + [ball_gap / rel]
                + [(c - p) / rel for c, p in zip(post, pos)]
                + [d / rel for d in post_dir] + [post_gap / rel]
                + env.last_action.tolist())

    # ----- scoring --------------------------------------------------------------------------
    def evaluate(self, env: BridgeEnv) -> StepResult:
        pos, _ = env.ee_pose()
        d = self.goal - pos
        distance = math.sqrt(d.dot(d))
        touching = bool(env.robot_touches(OBSTACLE) or env.robot_touches(POST))
        hit = touching and env.steps > 0
        self.collided = self.collided or hit
        success = distance < SUCCESS_DISTANCE and not self.collided
        ball_gap, post_gap = self.clearances(env)[1]
        penalty = -CLEARANCE_WEIGHT * (max(0.0, 1.0 - ball_gap / CLEARANCE_MARGIN)
                                       + max(0.0, 1.0 - post_gap / CLEARANCE_MARGIN))
        if hit:
            penalty += COLLISION_PENALTY
        return StepResult(distance=distance, success=success, terminated=success,
                          penalty=penalty,
                          info={"goal": self.goal.copy(), "obstacle_contact": touching,
                                "collided": self.collided, "clearance": min(ball_gap, post_gap)})


class ReachAvoidEnv(BridgeEnv):
    """Reach a random target (2 cm) past a 5 cm-radius ball crossing the direct route and a
    4 cm-radius static ball beside it, without touching either.

    Observation (float32, clipped to +-10): Reach's 36 values (robot part, goal - EE, goal),
    then for the moving ball: ball - EE / 0.25 m (3), its velocity / 0.5 m/s (3), the vector
    from the nearest point of the arm's centre line (the clearance links' origins) to it and
    its surface's clearance to that line / 0.25 m (3 + 1); for the static ball: post - EE,
    post - nearest arm point, its clearance (3 + 3 + 1); then the action sent at the previous
    step (clipped, zeros after reset; one per arm joint); 60 in all for the Panda.
    Action as Reach. Reward (dense): -distance to the goal [m], minus 0.1 per obstacle whose
    clearance is below 10 cm (linearly to 0 at 10 cm), minus 0.05 x the mean squared change of
    the action, minus 2 for every step in contact with either obstacle. Success (ends the
    episode): the target reached with no contact in the whole episode.
    Time limit: 75 steps (3 s). Both balls are static (mass 0); the moving one is placed
    kinematically with set_object_pose every step.
    """

    task_class = ReachAvoidTask

    def __init__(self, backend: str = "mujoco", robot="panda",
                 control: str = "joint_delta", reward: str = "dense",
                 render_mode: str | None = None, randomize=None, **kwargs):
        super().__init__(self.task_class(control), backend=backend, robot=robot,
                         control=control, reward=reward, render_mode=render_mode,
                         randomize=randomize, **kwargs)

    @property
    def goal(self) -> np.ndarray:
        return self.task.goal

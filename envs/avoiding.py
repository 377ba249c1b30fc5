"""A privileged ReachAvoid controller: resolved-rate IK towards the goal under velocity-damper
constraints that keep every link's collision surface clear of both balls.

It reads what no policy sees: the robot's collision meshes (points on each link's surface, in
the link frame, from the model file), the link poses and Jacobians through the env's
physics_bridge engine, and the ball's path. Each control step solves a small quadratic program
for the joint step dq:

    minimise  |J_ee dq - e|^2_W + damping |dq|^2 + slack weight * |s|^2
    such that n_j . (J_j dq) + s_j >= n_j . (ball motion) - GAIN * (gap_j - margin),  s >= 0,
              |dq| <= the env's joint_delta

where e asks the end effector a step towards the goal (top-down, weakly; the hand turns about
its axis to fit its fingers past a post beside the goal), and j runs over each (link, obstacle) pair closer than INFLUENCE, at the link's surface point
nearest to the obstacle (normal n_j, Jacobian J_j of that point). This is the velocity damper of
Faverjon and Tournassoud: the gap may shrink by at most a share of its excess over the margin per
step, so it never closes. The slack keeps the program feasible when the ball outruns the arm.
The ball is taken where it will be LOOKAHEAD control steps on, since the env moves it before the
arm's substeps and a policy may act a step late. Two terms keep the arm from being chased:
while the ball is coming, the arm point nearest it is asked across the ball's path (pushed
only along the path, the arm retreats to the base) and the goal step waits; and every close
point gets a weak push away from its obstacle, in the freedom the goal leaves.

The constraints count the approach the arm is already making at its present joint speed (it
carries that speed into the next step whatever it is asked): without that, 6% of the episodes
ended in contact, the fingers swinging into a ball they were asked to leave.

Actions sent late (the env's latency queue) are counted too: the program is posed for the
state the queued actions lead to (arm points, hand and ball moved on, to first order in the
joint motion), so its action is the one right for the state it lands on. One step late the
controller that ignored the queue reached 21 of 40 seeds with 10 collisions.

Measured on 100 seeds (5000..5099, none used for training or validation): 98% success in
MuJoCo and 98% in PyBullet, no collision in either; one control step late 91% / 92% with 3% /
4% collisions; 10-15 ms per step on a shared core. (With DAMPING 1e-3 and MOMENTUM 1 it
reached 99% / 100% nominal; with DAMPING 1e-3 its actions chatter more, mean |action change|
0.28 against 0.24 on 40 of those seeds, which the clone then has to average.)

It is the demonstrator `training.imitate` clones for ReachAvoid (the waypoint rule of
`envs.scripted` reaches about half of the seeds); it needs the robot's collision meshes, so it
knows robots described by a URDF with mesh or primitive collision shapes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from physics_bridge.frames import quat_to_matrix

from .reach_avoid import OBSTACLE, OBSTACLE_RADIUS, POST_RADIUS

GOAL_GAIN = 1.0        # share of the remaining EE error asked for per control step
MAX_EE_STEP = 0.045    # [m] per control step
ORIENTATION_WEIGHT = 0.3  # the top-down hand matters less than clearance and reaching
DAMPING = 1e-2         # on |dq|^2 [rad^2]: well posed near singularities, and steadier labels
INFLUENCE = 0.15       # [m] surface gap under which a link-obstacle pair is constrained
BALL_MARGIN = 0.04     # [m] surface gap kept to the moving ball
POST_MARGIN = 0.03     # [m] and to the static one, which nothing makes uncertain
GAIN = 0.4             # share of the gap's excess over the margin it may lose per step
SLACK_WEIGHT = 1e4
SLOW_GAP = 0.06        # [m] the goal step shrinks linearly to 0 as the ball closes in over this
ESCAPE_RADIUS = 0.2    # [m] from the ball's line to the arm's surface point nearest it
ESCAPE_TIME = 0.8      # [s] how far ahead on its path the ball counts as coming
ESCAPE_GAIN = 0.5      # share of the missing distance asked for per step
ESCAPE_WEIGHT = 2.0    # of that point's step beside the end effector's
REPULSE_GAIN = 0.2     # share of the gap missing to INFLUENCE asked for per step
REPULSE_WEIGHT = 0.3    # weak: twice as much held the hand off the goal
TURN_NEAR = 0.2        # [m] horizontal, post to goal, under which the hand turns its fingers
MAX_TURN = 0.15        # [rad] per step
MOMENTUM = 2.0         # [control steps] of the joints' present speed counted ahead
LOOKAHEAD = 3          # [control steps]
POINTS_PER_PAIR = 3    # per (link, obstacle): the nearest point alone jumps as a link turns
GRID = 0.02            # [m] the collision points: one surface point per cell of this grid
SURFACE_SAMPLES = 800  # per mesh, before thinning


def _origin(element) -> np.ndarray:
    """4x4 transform of a URDF <origin> (xyz, rpy) child of `element` (identity if absent)."""
    t = np.eye(4)
    origin = element.find("origin")
    if origin is None:
        return t
    xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    r, p, y = (float(v) for v in origin.get("rpy", "0 0 0").split())
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), \
        math.cos(y), math.sin(y)
    t[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    t[:3, 3] = xyz
    return t


def _shape_points(geometry) -> np.ndarray | None:
    """Points on a URDF collision <geometry>, in its own frame."""
    import trimesh

    mesh = geometry.find("mesh")
    if mesh is not None:
        loaded = trimesh.load(mesh.get("filename"), force="mesh", skip_materials=True)
        scale = [float(v) for v in mesh.get("scale", "1 1 1").split()]
        # the vertices alone leave the middle of large faces bare
        surface, _ = trimesh.sample.sample_surface(loaded, SURFACE_SAMPLES, seed=0)
        return np.concatenate([loaded.vertices, surface]) * scale
    box = geometry.find("box")
    if box is not None:
        return trimesh.creation.box([float(v) for v in box.get("size").split()]).vertices
    for tag in ("cylinder", "capsule"):
        shape = geometry.find(tag)
        if shape is not None:
            return trimesh.creation.cylinder(float(shape.get("radius")),
                                             float(shape.get("length"))).vertices
    sphere = geometry.find("sphere")
    if sphere is not None:
        return trimesh.creation.icosphere(1, float(sphere.get("radius"))).vertices
    return None


def collision_points(urdf_text: str, links) -> dict[str, np.ndarray]:
    """link -> (k, 3) points on its collision shapes in the link frame, thinned to one per
    GRID cell (a few dozen per Panda link)."""
    root = ET.fromstring(urdf_text)
    out = {}
    for link in root.iter("link"):
        name = link.get("name")
        if name not in links:
            continue
        pieces = []
        for col in link.iter("collision"):
            geometry = col.find("geometry")
            pts = _shape_points(geometry) if geometry is not None else None
            if pts is None or not len(pts):
                continue
            t = _origin(col)
            pieces.append(pts @ t[:3, :3].T + t[:3, 3])
        if pieces:
            pts = np.concatenate(pieces)
            _, keep = np.unique(np.round(pts / GRID).astype(int), axis=0, return_index=True)
            out[name] = pts[np.sort(keep)]
    return out


def soft_qp(hess: np.ndarray, lin: np.ndarray, rows: np.ndarray, rhs: np.ndarray,
            weight: float, iterations: int = 30) -> np.ndarray:
    """argmin 0.5 x'Hx - lin'x + 0.5 weight |max(0, rhs - rows x)|^2: the quadratic program
    with rows x >= rhs as stiff penalties, so it always has an answer. The cost is convex and
    piecewise quadratic; Newton's method on it changes the set of violated rows until that set
    repeats, which takes a few 7x7 solves where a general solver took 100 ms."""
    x = np.linalg.solve(hess, lin)
    active = None
    for _ in range(iterations):
        now = rows @ x < rhs
        if active is not None and np.array_equal(now, active):
            break
        active = now
        a, b = rows[active], rhs[active]
        x = np.linalg.solve(hess + weight * a.T @ a, lin + weight * a.T @ b)
    return x


def _rotation(vector: np.ndarray) -> np.ndarray:
    """The rotation matrix of a rotation vector [rad] (Rodrigues)."""
    angle = float(np.linalg.norm(vector))
    if angle < 1e-12:
        return np.eye(3)
    k = vector / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * cross + (1.0 - math.cos(angle)) * cross @ cross


class AvoidingController:
    """Joint-delta actions for ReachAvoid from the privileged state (one episode at a time)."""

    def __init__(self, env):
        self.env = env.unwrapped
        engine, robot = self.env.engine, self.env.robot
        # links the arm joints move (the base link and what is welded to it cannot dodge)
        moving = [name for name in engine.link_names if name != engine.model.root_link]
        self.points = collision_points(engine.model.source_text, moving)
        self.scale = robot.joint_delta
        self.nearest = None  # (the arm's surface point nearest the ball, its Jacobian)
        self.push = np.zeros(0)  # per constraint row: the gap increase the weak push asks for

    def reset(self):
        """Nothing is carried from one step to the next; kept for the controllers' interface."""

    def _pending(self) -> tuple[np.ndarray, np.ndarray]:
        """(the arm's joint motion [rad] still to come from the actions already sent, the step
        it will carry into the step the next action lands on). Under a latency of L control
        steps the next action moves the arm only after the L queued ones have, so the program
        is posed for the state they lead to: labels right for the delayed dynamics. With no
        latency nothing is queued and the arm carries its present speed."""
        env = self.env
        queued = [np.asarray(a)[:env.n_arm] * self.scale for a in env.pending_actions]
        if not queued:
            return np.zeros(env.n_arm), env.state.dq[env.arm_index] * env.dt_control
        return np.sum(queued, axis=0), queued[-1]

    def _constraints(self):
        """(rows of the constraint matrix over dq, right-hand sides) for the close pairs, and
        the ball's smallest gap [m] to the arm's surface (inf beyond INFLUENCE); sets
        self.nearest and self.push."""
        env, task = self.env, self.env.task
        engine, arm = env.engine, env.arm_index
        q = env.state.q
        ahead, carry = self._pending()
        t_ball = (env.steps + len(env.pending_actions) + LOOKAHEAD) * env.dt_control
        ball = task.obstacle_position(t_ball)
        ball_now = self._ball_when_it_lands()
        # (centre, radius, its motion over the step, margin, whether it is the moving ball)
        obstacles = ((ball, OBSTACLE_RADIUS, ball - ball_now, BALL_MARGIN, True),
                     (task.post, POST_RADIUS, np.zeros(3), POST_MARGIN, False))
        rows, rhs, push, ball_gap = [], [], [], math.inf
        self.nearest = None
        for link, local in self.points.items():
            pose = engine.link_pose(link)
            rot = quat_to_matrix(pose.quaternion)
            world = local @ rot.T + pose.position
            jac = None
            for centre, radius, motion, margin, moving in obstacles:
                gaps = np.sqrt(((world - centre) ** 2).sum(axis=1)) - radius
                k = int(gaps.argmin())
                if moving and gaps[k] < min(ball_gap, INFLUENCE):
                    ball_gap = float(gaps[k])
                    jac = engine.jacobian(link, q)[:, arm] if jac is None else jac
                    point_jac = self._point_jacobian(jac, world[k] - pose.position)
                    self.nearest = (world[k] + point_jac @ ahead, point_jac)
                for k in np.argsort(gaps)[:POINTS_PER_PAIR]:
                    if gaps[k] > INFLUENCE:
                        break
                    if jac is None:
                        jac = engine.jacobian(link, q)[:, arm]
                    normal = world[k] - centre
                    normal /= max(float(np.linalg.norm(normal)), 1e-9)
                    row = normal @ self._point_jacobian(jac, world[k] - pose.position)
                    # the queued actions move the arm first, and it carries its speed into
                    # the step whatever it is asked: count that approach against the gap
                    gap = gaps[k] + float(row @ ahead) + MOMENTUM * float(row @ carry)
                    rows.append(row)
                    rhs.append(float(normal @ motion) - GAIN * (gap - margin))
                    push.append(REPULSE_GAIN * (INFLUENCE - gaps[k]))
        self.push = np.array(push)
        return np.array(rows).reshape(-1, env.n_arm), np.array(rhs), ball_gap

    def _ball_when_it_lands(self) -> np.ndarray:
        """The moving ball where it will be when the next action starts to move the arm."""
        env = self.env
        if not env.pending_actions:
            return env.engine.object_pose(OBSTACLE).position
        return env.task.obstacle_position((env.steps + len(env.pending_actions)) * env.dt_control)

    @staticmethod
    def _point_jacobian(jac: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Linear Jacobian of the point r [m] from a link's origin: v_origin + w x r."""
        return jac[:3] - np.cross(r, jac[3:].T).T

    def _escape(self, pos: np.ndarray) -> np.ndarray | None:
        """A step [m] of the arm point nearest the ball out of the tube the ball will sweep:
        across its path, away from its line, while the ball is coming (pushed back along its
        path, the arm would be chased to the base). None when the ball is not coming."""
        task = self.env.task
        ball = self._ball_when_it_lands()
        speed = float(np.linalg.norm(task.velocity))
        if speed < 1e-9:
            return None
        along = task.velocity / speed
        rel = pos - ball
        ahead = float(rel @ along)
        across = rel - ahead * along
        off = float(np.linalg.norm(across))
        if ahead < 0.0 or ahead > speed * ESCAPE_TIME or off > ESCAPE_RADIUS:
            return None
        direction = across / off if off > 1e-6 else np.cross(along, [0.0, 0.0, 1.0])
        return ESCAPE_GAIN * (ESCAPE_RADIUS - off) * direction / max(
            float(np.linalg.norm(direction)), 1e-9)

    def _hand_error(self, rot: np.ndarray) -> np.ndarray:
        """Rotation [rad] asked of the hand: back to top-down, and, when the post stands near
        the goal, a turn about the vertical (at most MAX_TURN per step) that makes the fingers
        open across the line from the goal to the post. The hand is 20 cm wide along its
        opening and 6 cm across it, and the post may stand 7 cm from the goal's hand column;
        elsewhere the turn is left free."""
        task = self.env.task
        error = 0.5 * np.cross(rot[:, 2], self.env.home_rot[:, 2])
        side = task.post[:2] - task.goal[:2]
        if float(np.hypot(*side)) > TURN_NEAR:
            return error
        opening = rot[:2, 1]
        turn = math.atan2(side[1], side[0]) + math.pi / 2 - math.atan2(opening[1], opening[0])
        turn = (turn + math.pi / 2) % math.pi - math.pi / 2  # the hand is symmetric under a half turn
        error[2] += float(np.clip(turn, -MAX_TURN, MAX_TURN))
        return error

    def act(self) -> np.ndarray:
        env = self.env
        pos, rot = env.ee_pose()
        g, h, ball_gap = self._constraints()
        escape = None if self.nearest is None else self._escape(self.nearest[0])
        # wait for a coming ball to pass rather than press on into it, and step out of its way
        slow = 1.0 if escape is None else min(1.0, max(0.0, ball_gap - BALL_MARGIN) / SLOW_GAP)
        jac = env.engine.jacobian(env.robot.ee_link, env.state.q)[:, env.arm_index]
        if env.pending_actions:  # where the queued actions will have taken the hand
            motion = jac @ self._pending()[0]
            pos = pos + motion[:3]
            rot = _rotation(motion[3:]) @ rot
        err = GOAL_GAIN * slow * (env.task.goal - pos)
        norm = float(np.linalg.norm(err))
        if norm > MAX_EE_STEP:
            err *= MAX_EE_STEP / norm
        w = np.array([1.0] * 3 + [ORIENTATION_WEIGHT] * 3)
        a = jac * w[:, None]
        if escape is not None:
            a = np.vstack([a, ESCAPE_WEIGHT * self.nearest[1]])
        # a weak push of every close point away from its obstacle: it moves the arm where the
        # goal leaves it free (the turn of the hand about its axis, the elbow), so a post beside
        # the goal turns the fingers aside instead of blocking them
        a = np.vstack([a, REPULSE_WEIGHT * g])
        b = np.concatenate([err, self._hand_error(rot)]) * w
        if escape is not None:
            b = np.concatenate([b, ESCAPE_WEIGHT * escape])
        b = np.concatenate([b, REPULSE_WEIGHT * self.push])
        n = env.n_arm
        bound = self.scale
        hess = a.T @ a + DAMPING * np.eye(n)
        lin = a.T @ b
        # the joint bounds as constraints too (-dq >= -bound, dq >= -bound)
        rows = np.vstack([g, np.eye(n), -np.eye(n)])
        rhs = np.concatenate([h, -bound * np.ones(2 * n)])
        dq = soft_qp(hess, lin, rows, rhs, SLACK_WEIGHT)
        dq = np.clip(dq, -bound, bound)
        return dq / self.scale

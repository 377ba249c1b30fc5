"""A robot's task description derived from its model alone: arm chain, end effector, gripper,
home pose, gains and reachable goal region. `robots.robot_spec` builds a RobotSpec from it.

Rules:
- gripper joints: mimic followers; the movable joints on the branches below the first link
  where two or more branches carry movable joints, each branch fewer than the chain above that
  link (the Panda's two fingers; not a Baxter's two arms on its torso, nor a TIAGo's arms and
  head on its lift joint, where the longest branch is the arm); and a last joint
  of the longest chain with nothing movable below it that is prismatic or named like a finger,
  gripper, jaw or claw (the Z1's jointGripper, the SO-100's jaw);
- arm joints: the movable joints on the longest chain from the root, in chain order (not file
  order: the SO-101 lists its joints leaf first), gripper joints excluded, and so are the
  joints of a torso that carries several arms (a TIAGo's lift: it serves both arms and the
  head, and a Reach with it runs the lift into its limit);
- end effector: the wrist (the parent of the first gripper joint, or the child of the last arm
  joint), or a link welded to it whose name says tcp/grasp, then ee/eef/end effector, tool,
  frame, flange;
- home: over the arm joints, the pose that maximises the smallest singular value ratio of the
  end-effector Jacobian (rotation rows scaled by the arm's reach), with every limited joint at
  least a tenth of its range from a limit, no self-contact, no moving link on the ground and
  the links past the elbow clear of a floor raised by 15% of the arm's reach (ground
  contacts are where the two engines' contact models part), the end effector above the base, and joint coupling
  (see `gains`) kept low; the gripper half open;
- goal region: the central box (15th to 85th percentile per axis) of end-effector positions at
  random poses within GOAL_SPREAD of home that keep the same clearances: positions the arm
  reaches without touching itself or the floor.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from .engine import GROUND
from .model import RobotModel

__all__ = ["Chain", "classify", "derive_home", "goal_region", "with_mimic"]

GRIPPER_NAME = re.compile(r"finger|gripper|jaw|claw", re.I)
EE_NAMES = [re.compile(p, re.I) for p in (r"tcp|grasp", r"(^|_)ee(_|$)|eef|end_?effector",
                                           r"tool", r"frame", r"flange")]
LIMIT_MARGIN = 0.10       # fraction of a joint's range the home keeps from each limit
HOME_SAMPLES = 1200
HOME_CLIMB = 200
COUPLING_OK = 4.0         # joint coupling (gains.coupling) above which homes are penalised
GOAL_SPREAD = 0.6         # [rad] around home for the goal region's samples
GOAL_SAMPLES = 400
GOAL_FLOOR = 0.10         # [m] goals stay this high above the ground
FLOOR = "__clearance_floor"
FLOOR_CLEARANCE = 0.15    # fraction of the arm's reach kept between the wrist and the ground
MIN_CLEARANCE = 0.02      # [m]


@dataclass(frozen=True)
class Chain:
    """What the tree says: the arm joints root to tip, the gripper joints, the end effector,
    the finger links (touching the object in a grasp), and the base link."""

    arm_joints: tuple[str, ...]
    gripper_joints: tuple[str, ...]
    ee_link: str
    finger_links: tuple[str, ...]
    base: str


def _tree(model: RobotModel):
    """link -> [(joint name or None for fixed, child link, movable)]"""
    children: dict[str, list] = {}
    for j in model.joints:
        children.setdefault(j.parent, []).append((j.name, j.child, True))
    for k, (parent, child) in enumerate(model.fixed_joints):
        children.setdefault(parent, []).append((None, child, False))
    return children


def classify(model: RobotModel) -> Chain:
    children = _tree(model)
    joints = {j.name: j for j in model.joints}

    def movable_below(link) -> list[str]:
        out = []
        for name, child, movable in children.get(link, []):
            if movable:
                out.append(name)
            out += movable_below(child)
        return out

    def longest(link, path):
        best = (sum(1 for n in path if n), path, link)
        for name, child, _ in children.get(link, []):
            cand = longest(child, path + [name])
            if cand[0] > best[0]:
                best = cand
        return best

    above = {model.root_link: ()}  # link -> the movable joints between the root and it
    stack = [model.root_link]
    while stack:
        link = stack.pop()
        for name, child, movable in children.get(link, []):
            above[child] = above[link] + ((name,) if movable else ())
            stack.append(child)

    def carried(name, child) -> int:
        return int(name is not None) + len(movable_below(child))

    gripper = {j.name for j in model.joints if j.mimic is not None}
    torso: set[str] = set()
    for link in model.link_names:
        branches = [(n, c) for n, c, mov in children.get(link, []) if mov or movable_below(c)]
        if len(branches) < 2:
            continue
        if all(carried(n, c) < len(above.get(link, ())) for n, c in branches):
            for name, child in branches:
                gripper.update(([name] if name else []) + movable_below(child))
            break
        if not torso:  # the topmost split into arms: what lies above it is a torso
            torso = set(above.get(link, ()))
    _, path, tip = longest(model.root_link, [])
    chain = [n for n in path if n]
    for name in reversed(chain):
        if name in gripper:
            continue
        j = joints[name]
        if not movable_below(j.child) and len(chain) > 1 and (
                GRIPPER_NAME.search(name) or j.type == "prismatic"):
            gripper.add(name)
        break
    arm = [n for n in chain if n not in gripper and n not in torso]
    first_grip = next((n for n in chain if n in gripper), None)
    if first_grip is not None:
        wrist = joints[first_grip].parent
    elif arm:
        wrist = joints[arm[-1]].child
    else:
        wrist = tip
    welded, stack = [wrist], [wrist]
    while stack:
        for name, child, movable in children.get(stack.pop(), []):
            if not movable:
                welded.append(child)
                stack.append(child)
    ee = next((link for pattern in EE_NAMES for link in welded if pattern.search(link)), wrist)
    grip = tuple(n for n in model.joint_names if n in gripper)
    fingers = tuple(joints[n].child for n in grip)
    if len(grip) == 1:
        fingers = fingers + (wrist,)  # one moving jaw closes against the wrist's fixed one
    return Chain(tuple(arm), grip, ee, fingers, model.root_link)


def with_mimic(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """q with every mimic follower where its leader puts it, inside the limits."""
    q = np.array(q, dtype=float)
    index = {n: i for i, n in enumerate(model.joint_names)}
    for i, j in enumerate(model.joints):
        if j.mimic is not None and j.mimic[0] in index:
            leader, multiplier, offset = j.mimic
            q[i] = multiplier * q[index[leader]] + offset
    return np.clip(q, model.lower, model.upper)


def _finite_range(model: RobotModel):
    lo = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, np.pi)
    return lo, hi


def clearance(model: RobotModel) -> float:
    """The height [m] the wrist and the links past the elbow keep above the ground:
    FLOOR_CLEARANCE of the arm's reach (the sum of its joint offsets), at least MIN_CLEARANCE."""
    from .model.urdf import origin_transform

    root = ET.fromstring(model.source_text)
    reach = sum(float(np.linalg.norm(origin_transform(j)[:3, 3])) for j in root.findall("joint"))
    return max(MIN_CLEARANCE, FLOOR_CLEARANCE * reach)


def clearance_floor(model: RobotModel):
    """A static slab whose top lies `clearance(model)` above the ground."""
    from .objects import Box

    return Box(FLOOR, size=(50.0, 50.0, 1.0), mass=0.0,
               position=(0.0, 0.0, clearance(model) - 0.5))


def _touching(engine, chain: Chain) -> bool:
    """Self-contact, a link that moves up and down on the ground, or a link past the elbow
    (or the end effector) on the clearance floor; `engine` holds the ground and the floor."""
    model = engine.model
    groups = model.weld_groups()
    links = set(model.link_names)
    index = {n: i for i, n in enumerate(model.joint_names)}
    children = [model.joints[index[j]].child for j in chain.arm_joints]
    standing = {groups[model.root_link]} | ({groups[children[0]]} if children else set())
    past_elbow = {groups[link] for link in children[2:] + [chain.ee_link]}
    for c in engine.contact_forces():
        if c.body_a in links and c.body_b in links:
            return True
        for a, b in ((c.body_a, c.body_b), (c.body_b, c.body_a)):
            if b in links and (a == GROUND and groups[b] not in standing
                               or a == FLOOR and groups[b] in past_elbow):
                return True
    return False


def derive_home(engine, chain: Chain, seed: int = 0) -> np.ndarray:
    """The home pose of the module doc; `engine` must have the ground, the clearance floor
    (`clearance_floor`) and self-collision on."""
    from .gains import coupling

    model = engine.model
    names = list(model.joint_names)
    ia = np.array([names.index(j) for j in chain.arm_joints], dtype=int)
    lo, hi = _finite_range(model)
    base_q = np.clip(np.zeros(len(names)), model.lower, model.upper)
    for j in chain.gripper_joints:
        k = names.index(j)
        base_q[k] = 0.5 * (lo[k] + hi[k])
    base_q = with_mimic(model, base_q)
    engine.reset(base_q)
    base_pos = engine.link_pose(chain.base).position
    reach = max(float(np.linalg.norm(engine.link_pose(chain.ee_link).position - base_pos)), 0.1)
    limited = np.isfinite(model.lower[ia]) & np.isfinite(model.upper[ia])
    span = (hi - lo)[ia]

    def score(qa) -> float:
        q = base_q.copy()
        q[ia] = qa
        q = with_mimic(model, q)
        engine.reset(q)
        jac = engine.jacobian(chain.ee_link)[:, ia]
        sv = np.linalg.svd(np.vstack([jac[:3], jac[3:] * reach]), compute_uv=False)
        sv = sv[:min(6, ia.size)]
        conditioning = float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0
        margin = float(np.min(np.minimum(qa - lo[ia], hi[ia] - qa)[limited] / span[limited])) \
            if limited.any() else 0.5
        touching = _touching(engine, chain)
        above = engine.link_pose(chain.ee_link).position[2] - base_pos[2] > 0.05 * reach
        if margin < LIMIT_MARGIN or touching or not above:
            return conditioning - 1.0
        m = np.diag(engine.mass_matrix(q)) + model.armature
        lam = coupling(engine, m, [q])
        return conditioning - 0.02 * max(0.0, lam - COUPLING_OK) \
            - 0.02 * float(np.linalg.norm(qa - base_q[ia])) / np.sqrt(ia.size)

    rng = np.random.default_rng(seed)
    inner_lo, inner_hi = lo[ia] + 0.15 * span, hi[ia] - 0.15 * span
    candidates = [base_q[ia], 0.5 * (lo[ia] + hi[ia])]
    candidates += list(rng.uniform(inner_lo, inner_hi, size=(HOME_SAMPLES, ia.size)))
    scores = [score(c) for c in candidates]
    best = candidates[int(np.argmax(scores))].copy()
    best_score, step = max(scores), 0.2
    for _ in range(HOME_CLIMB):
        trial = np.clip(best + rng.normal(0.0, step, ia.size), inner_lo, inner_hi)
        s = score(trial)
        if s > best_score:
            best, best_score = trial, s
        else:
            step = max(step * 0.99, 0.02)
    home = base_q.copy()
    home[ia] = best
    return with_mimic(model, home)


def goal_region(engine, chain: Chain, home: np.ndarray, seed: int = 0):
    """(centre, half extent) [m] of the module doc's goal box, in the world frame."""
    model = engine.model
    names = list(model.joint_names)
    ia = np.array([names.index(j) for j in chain.arm_joints], dtype=int)
    rng = np.random.default_rng(seed + 1)
    points = []
    for _ in range(GOAL_SAMPLES):
        q = np.array(home, dtype=float)
        q[ia] += rng.uniform(-GOAL_SPREAD, GOAL_SPREAD, ia.size)
        engine.reset(with_mimic(model, np.clip(q, model.lower, model.upper)))
        pos = engine.link_pose(chain.ee_link).position
        if pos[2] > GOAL_FLOOR and not _touching(engine, chain):
            points.append(pos)
    engine.reset(home)
    points = np.array(points) if points else engine.link_pose(chain.ee_link).position[None]
    lo, hi = np.percentile(points, 15, axis=0), np.percentile(points, 85, axis=0)
    return (lo + hi) / 2.0, (hi - lo) / 2.0

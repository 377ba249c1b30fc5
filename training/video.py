"""Side-by-side rollout video: the same policy and seeds in each engine, one panel per engine.

Each engine runs the policy closed loop on its own observations, in lockstep, step by step.
Every frame shows the engines from one camera (framed on the robot and the episodes' goals),
with the step, the end-effector gap between the first two engines in mm and each engine's
success drawn on it; the goal is a red ring, the end effector a blue one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from physics_bridge import viz
from physics_bridge.errors import InvalidArgument
from . import env_id, make_env
from .validate import HELD_OUT_SEED, control_dt

__all__ = ["Recording", "record"]

NAMES = {"mujoco": "MuJoCo", "pybullet": "PyBullet"}
GOAL_COLOR, EE_COLOR = (220, 30, 30), (30, 90, 220)
OK_COLOR, FAIL_COLOR, RUN_COLOR = (20, 140, 40), (200, 30, 30), (20, 20, 20)
HOLD_S = 0.6  # [s] the last frame of an episode stays this long, so the outcome can be read


@dataclass
class Recording:
    """What `record` made. frames: RGB (height, width, 3) uint8, one per control step plus the
    held end of each episode; stills: backend -> its panel at the end of the first episode;
    gaps_mm: per episode, the end-effector gap per step [mm]."""

    env: str
    backends: tuple
    seeds: tuple
    fps: float
    frames: list = field(repr=False)
    stills: dict = field(repr=False)
    success: dict
    gaps_mm: list = field(repr=False)
    seconds: float = 0.0
    path: Path | None = None

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of every frame [px]."""
        h, w = self.frames[0].shape[:2]
        return w, h


def _bridge(env):
    u = env.unwrapped
    if getattr(u, "engine", None) is None or not hasattr(u, "ee_pose"):
        raise InvalidArgument(f"{env_id(getattr(u, 'spec', None) and u.spec.id or 'env')}: the "
                              "video needs a physics_bridge env (Reach, Pick, ReachAvoid)")
    return u


def _goal(info) -> np.ndarray | None:
    goal = info.get("goal")
    return None if goal is None else np.asarray(goal, dtype=float).reshape(3)


def _camera(envs, seeds, width, height) -> viz.Camera:
    """One camera for every engine and episode: framed on the first engine's robot at the
    start pose and on every episode's goal."""
    first = envs[0]
    goals = []
    for s in seeds:
        _, info = first.reset(seed=int(s))
        goal = _goal(info)
        if goal is not None:
            goals.append(goal)
    return viz.camera_for_engine(_bridge(first).engine, width, height, extra_points=goals)


def _panel(env, camera, title, status, color, goal) -> np.ndarray:
    u = _bridge(env)
    image = u.engine.render(**camera.kwargs())
    marks = [camera.project([u.ee_pose()[0]])]
    image = viz.draw_markers(image, marks[0], EE_COLOR, radius=4)
    if goal is not None:
        image = viz.draw_markers(image, camera.project([goal]), GOAL_COLOR, radius=6)
    return viz.annotate(image, [title, status], colors=[RUN_COLOR, color])


def record(policy, env: str = "Reach", backends: Sequence[str] = ("mujoco", "pybullet"),
           episodes: int = 3, seed: int = HELD_OUT_SEED, path=None, width: int = 320,
           height: int = 240, env_kwargs: dict | None = None,
           progress: Callable | None = None) -> Recording:
    """Run `episodes` episodes (seeds seed, seed+1, ...) of `policy` in every backend side by
    side and, if `path` (.mp4 or .gif) is given, write the video there.

    `policy` is a Policy or a path for `training.policy.load_policy`; width and height are one
    engine's panel [px] (each frame costs one render per engine, the bulk of the time on a
    software renderer); `progress` is called once per episode."""
    from .policy import Policy, load_policy

    backends = tuple(backends)
    if not backends or len(set(backends)) != len(backends):
        raise InvalidArgument(f"record needs distinct backends, got {backends}")
    if int(episodes) < 1:
        raise InvalidArgument(f"the video needs at least 1 episode, got {episodes}")
    if path is not None:
        path = viz.check_video_path(path)
    pol = policy if isinstance(policy, Policy) else load_policy(policy)
    seeds = tuple(range(int(seed), int(seed) + int(episodes)))
    started = time.perf_counter()
    envs = []
    try:
        for b in backends:
            envs.append(make_env(env, b, **(env_kwargs or {})))
        for e in envs:
            _bridge(e)
            pol.check_env(e)  # before any episode: a policy for another env fails here
        fps = 1.0 / control_dt(envs[0])
        camera = _camera(envs, seeds, width, height)
        frames, stills, gaps = [], {}, []
        success = {b: [] for b in backends}
        for k, s in enumerate(seeds):
            obs, goal, done, ok = [], [], [False] * len(envs), [False] * len(envs)
            for e in envs:
                o, info = e.reset(seed=s)
                obs.append(o)
                goal.append(_goal(info))
            step, episode_gaps = 0, []
            while True:
                ee = [_bridge(e).ee_pose()[0] for e in envs]
                gap_mm = 1000 * float(np.linalg.norm(ee[0] - ee[1])) if len(ee) > 1 else None
                episode_gaps.append(gap_mm)
                panels = []
                for i, (e, b) in enumerate(zip(envs, backends)):
                    state = ("success" if ok[i] else "failed" if done[i] else "running")
                    color = OK_COLOR if ok[i] else FAIL_COLOR if done[i] else RUN_COLOR
                    panels.append(_panel(e, camera, NAMES.get(b, b), state, color, goal[i]))
                banner = (f"{env_id(env).split('/')[-1]}  episode {k + 1}/{len(seeds)} "
                          f"(seed {s})  step {step}"
                          + (f"  end-effector gap {gap_mm:.3f} mm" if gap_mm is not None
                             else ""))
                row = viz.side_by_side(panels)
                frames.append(viz.stack([viz.label_bar(row.shape[1], banner), row], gap=0))
                if all(done):
                    break
                for i, e in enumerate(envs):
                    if done[i]:
                        continue
                    obs[i], _, terminated, truncated, info = e.step(pol.act(obs[i]))
                    done[i] = bool(terminated or truncated)
                    ok[i] = bool(info.get("is_success", False))
                step += 1
            frames += [frames[-1]] * int(round(HOLD_S * fps))
            if progress:
                progress()
            if k == 0:
                stills = dict(zip(backends, panels))
            for b, flag in zip(backends, ok):
                success[b].append(flag)
            gaps.append(episode_gaps)
    finally:
        for e in envs:
            e.close()
    rec = Recording(env_id(env), backends, seeds, fps, frames, stills, success, gaps,
                    time.perf_counter() - started)
    if path is not None:
        rec.path = viz.write_video(path, frames, fps)
        rec.seconds = time.perf_counter() - started
    return rec

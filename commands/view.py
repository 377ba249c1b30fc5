"""`physics-bridge view`: a robot in the engines' own interactive viewers, side by side.

Without a policy each engine holds the robot's home pose under PD control with gravity
compensation and sways the joints slowly around it; with `--policy DIR --env TASK` the policy
acts on the first engine's observations and every engine executes the same actions, so the
windows differ only by the physics. `--offscreen OUTDIR` writes the frames to a folder instead
of opening windows (for machines without a display).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import physics_bridge as pb
from physics_bridge import viz
from physics_bridge.errors import InvalidArgument, ModelLoadError, PhysicsBridgeError
from physics_bridge.outputs import OutputFolder
from physics_bridge.robots import ROBOTS, bundled_robot, robot_spec
from physics_bridge.viz.viewer import Snapshot, open_window, prestart, require_display

BACKEND_CHOICES = ("mujoco", "pybullet", "both")
FRAMES = "frames.json"  # the frames, their rate and the camera
CONTROL_DT = 0.04           # [s] one control step, the envs' 25 Hz
SWAY_PERIOD = 4.0           # [s]
SWAY_AMPLITUDE = 0.3        # [rad] at most, and at most a quarter of the joint's range
OMEGA = 20.0                # [rad/s] PD bandwidth for a robot without registry gains
OFFSCREEN_SECONDS = 2.0     # [s] of frames written by --offscreen when --seconds is not given
HOLD_STEPS = 12             # control steps an episode's end stays on screen (0.5 s)


@dataclass(frozen=True)
class Target:
    """What to load: the ROBOT argument, the model file, and the robot's spec (home, gains,
    arm joints) when one can be had: the registry's, or one derived from a URDF."""

    arg: str
    path: Path
    spec: object | None

    @property
    def home(self):
        return None if self.spec is None else list(self.spec.home)


def resolve(robot: str) -> Target:
    if robot in ROBOTS:
        spec = bundled_robot(robot)
        return Target(robot, spec.path, spec)
    path = Path(robot)
    if not path.is_file():
        raise ModelLoadError(robot, "not a bundled robot name nor a file",
                             hint=f"Give one of {', '.join(ROBOTS)}, a URDF or an MJCF file")
    if path.suffix.lower() not in (".urdf", ".xml"):
        raise ModelLoadError(robot, "expected a .urdf or an MJCF .xml file")
    try:
        spec = robot_spec(path) if path.suffix.lower() == ".urdf" else None
    except PhysicsBridgeError:  # no spec to derive (e.g. PyBullet refuses it): view it as is
        spec = None
    return Target(robot, path, spec)


class Sway:
    """No policy: each engine tracks the same slow joint sway around home (PD + gravity)."""

    def __init__(self, target: Target, backends):
        self.engines = []
        try:
            for b in backends:
                self.engines.append(pb.make_engine(b, target.path, home=target.home))
        except BaseException:
            self.close()
            raise
        eng = self.engines[0]
        self.substeps = max(1, round(CONTROL_DT / eng.dt))
        self.home = eng.reset().q.copy()
        span = np.where(np.isfinite(eng.model.upper - eng.model.lower),
                        eng.model.upper - eng.model.lower, 2 * math.pi)
        self.amplitude = np.minimum(SWAY_AMPLITUDE, span / 4)
        if target.spec is not None and target.spec.kp:
            arm = set(target.spec.arm_joints)
            # fingers (and any joint off the arm) stay where they are
            self.amplitude[[name not in arm for name in eng.joint_names]] = 0.0
            self.kp, self.kd = target.spec.gains()
        else:
            # critically damped at OMEGA on each joint's own inertia at home
            inertia = np.maximum(np.diag(eng.mass_matrix(self.home)), 1e-4)
            self.kp, self.kd = inertia * OMEGA ** 2, 2 * inertia * OMEGA
        self.phase = np.linspace(0, math.pi, eng.n_joints, endpoint=False)
        self.steps = 0

    def advance(self) -> list[str]:
        self.steps += 1
        t = self.steps * CONTROL_DT
        q_des = self.home + self.amplitude * np.sin(2 * math.pi * t / SWAY_PERIOD + self.phase)
        q_des = np.clip(q_des, self.engines[0].model.lower, self.engines[0].model.upper)
        for e in self.engines:
            e.apply_pd_control(q_des, kp=self.kp, kd=self.kd, gravity_compensation=True)
            e.step(self.substeps)
        return [f"t {t:5.2f} s  sway around home"]

    def markers(self):
        return ()

    def close(self):
        for e in self.engines:
            e.close()


class PolicyRun:
    """A policy in a task env per engine; the first engine's observations choose the actions
    that every engine executes. An episode ends in every engine when it ends in the first."""

    def __init__(self, target: Target, backends, policy_path, env: str, seed: int):
        from training import make_env
        from training.policy import load_policy

        if target.spec is None:
            raise InvalidArgument(f"--policy runs a task env, which needs a robot it can "
                                  f"derive a spec for (a bundled name or a URDF); {target.arg} "
                                  "is neither")
        self.policy = load_policy(policy_path)
        self.envs = []
        try:
            for b in backends:
                self.envs.append(make_env(env, b, robot=target.arg))
                self.policy.check_env(self.envs[-1], robot_arg="the ROBOT argument")
            self.policy.warn_of_another_task(self.envs[0])
        except BaseException:
            self.close()
            raise
        self.engines = [e.unwrapped.engine for e in self.envs]
        self.seed, self.episode, self.successes = int(seed), 0, 0
        self._holding, self._line = 0, []
        self._reset()

    def _reset(self):
        self.obs, self.goal, self.steps = None, None, 0
        for k, e in enumerate(self.envs):
            obs, info = e.reset(seed=self.seed + self.episode)
            if k == 0:
                self.obs, self.goal = obs, info.get("goal")

    def advance(self) -> list[str]:
        if self._holding:  # the episode's end stays on screen before the next one starts
            self._holding -= 1
            if not self._holding:
                self.episode += 1
                self._reset()
            return self._line
        action = self.policy.act(self.obs)
        outcomes = []
        for k, e in enumerate(self.envs):
            obs, _, terminated, truncated, info = e.step(action)
            outcomes.append((terminated or truncated, bool(info.get("is_success"))))
            if k == 0:
                self.obs = obs
        self.steps += 1
        done, success = outcomes[0]
        self._line = [f"episode {self.episode + 1} (seed {self.seed + self.episode})  step "
                      f"{self.steps}  " + "  ".join(f"{e.unwrapped.backend} "
                                                    f"{'success' if s else '...'}"
                                                    for e, (_, s) in zip(self.envs, outcomes))]
        if done:
            self.successes += success
            self._holding = HOLD_STEPS
        return self._line

    def markers(self):
        return () if self.goal is None else (self.goal,)

    def close(self):
        for e in self.envs:
            e.close()


def _gap_mm(engines) -> float | None:
    """The largest distance between the same link in the first two engines [mm]."""
    if len(engines) < 2:
        return None
    a, b = engines[:2]
    return 1000 * max(float(np.linalg.norm(np.asarray(a.link_pose(n).position)
                                            - np.asarray(b.link_pose(n).position)))
                      for n in a.link_names)


def _texts(engines, lines) -> tuple:
    gap = _gap_mm(engines)
    return tuple(lines + ([f"largest link gap {engines[0].backend}-{engines[1].backend} "
                           f"{gap:.3f} mm"] if gap is not None else []))


def _camera(run, width, height, fit: bool) -> viz.Camera:
    return viz.camera_for_engine(run.engines[0], width, height, extra_points=run.markers(),
                                 fit=fit)


def run_windows(run, seconds: float | None, width: int, height: int, loaded: float,
                started: dict | None = None) -> dict:
    """Open one window per engine, step them in real time until a window is closed (or for
    `seconds`), and return the measured figures. `loaded` is when the model had loaded
    (perf_counter); `started` holds windows opened before that (`prestart`)."""
    # no fitting by offscreen masks: MuJoCo's offscreen context alone took a second here, and
    # the user moves a window's camera at will
    camera = _camera(run, width, height, fit=False)
    started = dict(started or {})
    windows = list(started.values())
    try:
        # PyBullet's window (in its own process) gets its scene first and loads it while the
        # other window opens here
        opened = {}
        for k in sorted(range(len(run.engines)),
                        key=lambda k: run.engines[k].backend != "pybullet"):
            engine = run.engines[k]
            opened[k] = open_window(engine, camera, started.pop(engine.backend, None))
            if opened[k] not in windows:
                windows.append(opened[k])
        windows = [opened[k].wait_open() for k in range(len(run.engines))]
        texts = _texts(run.engines, [])
        for w, e in zip(windows, run.engines):
            w.show(Snapshot.of(e, run.markers(), texts))
        open_s = time.perf_counter() - loaded
        print(f"viewer open {open_s:.2f} s after the model loaded "
              f"({', '.join(f'{e.backend} {w.open_seconds:.2f} s' for e, w in zip(run.engines, windows))})",
              flush=True)
        t0, steps = time.perf_counter(), 0
        while all(w.is_open() for w in windows):
            if seconds is not None and time.perf_counter() - t0 >= seconds:
                break
            lines = run.advance()
            steps += 1
            texts = _texts(run.engines, lines)
            for w, e in zip(windows, run.engines):
                w.show(Snapshot.of(e, run.markers(), texts))
            # real time: wait for the next control tick (a slow renderer just runs slower)
            lag = t0 + steps * CONTROL_DT - time.perf_counter()
            if lag > 0:
                time.sleep(lag)
        elapsed = time.perf_counter() - t0
    finally:
        for w in windows:
            w.close()
    return {"open_seconds": open_s, "steps": steps, "seconds": elapsed,
            "simulated_seconds": steps * CONTROL_DT}


def run_offscreen(run, folder: OutputFolder, seconds: float, width: int, height: int) -> dict:
    """Step like the windows would for `seconds` and write one PNG per control step, the
    engines side by side, plus frames.json, into `folder` (made before the model loads, so a
    bad --offscreen path fails at once)."""
    camera = _camera(run, width, height, fit=True)
    n = max(1, int(round(seconds / CONTROL_DT)))
    tmp = folder.stage()
    try:
        started = time.perf_counter()
        names, lines = [], []
        for k in range(n + 1):
            if k:
                lines = run.advance()
            texts = _texts(run.engines, lines)
            panels = []
            for e in run.engines:
                image = e.render(**camera.kwargs())
                image = viz.draw_markers(image, camera.project(list(run.markers())))
                panels.append(viz.annotate(image, [e.backend, *texts]))
            names.append(f"frame_{k:05d}.png")
            viz.write_image(tmp / names[-1], viz.side_by_side(panels))
        manifest = {"backends": [e.backend for e in run.engines], "frames": names,
                    "fps": 1 / CONTROL_DT, "camera": {"eye": camera.eye, "target": camera.target,
                                                     "fovy": camera.fovy}}
        (tmp / FRAMES).write_text(json.dumps(manifest, indent=2) + "\n")
        folder.commit(tmp)
    except BaseException:
        folder.discard()
        raise
    return {"frames": len(names), "seconds": time.perf_counter() - started,
            "outdir": folder.path}


def _run(args) -> int:
    backends = list(pb.available_backends()) if args.backend == "both" else [args.backend]
    if args.backend == "both" and len(backends) < 2:
        raise InvalidArgument(f"--backend both needs two engines; installed: {backends}")
    if args.seconds is not None and not args.seconds > 0:
        raise InvalidArgument(f"--seconds must be > 0, got {args.seconds}")
    if (args.policy is None) != (args.env is None):
        raise InvalidArgument("--policy and --env go together: --policy DIR --env Reach")
    if args.offscreen is None:
        require_display()  # before loading anything: the user learns about --offscreen at once
        folder = None
    else:
        folder = OutputFolder(args.offscreen, "view", force=args.force, what="--offscreen")
    target = resolve(args.robot)  # an MJCF runs in PyBullet as its URDF twin, as everywhere
    # PyBullet's window process starts now, so that it opens while the model loads here
    early = {} if args.offscreen is not None else {
        b: w for b in backends if (w := prestart(b, args.width, args.height)) is not None}
    try:
        run = (PolicyRun(target, backends, args.policy, args.env, args.seed) if args.policy
               else Sway(target, backends))
    except BaseException:
        for w in early.values():
            w.close()
        raise
    loaded = time.perf_counter()
    try:
        if args.offscreen is not None:
            r = run_offscreen(run, folder, args.seconds or OFFSCREEN_SECONDS, args.width,
                              args.height)
            print(f"wrote {r['frames']} frames of {', '.join(backends)} to {r['outdir']} in "
                  f"{r['seconds']:.1f} s")
        else:
            r = run_windows(run, args.seconds, args.width, args.height, loaded, early)
            print(f"stepped {r['simulated_seconds']:.2f} s of simulation in {r['seconds']:.2f} s "
                  f"({r['steps']} control steps); closed")
    finally:
        run.close()
    return 0


def add_commands(subparsers) -> None:
    from training.validate import HELD_OUT_SEED

    p = subparsers.add_parser(
        "view", help="the robot in MuJoCo's and PyBullet's own viewers, side by side",
        description=__doc__.split("\n\n")[0])
    p.add_argument("robot", metavar="ROBOT", help=f"a bundled robot ({', '.join(ROBOTS)}), a "
                   "URDF or an MJCF file")
    p.add_argument("--backend", choices=BACKEND_CHOICES, default="both",
                   help="one engine, or both in two synchronised windows (default)")
    p.add_argument("--policy", metavar="DIR", help="a trained policy to run live (needs --env)")
    p.add_argument("--env", metavar="TASK", help="the policy's task, e.g. Reach")
    p.add_argument("--seed", type=int, default=HELD_OUT_SEED, help="first episode seed")
    p.add_argument("--seconds", type=float, default=None,
                   help="close after this long (default: when a window is closed; "
                   f"{OFFSCREEN_SECONDS:g} s with --offscreen)")
    p.add_argument("--offscreen", metavar="OUTDIR", help="write PNG frames to OUTDIR instead "
                   "of opening windows (no display needed)")
    p.add_argument("--force", action="store_true", help="write into a non-empty --offscreen "
                   "folder that view did not write (nothing in it is deleted)")
    p.add_argument("--width", type=int, default=640, help="window or frame width [px]")
    p.add_argument("--height", type=int, default=480, help="window or frame height [px]")
    p.set_defaults(func=_run)

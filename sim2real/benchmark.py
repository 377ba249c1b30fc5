"""s2r-benchmark: blind check of the diagnosis on hardware-proxy logs with hidden effects.

Each case draws a robot, an effect (or none: a null case), a location and a realistic
magnitude, runs the proxy, and diagnoses the log without the label.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from physics_bridge.errors import InvalidArgument
from physics_bridge.robots import bundled_robot
from .diagnose import Settings, diagnose_log
from .effects import EFFECT_NAMES, JOINT_LOCAL_EFFECTS
from .proxy import (
    HiddenEffect,
    MultiSine,
    controller_gains,
    logged_joints,
    reference_torques,
    run_proxy,
    work_pose,
)

log = logging.getLogger(__name__)

ROBOTS = ("panda", "iiwa")  # the bundled arms the benchmark was validated on
NULL = "none"

# Joints (0-based, among the logged ones) where an effect is observable from joint torques and
# positions. A vertical first axis makes an encoder offset invisible to gravity, and the wrist
# joints carry so little load that a realistic offset moves gravity torques by < 0.02 N·m.
# Elasticity needs a joint with a large torque; backlash one whose torque changes sign and
# that carries enough inertia for the take-up of the play to show (the light wrists do not).
OBSERVABLE = {
    "encoder_offset": (1, 2, 3),
    "joint_elasticity": (1, 3),
    "backlash": (0, 2),
}
MASS_LINKS = (1, 2, 3, 4)   # child links of these logged joints get a mass error


def robot_path(name: str) -> str:
    if name not in ROBOTS:
        raise InvalidArgument(f"unknown robot {name!r}; choose from {', '.join(ROBOTS)}")
    return str(bundled_robot(name).path)


@dataclass
class Case:
    robot: str
    effect: HiddenEffect | None
    seed: int

    @property
    def label(self) -> str:
        return self.effect.name if self.effect else NULL


def draw_case(rng: np.random.Generator, robot: str, seed: int, null_fraction: float,
              excitation: MultiSine, duration: float) -> Case:
    """One random case: a hidden effect with a realistic magnitude, or a null case."""
    import physics_bridge as pb
    if rng.random() < null_fraction:
        return Case(robot, None, seed)
    name = str(rng.choice(EFFECT_NAMES))
    model = pb.load_robot_model(robot_path(robot))
    idx = logged_joints(model)
    names = [model.joint_names[i] for i in idx]
    def pick(pool) -> int:
        return int(rng.choice(pool))

    if name == "joint_friction":
        j = pick(range(len(idx)))
        big = j < 4
        e = HiddenEffect(name, names[j], params={
            "coulomb": rng.uniform(0.8, 2.5) if big else rng.uniform(0.2, 0.6),
            "viscous": rng.uniform(0.3, 1.5) if big else rng.uniform(0.05, 0.3)})
    elif name == "armature":
        j = pick(range(len(idx)))
        e = HiddenEffect(name, names[j], params={
            "inertia": rng.uniform(0.1, 0.3) if j < 4 else rng.uniform(0.03, 0.1)})
    elif name == "actuation_delay":
        e = HiddenEffect(name, params={"delay": float(rng.integers(2, 5)) * 1e-3})
    elif name == "torque_saturation":
        j = pick(range(len(idx)))
        e = HiddenEffect(name, names[j], params={"fraction": rng.uniform(0.75, 0.9)})
    elif name == "backlash":
        j = pick(OBSERVABLE["backlash"])
        nominal = pb.make_engine("mujoco", model, dt=1e-3, ground=False)
        kp = controller_gains(nominal, work_pose(model))[0][idx[j]]
        nominal.close()
        width = rng.uniform(0.004, 0.01)
        # a play taken up over a torque band narrower than kp·width would make the encoder
        # feedback loop unstable (a limit cycle the PD controller cannot damp)
        e = HiddenEffect(name, names[j], params={"width": width,
                                                 "band": kp * width * rng.uniform(1.0, 1.6)})
    elif name == "encoder_offset":
        j = pick(OBSERVABLE["encoder_offset"])
        e = HiddenEffect(name, names[j], params={
            "offset": float(rng.choice([-1, 1]) * rng.uniform(0.015, 0.04))})
    elif name == "payload_mass":
        e = HiddenEffect(name, params={"mass": rng.uniform(0.5, 2.0), "com": [
            rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(0.1, 0.2)]})
    elif name == "link_mass_error":
        j = pick(MASS_LINKS)
        e = HiddenEffect(name, link=model.joints[idx[j]].child, params={
            "ratio": float(1 + rng.choice([-1, 1]) * rng.uniform(0.15, 0.35))})
    elif name == "joint_elasticity":
        j = pick(OBSERVABLE["joint_elasticity"])
        # the magnitude is a deflection at the trajectory's peak torque, 0.2-0.6 degrees
        # (harmonic drives), rather than a stiffness that a lightly loaded joint would hide
        nominal = pb.make_engine("mujoco", model, dt=1e-3, ground=False)
        peak = np.abs(reference_torques(nominal, excitation, idx, duration)[:, j]).max()
        nominal.close()
        e = HiddenEffect(name, names[j], params={
            "stiffness": peak / np.deg2rad(rng.uniform(0.2, 0.6))})
    else:  # base_tilt
        angle, axis = np.deg2rad(rng.uniform(1.0, 3.0)), rng.uniform(0, 2 * np.pi)
        e = HiddenEffect(name, params={"angle_x": angle * np.cos(axis),
                                       "angle_y": angle * np.sin(axis)})
    return Case(robot, e, seed)


def run_benchmark(cases: int = 50, seed: int = 0, robots=("panda", "iiwa"),
                  duration: float = 12.0, null_fraction: float = 0.2, backend: str = "mujoco",
                  settings: Settings | None = None, progress=None, executor=None) -> dict:
    """Run `cases` blind cases and return the scores and the per-case results.

    The cases are drawn here, in order, from one generator; each case's simulation and
    diagnosis is a job on `executor` (physics_bridge.parallel; default serial), so the scores
    do not depend on where the cases ran.
    """
    import physics_bridge as pb
    from dataclasses import asdict

    from physics_bridge.parallel import run_jobs
    if cases < 1:
        raise InvalidArgument(f"--cases must be >= 1, got {cases}")
    rng = np.random.default_rng(seed)
    jobs = []
    for i in range(cases):
        robot = robots[i % len(robots)]
        urdf = robot_path(robot)
        case_seed = seed * 100003 + i
        excitation = MultiSine.random(pb.load_robot_model(urdf), np.random.default_rng(case_seed))
        case = draw_case(rng, robot, case_seed, null_fraction, excitation, duration)
        jobs.append({"case": i, "robot": robot, "seed": case.seed, "duration": duration,
                     "backend": backend, "settings": asdict(settings or Settings()),
                     "effect": _plain(asdict(case.effect)) if case.effect else None})
    # `progress` wraps an iterable (a bar over the cases): one item taken per finished case
    bar = iter(progress(range(cases)) if progress is not None else ())
    sweep = run_jobs(benchmark_case, jobs, executor, tick=lambda n=1: next(bar, None),
                     describe=lambda j: f"case {j['case']} ({j['robot']}, seed {j['seed']})")
    for _ in bar:  # let the bar finish
        pass
    return score(sweep.results)


def benchmark_case(job: dict) -> dict:
    """One case (on any worker): the proxy's log with the case's hidden effect, diagnosed blind."""
    import physics_bridge as pb

    urdf = robot_path(job["robot"])
    excitation = MultiSine.random(pb.load_robot_model(urdf), np.random.default_rng(job["seed"]))
    e = HiddenEffect(**job["effect"]) if job["effect"] else None
    traj = run_proxy(urdf, [e] if e else [], duration=job["duration"], seed=job["seed"],
                     backend=job["backend"], excitation=excitation)
    diag = diagnose_log(urdf, traj, backend=job["backend"], settings=Settings(**job["settings"]))
    top = diag.findings[0] if diag.findings else None
    where_true = None if e is None else (e.link if e.name == "link_mass_error" else e.joint)
    where_found = None if top is None else (top["link"] if top["effect"] == "link_mass_error"
                                            else top["joint"])
    result = {
        "robot": job["robot"], "truth": e.name if e else NULL, "truth_location": where_true,
        "truth_params": e.params if e else {},
        "found": top["effect"] if top else NULL, "found_location": where_found,
        "found_params": top["params"] if top else {},
        "reduction": top["reduction"] if top else None, "n_findings": len(diag.findings),
        "runtime": round(diag.runtime, 2)}
    log.info("case %d %s: truth %s@%s found %s@%s", job["case"], job["robot"], result["truth"],
             where_true, result["found"], where_found)
    return _plain(result)


def _plain(value):
    """numpy scalars and arrays as Python numbers and lists (a job's result is JSON-able)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def score(results: list) -> dict:
    """Top-1 effect accuracy, joint accuracy, null false positives, reductions, confusion."""
    effect_cases = [r for r in results if r["truth"] != NULL]
    null_cases = [r for r in results if r["truth"] == NULL]
    correct = [r for r in effect_cases if r["found"] == r["truth"]]
    local = [r for r in effect_cases if r["truth"] in JOINT_LOCAL_EFFECTS]
    local_ok = [r for r in local if r["found_location"] == r["truth_location"]]
    links = [r for r in effect_cases if r["truth"] == "link_mass_error"]
    labels = [NULL, *EFFECT_NAMES]
    confusion = {t: {f: 0 for f in labels} for t in labels}
    for r in results:
        confusion[r["truth"]][r["found"]] += 1
    reds = [r["reduction"] for r in correct if r["reduction"] is not None]
    def frac(part, whole):
        return len(part) / len(whole) if whole else None

    return {
        "cases": len(results), "effect_cases": len(effect_cases), "null_cases": len(null_cases),
        "top1_accuracy": frac(correct, effect_cases),
        "joint_accuracy": frac(local_ok, local),
        "link_accuracy": frac([r for r in links if r["found_location"] == r["truth_location"]],
                              links),
        "null_clean_rate": frac([r for r in null_cases if r["n_findings"] == 0], null_cases),
        "null_false_positives": sum(1 for r in null_cases if r["n_findings"] > 0),
        "mean_reduction_correct": float(np.mean(reds)) if reds else None,
        "confusion": confusion, "results": results,
    }


def format_scores(s: dict) -> str:
    def pct(v) -> str:
        return "n/a" if v is None else f"{100 * v:.1f}%"

    lines = [
        f"cases: {s['cases']} ({s['effect_cases']} with an effect, {s['null_cases']} null)",
        f"top-1 effect accuracy: {pct(s['top1_accuracy'])}",
        f"joint accuracy (joint-local effects): {pct(s['joint_accuracy'])}",
        f"link accuracy (link_mass_error): {pct(s['link_accuracy'])}",
        (f"null cases with no finding: {pct(s['null_clean_rate'])} "
         f"({s['null_false_positives']} false positives)"),
        f"mean held-out reduction, correctly named: {pct(s['mean_reduction_correct'])}",
        "confusion matrix (rows: hidden effect, columns: top finding):",
    ]
    labels = list(s["confusion"])
    short = {n: n[:6] for n in labels}
    lines.append(" " * 18 + " ".join(f"{short[c]:>6}" for c in labels))
    for t in labels:
        row = s["confusion"][t]
        if sum(row.values()) == 0:
            continue
        lines.append(f"{t:>18}" + " ".join(f"{row[c]:>6}" for c in labels))
    return "\n".join(lines)

"""`physics-bridge check ROBOT`: load a robot in both engines and print how closely they agree,
and, where they do not, which feature one engine emulates or lacks explains the gap.

ROBOT is a bundled name or any model file; an MJCF file runs in MuJoCo as it is and in PyBullet
as its URDF twin (`physics_bridge.model.mjcf_twin`), whose conversion comes first. Its home (the registry's, or the one derived from the
model) is where the battery runs, with PD gains from M(q) there inside the stability bound of
the step (`physics_bridge.gains`); where 1 ms cannot hold the target bandwidth the step is
halved and the report says so. Exit 0 when every check passes or every failing one is explained
(`agreement.explain`), 1 otherwise.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from physics_bridge import agreement, available_backends, load_robot_model, make_engine
from physics_bridge.agreement import BOX_FORCE_RTOL, TARGETS
from physics_bridge.drive_profile import find_profile, profile_path
from physics_bridge.errors import BackendNotAvailable
from physics_bridge.model.mjcf_twin import converted
from physics_bridge.model.source import is_mjcf
from physics_bridge.robots import resolve_robot, robot_spec


class AgreementReport(dict):
    """run_check()'s JSON-ready result; `traces` maps each backend to its PD-tracking joint
    trajectory (steps, joints) for plots, and `joint_names` names the columns."""

    def __init__(self, data: dict, traces: dict, joint_names: list):
        super().__init__(data)
        self.traces, self.joint_names = traces, joint_names


def run_check(robot, dt: float = 0.001, duration: float = 5.0, n_configs: int = 20,
              progress=None, home=None, explain: bool = True) -> AgreementReport:
    """The full battery on `robot` (a bundled name or a model file), and the explanation of any
    trajectory check that misses its target."""
    backends = available_backends()
    if len(backends) < 2:
        raise BackendNotAvailable(
            f"check compares two engines; installed: {backends}. pip install mujoco pybullet")
    say = progress or (lambda msg: None)
    say("reading the robot")
    conversion = _mjcf_twin(robot, say)
    gripper = ()
    if home is None:
        spec = robot_spec(robot)
        path, home, gripper = spec.path, spec.home, spec.gripper_joints
    else:
        path = resolve_robot(robot)[0]
    model = load_robot_model(path, home=home)
    drive = _drive_profile(path, model)
    say("loading the robot in both engines")
    engines = [make_engine(b, model, dt=dt, ground=False) for b in backends[:2]]
    try:
        started = time.perf_counter()
        gains, step = agreement.battery_gains(engines[0], model.home, dt)
        if step != dt:
            for eng in engines:
                eng.close()
            engines = [make_engine(b, model, dt=step, ground=False) for b in backends[:2]]
        inertials = agreement.link_inertial_table(engines)
        say(f"dynamics at {n_configs} random configurations")
        dyn = agreement.compare_dynamics(engines[0], engines[1], n_configs)
        say(f"PD tracking of a {duration:g} s multi-sine at dt = {step * 1e3:g} ms, and a fall")
        gaps, traces, diverged = agreement.run_trajectory_checks(engines, gains, duration,
                                                                 gripper=gripper)
        say("resting box")
        boxes = {b: agreement.resting_box_force(b) for b in backends[:2]}
        implicit = {e.backend: getattr(e, "implicit_joint_dynamics", False) for e in engines}
    finally:
        for eng in engines:
            eng.close()
    measured = {
        "gravity_rel": dyn.gravity, "mass_matrix_rel": dyn.mass_matrix,
        "inverse_dynamics_rel": dyn.inverse_dynamics,
        **{k: gaps[k] for k in agreement.TRAJECTORY_CHECKS},
    }
    passed = {k: measured[k] <= TARGETS[k] for k in TARGETS}
    weight = 2.0 * 9.81  # the battery's box is 2 kg
    box_ok = {b: abs(f - weight) <= BOX_FORCE_RTOL * weight and n[2] > 0.99
              for b, (f, n) in boxes.items()}
    failing = {k: measured[k] for k, ok in passed.items() if not ok}
    explanations = []
    if failing and explain:
        say("re-running the failing checks with one feature off at a time")
        explanations = agreement.explain(model, backends, failing, step, gains, duration,
                                         gripper=gripper)
    explained_checks = {k for e in explanations if e.explains for k in e.after}
    all_passed = not failing and all(box_ok.values())
    explained = bool(failing) and set(failing) <= explained_checks and all(box_ok.values())
    result = {
        "robot": str(path), "backends": backends[:2], "dt": step, "dt_requested": dt,
        "home": model.home.tolist(),
        "gains": {"bandwidth_rad_s": gains.omega, "max_stable_bandwidth_rad_s": gains.omega_max,
                  "coupling": gains.lam, "kp": gains.kp.tolist(), "kd": gains.kd.tolist()},
        "implicit_joint_dynamics": implicit,
        "links": inertials, "measured": measured, "targets": TARGETS, "passed": passed,
        "pd_per_joint_rms": dict(zip(model.joint_names, gaps["pd_per_joint"].tolist()))
        if "pd_per_joint" in gaps else {}, "diverged": diverged,
        "fall_held_joints": list(gaps.get("fall_held", ())),
        "box_normal_force": {b: {"force": f, "normal": n.tolist(), "ok": box_ok[b]}
                             for b, (f, n) in boxes.items()},
        "all_passed": all_passed, "explanations": [e.to_dict() for e in explanations],
        "explained": explained, "ok": all_passed or explained,
        "seconds": time.perf_counter() - started,
        "drive_profile": drive,
        "mjcf": None if conversion is None else {
            "urdf_twin": str(conversion.urdf), "root_link": conversion.root_link,
            "without_urdf_equivalent": [u.to_dict() for u in conversion.unsupported
                                        if u.severity == "warning"]},
    }
    return AgreementReport(result, traces, list(model.joint_names))


def _drive_profile(path, model) -> str | None:
    """The drive profile beside the model file (`diagnose --write-model` writes one), read and
    checked against the model's joints as `make_engine` will read it, or None. The battery
    does not apply it: it compares the two engines, and a profile acts alike in both."""
    if not Path(path).is_file() or find_profile(path, model.joint_names) is None:
        return None
    return str(profile_path(path))


def _mjcf_twin(robot, say):
    """For an MJCF robot, its URDF twin (what PyBullet runs), made first: an MJCF that URDF
    cannot express is refused naming the element before any engine loads it."""
    path = resolve_robot(robot)[0]
    if not path.is_file() or not is_mjcf(path):
        return None
    say("converting the MJCF to URDF for PyBullet")
    return converted(path)


def print_report(result: dict, console) -> None:
    from rich.table import Table

    a, b = result["backends"]
    links = Table(title=f"Per-link inertials ({a} vs {b})")
    for col in ("link", f"mass {a} [kg]", f"mass {b} [kg]", "Δmass", "ΔCOM [m]", "Δinertia"):
        links.add_column(col, justify="right" if col != "link" else "left")
    for row in result["links"]:
        mass_b = "fixed base" if row["fixed_base"] else f"{row[b]['mass']:.4f}"
        links.add_row(row["link"], f"{row[a]['mass']:.4f}", mass_b,
                      f"{row['mass_diff']:.1e}", f"{row['com_diff']:.1e}",
                      f"{row['inertia_diff']:.1e}")
    console.print(links)
    checks = Table(title="Cross-engine agreement")
    for col in ("check", "measured", "target", ""):
        checks.add_column(col)
    labels = {
        "gravity_rel": "gravity torques (relative)", "mass_matrix_rel": "mass matrix (relative)",
        "inverse_dynamics_rel": "inverse dynamics (relative)",
        "pd_rms_rad": "PD tracking RMS [rad]", "pd_max_rad": "PD tracking max [rad]",
        "fall_rms_rad": "zero-torque fall RMS [rad]",
    }
    for key, label in labels.items():
        ok = result["passed"][key]
        checks.add_row(label, f"{result['measured'][key]:.2e}", f"≤ {result['targets'][key]:.0e}",
                       "[green]ok[/]" if ok else "[red]FAIL[/]")
    for backend, box in result["box_normal_force"].items():
        checks.add_row(f"2 kg box normal force, {backend} [N]", f"{box['force']:.3f}",
                       "19.62 ± 1%", "[green]ok[/]" if box["ok"] else "[red]FAIL[/]")
    console.print(checks)
    if result["diverged"]:
        console.print(f"[red]diverged[/]: {result['diverged']}")
    if result["fall_held_joints"]:
        console.print(f"fall: gripper joints {', '.join(result['fall_held_joints'])} held by PD "
                      "(free, they strike their stops: that compares impact models)")
    if result["dt"] != result["dt_requested"]:
        console.print(f"dt lowered from {result['dt_requested'] * 1e3:g} ms to "
                      f"{result['dt'] * 1e3:g} ms: PD at "
                      f"{result['gains']['bandwidth_rad_s']:.0f} rad/s is not stable at the "
                      "requested step for this arm's inertia coupling")
    for backend, on in result["implicit_joint_dynamics"].items():
        if on:
            console.print(f"{backend}: joint damping and friction integrated implicitly by the "
                          "adapter (explicit damping is unstable at this step for this arm)")
    if result.get("mjcf"):
        lost = result["mjcf"]["without_urdf_equivalent"]
        console.print(f"{b} runs the MJCF as its URDF twin {result['mjcf']['urdf_twin']}"
                      + (f"; {len(lost)} properties without URDF equivalent change how it "
                         "moves there:" if lost else ""))
        for u in lost:
            console.print(f"  {u['element']}: {u['property']}: {u['action']}")
    if result.get("drive_profile"):
        console.print(f"drive profile {result['drive_profile']}: read and valid; not applied "
                      "here (the battery compares the engines, and make_engine applies the "
                      "profile alike in both)")
    for e in result["explanations"]:
        mark = "[green]explained[/]" if e["explains"] else "not explained"
        console.print(f"{mark}: {e['text']}")
    if result["all_passed"]:
        verdict = "[green]engines agree[/]"
    elif result["explained"]:
        verdict = ("[green]engines disagree only where a feature is emulated or unsupported "
                   "in one engine[/]")
    else:
        verdict = "[red]engines disagree[/]"
    console.print(f"{verdict} on {result['robot']} ({result['seconds']:.1f} s)")


def _run(args) -> int:
    from rich.console import Console

    from physics_bridge.outputs import output_file, write_file

    # checked before the battery runs; the robot file is the one input it must not replace
    robot = Path(args.robot) if Path(args.robot).exists() else None
    out = output_file(args.json, [robot], "--json") if args.json and args.json != "-" else None
    console = Console(stderr=args.json is not None and args.json == "-")
    with console.status("checking") as status:
        result = run_check(args.robot, dt=args.dt, duration=args.duration,
                           progress=lambda msg: status.update(msg))
    if args.json:
        text = json.dumps(result, indent=2, default=lambda o: np.asarray(o).tolist())
        if args.json == "-":
            print(text)
        else:
            write_file(out, text)
    if args.json != "-":
        print_report(result, console)
    return 0 if result["ok"] else 1


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser(
        "check", help="load a robot in both engines and print their agreement",
        description="Load ROBOT (a model file, or a bundled name: panda, iiwa, xarm6) in MuJoCo "
                    "and PyBullet and compare inertials, dynamics, PD tracking, a free fall "
                    "and contact forces; a failing trajectory check is re-run with one "
                    "feature that an engine emulates or lacks switched off at a time. Exit 0 "
                    "when every check meets its target or every miss is so explained, 1 if "
                    "not.")
    parser.add_argument("robot", nargs="?", default="panda",
                        help="URDF or MJCF path, or a bundled name")
    parser.add_argument("--dt", type=float, default=0.001, help="physics step [s]")
    parser.add_argument("--duration", type=float, default=5.0, help="PD trajectory length [s]")
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON ('-': stdout)")
    parser.set_defaults(func=_run)

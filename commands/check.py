"""`physics-bridge check ROBOT`: load a robot in both engines and print how closely they agree."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from physics_bridge import agreement, available_backends, make_engine
from physics_bridge.agreement import BOX_FORCE_RTOL, TARGETS
from physics_bridge.errors import BackendNotAvailable
from physics_bridge.robots import resolve_robot


class AgreementReport(dict):
    """run_check()'s JSON-ready result; `traces` maps each backend to its PD-tracking joint
    trajectory (steps, joints) for plots, and `joint_names` names the columns."""

    def __init__(self, data: dict, traces: dict, joint_names: list):
        super().__init__(data)
        self.traces, self.joint_names = traces, joint_names


def run_check(robot, dt: float = 0.001, duration: float = 5.0, n_configs: int = 20,
              progress=None, home=None) -> AgreementReport:
    """The full battery on `robot` (a bundled name or a URDF path)."""
    backends = available_backends()
    if len(backends) < 2:
        raise BackendNotAvailable(
            f"check compares two engines; installed: {backends}. pip install mujoco pybullet")
    path, bundled_home = resolve_robot(robot)
    home = bundled_home if home is None else home
    say = progress or (lambda msg: None)
    say("loading the robot in both engines")
    engines = [make_engine(b, path, dt=dt, home=home, ground=False) for b in backends[:2]]
    try:
        started = time.perf_counter()
        inertials = agreement.link_inertial_table(engines)
        say(f"dynamics at {n_configs} random configurations")
        dyn = agreement.compare_dynamics(engines[0], engines[1], n_configs)
        say(f"PD tracking of a {duration:g} s multi-sine at dt = {dt * 1e3:g} ms")
        pd, traces = agreement.pd_tracking(engines, duration=duration)
        say("zero-torque fall")
        fall = agreement.zero_torque_fall(engines)
        say("resting box")
        boxes = {b: agreement.resting_box_force(b) for b in backends[:2]}
    finally:
        for eng in engines:
            eng.close()
    measured = {
        "gravity_rel": dyn.gravity, "mass_matrix_rel": dyn.mass_matrix,
        "inverse_dynamics_rel": dyn.inverse_dynamics, "pd_rms_rad": pd.rms, "pd_max_rad": pd.max,
        "fall_rms_rad": fall.rms,
    }
    passed = {k: measured[k] <= TARGETS[k] for k in TARGETS}
    weight = 2.0 * 9.81  # the battery's box is 2 kg
    box_ok = {b: abs(f - weight) <= BOX_FORCE_RTOL * weight and n[2] > 0.99
              for b, (f, n) in boxes.items()}
    result = {
        "robot": str(path), "backends": backends[:2], "dt": dt,
        "links": inertials, "measured": measured, "targets": TARGETS, "passed": passed,
        "pd_per_joint_rms": dict(zip(engines[0].joint_names, pd.per_joint_rms.tolist())),
        "box_normal_force": {b: {"force": f, "normal": n.tolist(), "ok": box_ok[b]}
                             for b, (f, n) in boxes.items()},
        "all_passed": all(passed.values()) and all(box_ok.values()),
        "seconds": time.perf_counter() - started,
    }
    return AgreementReport(result, traces, list(engines[0].joint_names))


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
    verdict = "[green]engines agree[/]" if result["all_passed"] else "[red]engines disagree[/]"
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
    return 0 if result["all_passed"] else 1


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser(
        "check", help="load a robot in both engines and print their agreement",
        description="Load ROBOT (a URDF path, or a bundled name: panda, iiwa, xarm6) in MuJoCo "
                    "and PyBullet and compare inertials, dynamics, PD tracking, a free fall "
                    "and contact forces. Exit 0 when every check meets its target, 1 if not.")
    parser.add_argument("robot", nargs="?", default="panda", help="URDF path or bundled name")
    parser.add_argument("--dt", type=float, default=0.001, help="physics step [s]")
    parser.add_argument("--duration", type=float, default=5.0, help="PD trajectory length [s]")
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON ('-': stdout)")
    parser.set_defaults(func=_run)

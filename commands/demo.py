"""`physics-bridge demo`: the whole product on pybullet_data's Franka Panda, in one command.

1. repair the URDF with urdf-fix and print the findings and changes;
2. load the fixed model in both engines and print the agreement battery;
3. evaluate the bundled Reach policy in both engines (success, open-loop divergence);
4. record a log on the hardware proxy with an effect hidden by the seed, diagnose it, and only
   then reveal the truth next to the finding;
5. write report.md with PNG plots of the agreement, the validation and the diagnosis, a short
   side-by-side GIF of the policy in both engines and a still of each.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from physics_bridge.errors import PhysicsBridgeError
from physics_bridge.outputs import OutputFolder
from physics_bridge.robots import bundled_robot

POLICY = "reach_pybullet"  # the bundled Reach policy trained in PyBullet
STAGES = ("repair", "agreement", "validation", "diagnosis", "report")


def demo_files() -> tuple[str, ...]:
    """What the stages write beside panda_fixed/ (urdf-fix's own output folder, with its own
    rules): under --force, a file of the user's with one of these names is refused before any
    stage runs."""
    from sim2real.report import plot_names  # lazily: the CLI imports this module at start

    return ("proxy_log.csv", "reach.gif", "mujoco.png", "pybullet.png", "agreement.png",
            "validation.png", "diagnosis.md", *plot_names("diagnosis"), "report.md",
            "demo.json")


class StageFailed(PhysicsBridgeError):
    """A demo stage failed; the message names it."""


def _repair(panda, out: Path, console) -> dict:
    from urdf_tools.pipeline import fix
    from urdf_tools.report import print_summary

    result = fix(panda.path, out / "panda_fixed")
    print_summary(result.report, console)  # the stage's output: findings and changes
    s = result.report.summary()
    summary = (f"{s['findings']} findings ({s.get('error', 0)} errors, {s.get('warning', 0)} "
               f"warnings, {s.get('info', 0)} info), {s['fixed']} fixed, {s['changes']} changes")
    return {"urdf": str(result.urdf), "summary": summary}


def _agreement(urdf: str, panda, console) -> dict:
    from .check import print_report, run_check

    result = run_check(urdf, home=panda.home)
    print_report(result, console)
    if not result["all_passed"]:
        raise StageFailed("the engines disagree on the repaired Panda (see the table)")
    return result


def _policy() -> Path:
    from training.bundle import bundled_policy

    return bundled_policy(POLICY)  # a damaged install fails here, naming the reinstall


def _validation(episodes: int, seed: int, console) -> dict:
    from training.validate import format_report, validate

    result = validate(_policy(), "Reach", backends=("pybullet", "mujoco"), episodes=episodes,
                      seed=seed, divergence_episodes=min(episodes, 10))
    console.print(format_report(result))
    return result


def _diagnosis(seed: int, out: Path, console) -> tuple[dict, object]:
    import physics_bridge as pb
    from sim2real.benchmark import robot_path
    from sim2real.cases_proxy import draw_case
    from sim2real.diagnose import diagnose_log
    from sim2real.log_io import write_log
    from sim2real.proxy import MultiSine, run_proxy
    from sim2real.report import summary_lines

    urdf = robot_path("panda")
    excitation = MultiSine.random(pb.load_robot_model(urdf), np.random.default_rng(seed))
    case = draw_case(np.random.default_rng(seed), "panda", seed, "single", excitation, 12.0)
    log = run_proxy(urdf, list(case.effects), duration=12.0, seed=seed, excitation=excitation)
    write_log(out / "proxy_log.csv", log, comments=("hardware proxy log; the effect is hidden",))
    diagnosis = diagnose_log(urdf, log)  # the truth is not passed in
    for line in summary_lines(diagnosis):
        console.print(line)
    e = case.effects[0]
    truth_where = e.link if e.name == "link_mass_error" else (e.joint or "all joints")
    params = ", ".join(f"{k}={v:.4g}" for k, v in e.params.items())
    console.print(f"[bold]truth (revealed now):[/] {e.name} at {truth_where}: {params}")
    top = diagnosis.findings[0] if diagnosis.findings else None
    found_where = None if top is None else (top["link"] if top["effect"] == "link_mass_error"
                                            else top["joint"])
    hit = top is not None and top["effect"] == e.name and (
        e.name in ("base_tilt", "payload_mass") or found_where == truth_where)
    console.print("[green]diagnosis names the hidden effect[/]" if hit
                  else "[red]diagnosis missed the hidden effect[/]")
    return {"truth": {"effect": e.name, "where": truth_where, "params": e.params},
            "found": top, "correct": bool(hit), "json": diagnosis.to_json()}, diagnosis


def _agreement_plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a, b = result["backends"]
    qa, qb = result.traces[a], result.traces[b]
    t = np.arange(len(qa)) * result["dt"]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for j, name in enumerate(result.joint_names):
        ax.semilogy(t, np.abs(qa[:, j] - qb[:, j]) + 1e-12, lw=0.8, label=name)
    ax.axhline(5e-3, color="r", ls="--", lw=0.8, label="max target 5e-3")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"|q_{a} - q_{b}| [rad]")
    ax.set_title("PD tracking of a multi-sine: joint difference between engines")
    ax.legend(fontsize=6, ncol=5, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _rollout_media(out: Path, seed: int) -> dict:
    """reach.gif (two episodes, the engines side by side) and a still of each engine."""
    from physics_bridge.viz import write_image
    from training.video import record

    rec = record(_policy(), "Reach", ("mujoco", "pybullet"), episodes=2, seed=seed,
                 path=out / "reach.gif", width=320, height=240)
    stills = {b: write_image(out / f"{b}.png", image).name for b, image in rec.stills.items()}
    return {"gif": rec.path.name, "stills": stills, "frames": len(rec.frames),
            "seconds": rec.seconds, "max_gap_mm": max(max(g) for g in rec.gaps_mm)}


def _write_report(out: Path, results: dict, agreement: dict, validation: dict, diagnosis) -> Path:
    from sim2real.report import write_report
    from training.validate import plot as validation_plot

    media = results["media"]
    _agreement_plot(agreement, out / "agreement.png")
    validation_plot(validation, out / "validation.png")
    write_report(diagnosis, out / "diagnosis.md")
    m = agreement["measured"]
    rates = validation["success_rate"]
    found = results["diagnosis"]["found"]
    truth = results["diagnosis"]["truth"]
    lines = [
        "# physics_bridge demo: Franka Panda (pybullet_data)", "",
        "## 1. Repair", "", f"urdf-fix: {results['repair']['summary']}", "",
        "The repaired Panda in both engines, its collision geometry and inertia ellipsoids "
        "([panda_fixed/report.md](panda_fixed/report.md) lists every change):", "",
        "![repaired Panda](panda_fixed/picture.png)", "",
        "## 2. Agreement of the repaired model", "",
        "| check | measured | target |", "|---|---|---|",
        *[f"| {k} | {m[k]:.2e} | ≤ {agreement['targets'][k]:.0e} |" for k in m], "",
        "![agreement](agreement.png)", "",
        "## 3. Bundled Reach policy (trained in PyBullet) in both engines", "",
        *[f"- {b}: success {r:.0%}" for b, r in rates.items()],
        f"- transfer failure flagged: {validation['transfer_failure']}", "",
        "![validation](validation.png)", "",
        f"Two held-out episodes, MuJoCo left and PyBullet right, from one camera (goal: red "
        f"ring; largest end-effector gap {media['max_gap_mm']:.3f} mm):", "",
        f"![Reach in both engines]({media['gif']})", "",
        "| MuJoCo | PyBullet |", "|---|---|",
        f"| ![MuJoCo]({media['stills']['mujoco']}) | ![PyBullet]({media['stills']['pybullet']}) |",
        "",
        "## 4. Sim-to-real diagnosis on the hardware proxy", "",
        f"- truth (hidden from the diagnosis): {truth['effect']} at {truth['where']}, "
        f"{truth['params']}",
        f"- found: {found['effect'] + ' at ' + str(found['link'] or found['joint']) if found else 'nothing'}"
        + (f", params {found['params']}, held-out gap reduction {found['reduction']:.0%}"
           if found else ""),
        "- details and residual plots: [diagnosis.md](diagnosis.md)", "",
        f"Total time {results['seconds']:.0f} s.",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def run_demo(out: Path, seed: int = 3, episodes: int = 50, console=None,
             force: bool = False) -> dict:
    """Every stage, writing into `out`: an earlier demo output is refreshed, any other
    non-empty folder needs `force` (nothing in it is deleted)."""
    from rich.console import Console

    console = console or Console()
    folder = OutputFolder(out, "demo", force=force, what="--out", writes=demo_files())
    out = folder.prepare()
    try:
        results = _run_stages(out, seed, episodes, console)
    except BaseException:
        if folder.new_files():  # what the stages wrote stays, recorded as the demo's
            folder.commit(direct=folder.new_files(), prune=False)
        else:
            folder.discard()
        raise
    folder.commit(direct=folder.new_files())
    return results


def _run_stages(out: Path, seed: int, episodes: int, console) -> dict:
    panda = bundled_robot("panda")
    started = time.perf_counter()
    results: dict = {}
    stage = STAGES[0]
    try:
        console.rule("1/5 repair the Panda URDF with urdf-fix")
        results["repair"] = _repair(panda, out, console)
        stage = STAGES[1]
        console.rule("2/5 the repaired Panda in MuJoCo and PyBullet")
        with console.status("running the agreement battery"):
            agreement = _agreement(results["repair"]["urdf"], panda, console)
        results["agreement"] = dict(agreement)
        stage = STAGES[2]
        console.rule(f"3/5 bundled Reach policy, {episodes} held-out seeds per engine")
        with console.status("evaluating the policy in both engines"):
            validation = _validation(episodes, 1000 + seed, console)
        results["validation"] = dict(validation)
        stage = STAGES[3]
        console.rule("4/5 sim-to-real diagnosis on a hardware-proxy log with a hidden effect")
        with console.status("recording the proxy log and diagnosing it"):
            results["diagnosis"], diagnosis = _diagnosis(seed, out, console)
        stage = STAGES[4]
        with console.status("recording the policy in both engines"):
            results["media"] = _rollout_media(out, 1000 + seed)
        results["seconds"] = time.perf_counter() - started
        report = _write_report(out, results, agreement, validation, diagnosis)
        (out / "demo.json").write_text(json.dumps(results, indent=2, default=_jsonable))
    except StageFailed as exc:
        raise StageFailed(f"demo stage '{stage}' failed: {exc}") from None
    except PhysicsBridgeError as exc:
        raise StageFailed(f"demo stage '{stage}' failed: {exc}") from None
    except OSError as exc:  # the system refused a path (permission, disk full): not a bug
        raise StageFailed(f"demo stage '{stage}' failed: {exc}") from None
    except Exception as exc:  # a stage's bug: named, and reported as internal (exit 3)
        raise RuntimeError(f"demo stage '{stage}' failed: {type(exc).__name__}: {exc}") from None
    console.rule("5/5 report")
    console.print(f"wrote {report} (with agreement.png, validation.png, reach.gif, "
                  f"diagnosis.md) in {results['seconds']:.0f} s")
    return results


def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return str(obj)


def _run(args) -> int:
    run_demo(Path(args.out), seed=args.seed, episodes=args.episodes, force=args.force)
    return 0


def add_commands(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo", help="repair, agreement, policy validation and sim-to-real diagnosis on the Panda",
        description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="physics_bridge_demo", help="report folder (an earlier "
                        "demo output is refreshed; any other non-empty folder needs --force)")
    parser.add_argument("--force", action="store_true",
                        help="write into a non-empty folder that is not a demo output (nothing "
                        "in it is deleted)")
    parser.add_argument("--seed", type=int, default=3, help="draws the hidden effect")
    parser.add_argument("--episodes", type=int, default=50, help="policy episodes per engine")
    parser.set_defaults(func=_run)

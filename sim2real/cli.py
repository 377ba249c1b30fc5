"""`physics-bridge diagnose` and `physics-bridge s2r-benchmark`."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from physics_bridge import available_backends
from physics_bridge.drive_profile import profile_path
from physics_bridge.errors import OutputError
from physics_bridge.robots import resolve_robot
from physics_bridge.outputs import (install, output_file, output_files, staging_beside,
                                    write_file)
from physics_bridge.parallel import add_executor_arguments, executor_from_args

log = logging.getLogger(__name__)


def _progress(description):
    """A progress bar on a terminal; plain lines on stderr otherwise (CI logs, pipes)."""
    import sys
    if not sys.stderr.isatty():
        def lines(iterable, label=None):
            items = list(iterable)
            print(f"{label or description}: {len(items)} items", file=sys.stderr, flush=True)
            return items
        return lines
    from rich.progress import track

    def wrap(iterable, label=None):
        items = list(iterable)
        return track(items, description=label or description, transient=True)
    return wrap


def _case_progress(label):
    """A wrapper for the benchmark's cases (one item taken as each case ends): a bar on a
    terminal, elsewhere (a CI log, a pipe) a `label: done/total` line on stderr as cases end
    (physics_bridge.progress; at most one line every few seconds, so one per case at the
    benchmark's case durations)."""
    from physics_bridge.progress import progress

    def wrap(iterable):
        items = list(iterable)
        with progress(len(items), label) as tick:
            for item in items:
                tick()   # the item is taken when a case has ended
                yield item
    return wrap


def _check_outputs(args, inputs) -> dict:
    """Every file diagnose will write, checked before the work: none is an input, a folder or
    unwritable, and no two are the same (the report writes two PNGs beside itself)."""
    wanted, derived = {}, {}
    if args.json:
        wanted["--json"] = args.json
    if args.report:
        from .report import is_own_plot, plot_names
        report = Path(args.report)
        wanted["--report"] = report
        for name in plot_names(report.stem):
            derived[f"--report's plot {name}"] = (report.with_name(name), is_own_plot)
    if args.write_model:
        from .write_model import check_output, is_own_profile
        model = check_output(args.model, args.write_model)
        wanted["--write-model"] = model
        derived["--write-model's drive profile"] = (profile_path(model), is_own_profile)
    # a file named on the command line is replaced, as any tool's output is; one whose name is
    # derived from it (a plot, a drive profile) only if an earlier diagnose wrote it
    for what, (path, is_own) in derived.items():
        if path.exists() and not is_own(path):
            raise OutputError(f"{what} {path} already exists and was not written by diagnose; "
                              "move it away, or choose another name for the output it goes "
                              "with. Nothing was written")
        wanted[what] = path
    return output_files(wanted, inputs)


def _write_report(d, path: Path) -> Path:
    """The report and its plots, built in a temporary folder beside them and moved in place
    (the folder is made if missing, as --json's is)."""
    from .report import write_report

    with staging_beside(path) as tmp:
        write_report(d, tmp / path.name)
        for item in tmp.iterdir():
            install(item, path.parent / item.name)
    return path


def _diagnose(args) -> int:
    from .diagnose import Settings, diagnose
    from .report import summary_lines
    settings = Settings(holdout=args.holdout)
    if not Path(args.model).exists():  # a bundled robot's name, as `check` and the envs take
        args.model = str(resolve_robot(args.model)[0])
    outputs = _check_outputs(args, [args.model, args.log])
    d = diagnose(args.model, args.log, backend=args.backend, settings=settings,
                 progress=_progress("fitting effects"), read_progress=_read_progress(args.log))
    for line in summary_lines(d):
        print(line)
    print(f"diagnosed in {d.runtime:.1f} s")
    if args.json:
        write_file(outputs["--json"], json.dumps(d.to_json(), indent=2))
        print(f"wrote {args.json}")
    if args.report:
        print(f"wrote {_write_report(d, outputs['--report'])}")
    if args.write_model:
        from .write_model import write_model
        model, profile = write_model(args.model, d, outputs["--write-model"])
        print(f"wrote {model} and its drive profile {profile}")
    # exit 0: the model explains the log; 1: it does not (findings, or a gap nothing explains)
    return 1 if d.findings or d.misfit else 0


def _read_progress(path):
    """A progress bar while a large log is read, when stderr is a terminal (otherwise the
    reader prints plain lines itself)."""
    import sys
    if not sys.stderr.isatty() or not Path(path).is_file() or Path(path).stat().st_size < 20e6:
        return None
    from rich.progress import Progress
    bar = Progress(transient=True)
    task = bar.add_task("reading log", total=1.0)
    bar.start()

    def update(fraction, rows):
        bar.update(task, completed=fraction)
        if fraction >= 1.0:
            bar.stop()
    return update


def _benchmark(args) -> int:
    from .benchmark import PLANTS, format_scores, run_benchmark
    robots = tuple(r.strip() for r in args.robots.split(",") if r.strip())
    out_path = output_file(args.json, (), "--json") if args.json else None
    plants = PLANTS if args.plant == "both" else (args.plant,)
    out = {}
    for plant in plants:
        s = run_benchmark(cases=args.cases, seed=args.seed, robots=robots, plant=plant,
                          duration=args.duration, null_fraction=args.null_fraction,
                          multi_fraction=args.multi_fraction, backend=args.backend,
                          progress=_case_progress(f"{plant} cases"),
                          executor=executor_from_args(args))
        print(format_scores(s, f"== plant {plant} (seed {args.seed}, {', '.join(robots)}) =="))
        out[plant] = s
    if out_path is not None:
        write_file(out_path, json.dumps(out, indent=2, default=float))
        print(f"wrote {args.json}")
    return 0


def add_commands(subparsers) -> None:
    p = subparsers.add_parser("diagnose", help="name the unmodelled effect behind a sim-to-real gap",
                              description="Diagnose where a robot log and a model disagree, "
                              "which catalogue effect explains it, and how far the gap shrinks "
                              "on the held-out tail once it is modelled.")
    p.add_argument("model", help="URDF or MJCF of the robot, or a bundled robot's name")
    p.add_argument("log", help="CSV log: time, <joint>.q, <joint>.tau, optional dq/q_des/dq_des")
    p.add_argument("--backend", default="mujoco", choices=available_backends())
    p.add_argument("--json", help="write the machine-readable result here")
    p.add_argument("--report", help="write a report (.md or .html) with PNG plots")
    p.add_argument("--holdout", type=float, default=0.3,
                   help="fraction of the log (its tail) used only for scoring (default 0.3)")
    p.add_argument("--write-model", metavar="OUT",
                   help="write the model with the findings added (same format as MODEL) and "
                   "its drive profile OUT-stem.drive.json beside it")
    p.set_defaults(func=_diagnose)

    b = subparsers.add_parser("s2r-benchmark", help="blind check of diagnose on plant logs",
                              description="Draw cases with hidden effects on the hardware proxy "
                              "and on the independent MuJoCo plant, and score the diagnosis on "
                              "each plant separately.")
    b.add_argument("--plant", default="both", choices=("both", "proxy", "mjplant"))
    b.add_argument("--cases", type=int, default=50, help="cases per plant")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--robots", default="panda,iiwa,xarm6")
    b.add_argument("--null-fraction", type=float, default=0.2)
    b.add_argument("--multi-fraction", type=float, default=0.15)
    b.add_argument("--duration", type=float, default=12.0, help="log length per case [s]")
    b.add_argument("--backend", default="mujoco", choices=available_backends())
    b.add_argument("--json", help="write the scores and per-case results here")
    add_executor_arguments(b)
    b.set_defaults(func=_benchmark)

"""The `urdf-fix` command (also `physics-bridge fix`): load, check, repair, write, validate."""

from __future__ import annotations

import argparse
import json
import logging
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

from physics_bridge.errors import ModelLoadError, PhysicsBridgeError

log = logging.getLogger(__name__)

__all__ = ["main", "add_commands", "build_parser", "run"]

EXIT_OK, EXIT_FINDINGS, EXIT_BAD_INPUT = 0, 1, 2


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="URDF or xacro file (never modified)")
    parser.add_argument("-o", "--outdir", help="output folder (default ./<robot>_fixed/)")
    parser.add_argument("--check", action="store_true",
                        help="lint only: write nothing, exit 1 on errors, 0 when clean")
    parser.add_argument("--decompose", action="store_true",
                        help="convex decomposition of non-convex collision meshes (CoACD)")
    parser.add_argument("--profile", metavar="FILE",
                        help="YAML/JSON with per-joint damping, frictionloss, armature")
    parser.add_argument("--density", type=float, default=1000.0, metavar="KG_M3",
                        help="density for inertials computed from geometry [kg/m³]")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("-v", "--verbose", action="store_true", help="show info findings, "
                        "changes and debug logs")
    parser.add_argument("--xacro-arg", action="append", default=[], metavar="NAME:=VALUE")
    parser.add_argument("--package", action="append", default=[], metavar="NAME=DIR",
                        help="where to find package://NAME")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="urdf-fix", description="Repair a URDF so that it "
                                     "loads and behaves the same in MuJoCo and PyBullet.")
    _add_arguments(parser)
    return parser


def add_commands(subparsers) -> None:
    """Register `fix` on the physics-bridge command."""
    parser = subparsers.add_parser("fix", help="repair a URDF and write URDF + MJCF",
                                   description=build_parser().description)
    _add_arguments(parser)
    parser.set_defaults(func=run)


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name).strip(".") or "robot"


def _fatal_message(path, findings) -> str:
    lines = []
    for f in findings:
        where = f"line {f.line}, " if f.line else ""
        lines.append(f"{path}: {where}{f.element}: {f.message}")
    return "\n".join(lines)


def _emit(report, args) -> None:
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        from .report import print_summary
        print_summary(report, verbose=args.verbose)


def _replace_dir(tmp: Path, outdir: Path) -> None:
    """Move the finished temp folder into place; an old output is replaced only if it is ours."""
    if outdir.exists():
        if not (outdir / "report.json").is_file():
            raise ModelLoadError(outdir, "output folder exists and is not a urdf-fix output",
                                 hint="Choose another -o OUTDIR or remove it")
        backup = outdir.with_name(outdir.name + f".old-{time.time_ns()}")
        outdir.rename(backup)
        tmp.rename(outdir)
        shutil.rmtree(backup, ignore_errors=True)
    else:
        tmp.rename(outdir)


def run(args) -> int:
    """Run the pipeline for parsed arguments; returns the exit code. Never raises."""
    try:
        return _run(args)
    except PhysicsBridgeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # last resort: a message, never a traceback
        log.debug("unexpected failure", exc_info=True)
        print(f"error: {args.input}: could not be processed ({type(exc).__name__}: {exc}). "
              "Rerun with -v for details and report it with the file.", file=sys.stderr)
        return EXIT_BAD_INPUT


def _run(args) -> int:
    from .checks import check
    from .load import load, parse_package_args, parse_xacro_args
    from .mjcf import to_mjcf, write_urdf
    from .profiles import load_profile
    from .repairs import RepairOptions, repair
    from .report import build_report
    from .checks import Finding
    from .validate import captured_output, validate

    timings = {}
    t0 = time.perf_counter()
    if not (args.density > 0 and args.density < float("inf")):
        raise ModelLoadError("--density", f"{args.density} is not a density",
                             hint="Pass a value > 0 in kg/m³, e.g. --density 1000")
    packages = parse_package_args(args.package)
    xacro_args = parse_xacro_args(args.xacro_arg)
    profile = load_profile(args.profile) if args.profile else None
    loaded = load(args.input, packages=packages, xacro_args=xacro_args)
    timings["load"] = time.perf_counter() - t0
    result = check(loaded)
    timings["check"] = time.perf_counter() - t0 - timings["load"]
    fatal = result.fatal
    name = _safe_name(loaded.name)
    if args.check:
        report = build_report(name, loaded.path, result.findings, (), timings=timings)
        _emit(report, args)
        if fatal:
            print("error: " + _fatal_message(loaded.path, fatal), file=sys.stderr)
            return EXIT_BAD_INPUT
        return EXIT_FINDINGS if result.errors else EXIT_OK
    if fatal:
        print("error: " + _fatal_message(loaded.path, fatal), file=sys.stderr)
        return EXIT_BAD_INPUT

    options = RepairOptions(density=args.density, profile=profile, decompose=args.decompose,
                            progress=sys.stderr.isatty())
    t1 = time.perf_counter()
    repaired = repair(loaded, result, options)
    timings["repair"] = time.perf_counter() - t1
    outdir = Path(args.outdir) if args.outdir else Path.cwd() / f"{name}_fixed"
    outdir = outdir.resolve()
    if loaded.path.is_relative_to(outdir):
        raise ModelLoadError(outdir, "the output folder contains the input",
                             hint="Choose another -o OUTDIR")
    outdir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.tmp", dir=outdir.parent))
    try:
        t1 = time.perf_counter()
        urdf_path, moves = write_urdf(repaired, tmp, name)
        compile_output: list[str] = []
        try:
            with captured_output(compile_output):
                info = to_mjcf(urdf_path, tmp / f"{name}.xml", repaired.armature)
        except Exception as exc:  # MuJoCo compile errors come as ValueError
            raise ModelLoadError(loaded.path, f"MuJoCo rejects the repaired model: {exc}",
                                 hint="This defect has no automatic repair; fix it in the "
                                 "input") from None
        timings["write"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        validation = validate(urdf_path, info.path)
        timings["validate"] = time.perf_counter() - t1
        failed = [f for f in validation.findings if f.code == "ENGINE_LOAD_FAILED"]
        if failed:
            raise ModelLoadError(loaded.path, "the repaired model does not load: "
                                 + "; ".join(f.message for f in failed),
                                 hint="Fix this defect in the input")
        residual = check(load(urdf_path)).findings
        timings["total"] = time.perf_counter() - t0
        outputs = {"urdf": f"{name}.urdf", "mjcf": f"{name}.xml", "meshes": moves,
                   "actuators": list(info.actuators), "end_effector_link": info.ee_link,
                   "excluded_pairs": [list(p) for p in info.excluded_pairs],
                   "equalities": info.equalities, "home": list(info.home)}
        compile_findings = tuple(Finding("ENGINE_WARNING", "error", "mujoco-compile",
                                         f"engine warning: {line}", line)
                                 for line in compile_output)
        report = build_report(name, loaded.path,
                              result.findings + validation.findings + compile_findings,
                              repaired.changes, residual, validation, outputs, timings)
        report.write(tmp / "report.json")
        _replace_dir(tmp, outdir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _emit(report, args)
    if not args.json:
        print(f"wrote {outdir}")
    return EXIT_OK


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())

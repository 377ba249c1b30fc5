"""The `urdf-fix` command (also `physics-bridge fix`): load, check, repair, write, validate.

Exit codes, on every path: 0 when no finding of severity error remains (after repair, or in the
input under --check), 1 when one does, 2 on bad input (unreadable file, a defect only the author
can fix, an output folder that would cost data), 3 on an internal error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from pathlib import Path

from physics_bridge.cli_logging import configure as configure_logging
from physics_bridge.exit_codes import EXIT_FINDINGS, EXIT_OK, run_guarded
from physics_bridge.model.mjcf_to_urdf import DROPPABLE
from physics_bridge.installation import version_text
from physics_bridge.parallel import add_executor_arguments, executor_from_args

log = logging.getLogger(__name__)

__all__ = ["main", "add_commands", "build_parser", "run"]


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="URDF, xacro or MJCF file, or a folder "
                        "of URDF and xacro files (each robot under it is one job); never "
                        "modified; an MJCF robot is converted to URDF from its compiled model")
    parser.add_argument("-o", "--outdir", help="output folder (default ./<robot>_fixed/; for a "
                        "folder DIR, ./DIR_fixed/ with one subfolder per robot); an "
                        "earlier urdf-fix output is refreshed, any other non-empty folder is "
                        "refused without --force")
    parser.add_argument("--force", action="store_true",
                        help="write beside the files of a non-empty folder that is not a "
                        "urdf-fix output (never over them: a name clash is refused), and "
                        "replace output files changed since urdf-fix wrote them (files that are "
                        "not outputs are never deleted)")
    parser.add_argument("--check", action="store_true",
                        help="lint only: write nothing, exit 1 on errors, 0 when clean")
    parser.add_argument("--decompose", action="store_true",
                        help="convex decomposition of non-convex collision meshes (CoACD)")
    parser.add_argument("--profile", metavar="FILE|NAME",
                        help="YAML/JSON with per-joint damping, frictionloss, armature, or a "
                        "bundled profile by name (panda)")
    parser.add_argument("--density", type=float, default=1000.0, metavar="KG_M3",
                        help="density for inertials computed from geometry [kg/m³]")
    parser.add_argument("--no-picture", action="store_true",
                        help="skip picture.png (the repaired robot drawn in both engines)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("-v", "--verbose", action="store_true", help="show info findings, "
                        "changes and debug logs")
    parser.add_argument("--xacro-arg", action="append", default=[], metavar="NAME:=VALUE")
    parser.add_argument("--package", action="append", default=[], metavar="NAME=DIR",
                        help="where to find package://NAME")
    parser.add_argument("--drop", action="append", default=[], choices=sorted(DROPPABLE),
                        metavar="KIND", help="MJCF input: weld (free, ball) or leave out "
                        "(tendon, equality, plugin) what URDF cannot express instead of "
                        "refusing the file; recorded in the report")
    add_executor_arguments(parser)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="urdf-fix", description="Repair a URDF so that it "
                                     "loads and behaves the same in MuJoCo and PyBullet, or "
                                     "convert an MJCF robot to one.")
    parser.add_argument("--version", action="version", version=version_text("urdf-fix"))
    _add_arguments(parser)
    return parser


def add_commands(subparsers) -> None:
    """Register `fix` on the physics-bridge command."""
    parser = subparsers.add_parser("fix", help="repair a URDF and write URDF + MJCF",
                                   description=build_parser().description)
    _add_arguments(parser)
    parser.set_defaults(func=run)


def _emit(report, args) -> None:
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        from .report import print_summary
        print_summary(report, verbose=args.verbose)


def run(args) -> int:
    """Run the pipeline for parsed arguments; returns the exit code. Never raises."""
    return run_guarded(lambda: _run(args), "urdf-fix")


def _run(args) -> int:
    from .load import parse_package_args, parse_xacro_args
    from .pipeline import FatalFindings, FixOptions, fix, lint
    from .folder import SUFFIXES
    from .profiles import load_profile

    # a folder of robots; a folder named like a robot file (x.urdf/) is the file meant, and
    # gets the loader's "not a file"
    if Path(args.input).is_dir() and Path(args.input).suffix not in SUFFIXES:
        return _run_folder(args)
    options = FixOptions(mjcf=dataclasses.replace(FixOptions.mjcf, drop=frozenset(args.drop)),
                         packages=parse_package_args(args.package),
                         xacro_args=parse_xacro_args(args.xacro_arg),
                         profile=load_profile(args.profile) if args.profile else None,
                         density=args.density, decompose=args.decompose,
                         progress=sys.stderr.isatty(), picture=not args.no_picture)
    if args.check:
        try:
            report = lint(args.input, options)
        except FatalFindings as exc:
            _emit(exc.report, args)
            raise
        _emit(report, args)
        return EXIT_FINDINGS if report.remaining else EXIT_OK
    result = fix(args.input, args.outdir, options, force=args.force)
    _emit(result.report, args)
    if not args.json:
        print(f"wrote {result.outdir}")
    return EXIT_FINDINGS if result.report.remaining else EXIT_OK


def _run_folder(args) -> int:
    from .folder import exit_code, fix_folder, format_table

    rows = fix_folder(args.input, args.outdir, check=args.check, packages=args.package,
                      xacro_args=args.xacro_arg, profile=args.profile, density=args.density,
                      decompose=args.decompose, force=args.force, picture=not args.no_picture,
                      executor=executor_from_args(args), show_progress=sys.stderr.isatty())
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(format_table(rows))
    return exit_code(rows)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    configure_logging(args.verbose)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())

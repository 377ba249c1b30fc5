"""The `physics-bridge` command: subcommands are contributed by the package areas."""

from __future__ import annotations

import argparse
import importlib
import sys

from physics_bridge.cli_logging import configure as configure_logging
from physics_bridge.exit_codes import EXIT_BAD_INPUT, run_guarded
from physics_bridge.installation import version_text

# Modules that contribute subcommands. Each has `add_commands(subparsers)`, which registers its
# subparsers and sets `func(args) -> int` on them. Imported lazily so that a missing optional
# dependency (torch for training) only disables its own commands.
COMMAND_MODULES = (
    "commands.check",
    "commands.doctor",
    "urdf_tools.cli",
    "training.cli",
    "sim2real.cli",
    "commands.demo",
    "commands.view",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="physics-bridge",
        description="One robot-arm interface over MuJoCo and PyBullet.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    parser.add_argument("--version", action="version", version=version_text("physics-bridge"))
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and name.startswith(exc.name):
                continue  # that area is not part of this install
            raise
        module.add_commands(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.verbose)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    return run_guarded(lambda: args.func(args), "physics-bridge")


if __name__ == "__main__":
    sys.exit(main())

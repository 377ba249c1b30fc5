"""Exit codes and the last line of defence of every command line (`urdf-fix`, `physics-bridge`).

    0  success (for urdf-fix: no finding of severity error remains after repair)
    1  findings: errors remain (urdf-fix), a transfer failure (validate), targets missed (check)
    2  bad input: the message names the file, element, row or option, and what to do
    3  internal error: a bug in physics_bridge, never the user's input
  130  interrupted

Bad input is every PhysicsBridgeError and every OSError (a path the system refuses). Anything
else escaping a command is a bug and is reported as one, so that a test that feeds hostile
input can tell a handled error from a crash (exit 3 must never occur).
"""

from __future__ import annotations

import logging
import sys
from typing import Callable

from .errors import PhysicsBridgeError, describe

log = logging.getLogger(__name__)

__all__ = ["EXIT_OK", "EXIT_FINDINGS", "EXIT_BAD_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED",
           "run_guarded", "INTERNAL_PREFIX"]

EXIT_OK, EXIT_FINDINGS, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
INTERNAL_PREFIX = "internal error: "


def run_guarded(func: Callable[[], int | None], prog: str) -> int:
    """Run a command body and map what escapes it to an exit code and one message on stderr;
    never a traceback (it is logged at debug level, shown with -v)."""
    try:
        return int(func() or 0)
    except PhysicsBridgeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        # a sweep whose failed jobs include a bug or a dead worker says so (parallel.SweepFailed)
        return getattr(exc, "exit_code", EXIT_BAD_INPUT)
    except OSError as exc:  # a path the system refuses (permission, disk full, not a folder)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or describe(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # noqa: BLE001 - the point of this function
        log.debug("internal error in %s", prog, exc_info=True)
        print(f"{INTERNAL_PREFIX}{type(exc).__name__}: {describe(exc)}. This is a bug in "
              f"{prog}, not a problem with your input; rerun with -v for the traceback and "
              "report it", file=sys.stderr)
        return EXIT_INTERNAL

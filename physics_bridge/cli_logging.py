"""How the command lines log: warnings and worse to stderr, `LEVEL module: message`, and each
warning once.

A command loads the same model several times (urdf-fix: the input, the staged output in both
engines, the picture's scenes), and each load repeats its warnings about the model, which the
user needs once. A message is compared after urdf_tools.user_paths has renamed its temporary
paths (that filter is put first), so one warning about the input and about its staged copy
is printed once.
"""

from __future__ import annotations

import logging
import sys

__all__ = ["configure"]

FORMAT = "%(levelname)s %(name)s: %(message)s"


class _OncePerProcess(logging.Filter):
    """Drops a warning whose logger and text were already printed; never a debug message or an
    error."""

    def __init__(self):
        super().__init__()
        self.seen: set[tuple[str, str]] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno != logging.WARNING:
            return True
        key = (record.name, record.getMessage())
        if key in self.seen:
            return False
        self.seen.add(key)
        return True


def configure(verbose: bool = False) -> None:
    """Set up the root logger for a command line (or a worker process acting for one); a
    process whose root logger has handlers already keeps them."""
    root = logging.getLogger()
    if root.handlers:
        return
    logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING, format=FORMAT,
                        stream=sys.stderr)
    for handler in root.handlers:
        handler.addFilter(_OncePerProcess())

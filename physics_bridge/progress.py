"""Progress reporting for anything a user waits on: one implementation for every command.

On a terminal it is a rich progress bar; elsewhere (a CI log, a pipe) it prints a plain line
every few seconds, so long runs show they are alive without flooding the log.
"""

from __future__ import annotations

import sys
import time
from typing import Callable

__all__ = ["progress"]

PLAIN_INTERVAL = 5.0  # [s] between plain-text lines when stderr is not a terminal


class progress:
    """`with progress(total, "label") as tick: ... tick()`; disabled, tick does nothing."""

    def __init__(self, total: int, label: str, enabled: bool = True):
        self.total, self.label, self.enabled = int(total), label, bool(enabled)
        self._bar = None
        self._done = 0
        self._last = 0.0

    def __enter__(self) -> Callable[..., None]:
        if not self.enabled:
            return lambda n=1: None
        if sys.stderr.isatty():
            from rich.progress import Progress
            self._bar = Progress(transient=True)
            self._bar.start()
            task = self._bar.add_task(self.label, total=self.total)
            return lambda n=1: self._bar.advance(task, n)
        self._last = time.monotonic()
        return self._plain_tick

    def _plain_tick(self, n: int = 1) -> None:
        self._done += n
        now = time.monotonic()
        if now - self._last >= PLAIN_INTERVAL or self._done == self.total:
            self._last = now
            print(f"{self.label}: {self._done}/{self.total}", file=sys.stderr, flush=True)

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.stop()

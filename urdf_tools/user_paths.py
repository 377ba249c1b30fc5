"""Messages that name the user's files, not the temporary folders urdf-fix works in.

`fix` writes the repaired robot into a staging folder beside the output
(`physics_bridge.outputs.OutputFolder.stage`) and loads it from there in both engines, and the
picture loads scenes derived from it from a scratch folder; the loaders' warnings and errors
name those paths (`.out.tmpab12cd/robot.urdf`), which the user never sees and which are gone
when the message is read. Inside `naming_user_paths`, every log record and every error leaving
the block names the user's file instead. Blocks nest: the innermost renames first, so a
scratch scene named as the staged URDF is then named as the input.
"""

from __future__ import annotations

import contextlib
import logging
import re
import threading
from pathlib import Path
from typing import Callable, Iterator, Mapping

from physics_bridge.errors import PhysicsBridgeError

__all__ = ["naming_user_paths"]

Rename = Callable[[str], str]

_open: list[Rename] = []  # one per open block, innermost last
_lock = threading.Lock()  # a folder sweep may run robots in threads


class _Renamer(logging.Filter):
    """A handler filter that rewrites a record's message; it never drops a record."""

    def filter(self, record: logging.LogRecord) -> bool:
        with _lock:
            renames = list(reversed(_open))
        message = record.getMessage()
        renamed = message
        for rename in renames:
            renamed = rename(renamed)
        if renamed != message:
            record.msg, record.args = renamed, ()
        return True


_RENAMER = _Renamer()


def _spellings(path: Path) -> list[str]:
    """The ways a message may spell `path`: as given and resolved (a symlinked /tmp)."""
    return list(dict.fromkeys([str(path), str(path.resolve())]))


def _renamer(files: Mapping, folders: Mapping, scratch: Mapping) -> Rename:
    pairs = [(re.escape(s), str(new)) for old, new in files.items() for s in _spellings(Path(old))]
    # the files first: they are inside the folders
    pairs += [(re.escape(s) + r"(?![\w.-])", str(new)) for old, new in folders.items()
              for s in _spellings(Path(old))]
    pairs += [(re.escape(s) + r"[/\\][^\s:;,'\"()]+", str(new)) for old, new in scratch.items()
              for s in _spellings(Path(old))]
    patterns = [(re.compile(p), new) for p, new in pairs]

    def rename(text: str) -> str:
        for pattern, new in patterns:
            text = pattern.sub(lambda _m, new=new: new, text)
        return text
    return rename


def _rename_error(exc: BaseException, rename: Rename) -> None:
    """Rewrite the error's message in place, so that its type, fields and cause stay as they
    are for whoever catches it (the CLI prints str(exc), or an OSError's filename)."""
    exc.args = tuple(rename(a) if isinstance(a, str) else a for a in exc.args)
    for attr in ("path", "text", "filename", "filename2"):
        value = getattr(exc, attr, None)
        if isinstance(value, (str, Path)):
            setattr(exc, attr, rename(str(value)))


@contextlib.contextmanager
def naming_user_paths(files: Mapping | None = None, folders: Mapping | None = None,
                      scratch: Mapping | None = None) -> Iterator[None]:
    """Within the block, log records and raised errors name, instead of each key: for `files`,
    the value; for `folders`, the value folder with the rest of the path kept; for `scratch`
    folders, the value for any file in them (a scratch file stands for one user file)."""
    rename = _renamer(files or {}, folders or {}, scratch or {})
    # the handlers only the CLI configures (on the root logger) see every module's records
    handlers = list(logging.getLogger().handlers)
    with _lock:
        _open.append(rename)
        for handler in handlers:
            if _RENAMER not in handler.filters:  # once per handler, however deep the nesting
                # first, so that a filter after it (cli_logging's) reads the renamed message
                handler.filters.insert(0, _RENAMER)
    try:
        yield
    except (PhysicsBridgeError, OSError) as exc:
        _rename_error(exc, rename)
        raise
    finally:
        with _lock:
            _open.remove(rename)
            if not _open:
                for handler in handlers:
                    handler.removeFilter(_RENAMER)

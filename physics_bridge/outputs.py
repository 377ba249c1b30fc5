"""Writing a command's outputs so that a mistyped path never costs the user data.

Every command that writes goes through this module:

- output paths are checked before the work starts (`output_file`, `OutputFolder`), so that a
  directory given for a file, a missing permission or an input given as an output fails in a
  second, not after an hour of computation;
- nothing is ever written over an input: paths are compared resolved and by inode, so symlinks
  and hard links count;
- files are written under a temporary name and renamed into place (`replacing`), so an
  interrupted run leaves the old file, not half a new one; a replaced file keeps its mode;
- a path that names a stream, not a file (a pipe such as /dev/stdout, a terminal, /dev/null),
  is written into once the output is complete; there is nothing to rename over, and renaming
  over it would replace a device node or /dev/stdout's link with a regular file. Any other
  device or special file is refused before the work;
- a folder output (`OutputFolder`) records what it wrote in a manifest. A folder that is not
  the command's own earlier output is refused when it holds anything, unless `force`; a refresh
  replaces only the files of that manifest (and not those the user changed since), deletes
  only files of that manifest, and never touches anything else in the folder or its mode.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import Iterable, Iterator

from .errors import OutputError

__all__ = ["MANIFEST", "default_mode", "same_file", "output_file", "output_files", "replacing",
           "install",
           "write_file", "OutputFolder", "register", "sha256"]

MANIFEST = ".physics_bridge-outputs.json"
_FORMAT = "physics_bridge.outputs/1"


def default_mode() -> int:
    """The mode a plain open() would give a new file (mkstemp's 0600 would otherwise stick)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def same_file(a, b) -> bool:
    """True when a and b are the same file: the same inode (hard links, symlinks) or, when one
    does not exist yet, the same resolved path."""
    a, b = Path(a), Path(b)
    try:
        return os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


def _existing_ancestor(path: Path) -> Path:
    for parent in [path, *path.parents]:
        if parent.exists():
            return parent
    return Path(path.anchor or ".")


# character devices an output may be written into: the null device, and terminals (Linux's tty
# majors: 4 ttyN and serial, 5 tty and console, 136-143 pseudo-terminals)
_TTY_MAJORS = frozenset({4, 5, *range(136, 144)})


def _kind(path: Path) -> str:
    """"file" for a regular file or nothing yet, "folder", "stream" for a pipe, a terminal or
    the null device (symlinks followed: /dev/stdout), "special" for any other device, socket
    or such. Told from stat alone: opening a device can act on it."""
    try:
        st = os.stat(path)
    except OSError:
        return "file"  # nothing there yet (or a dangling link, which a rename replaces)
    mode = st.st_mode
    if stat.S_ISREG(mode):
        return "file"
    if stat.S_ISDIR(mode):
        return "folder"
    if stat.S_ISFIFO(mode):
        return "stream"
    if stat.S_ISCHR(mode):
        try:
            null = os.stat(os.devnull).st_rdev
        except OSError:
            null = None
        if st.st_rdev == null or os.major(st.st_rdev) in _TTY_MAJORS:
            return "stream"
    return "special"


def _probe(folder: Path, path: Path, what: str) -> None:
    """A file can be created in `folder`: permission bits do not bind root, and a read-only
    mount or /proc refuse what os.access allows. The probe is this call's own file, removed
    at once."""
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=folder)
    except OSError as exc:
        raise OutputError(f"{what} {path}: cannot create a file in {folder} "
                          f"({exc.strerror or exc}); choose a folder you can write to") from None
    os.close(fd)
    os.unlink(probe)


def _check_location(path: Path, folder: Path, what: str) -> None:
    """`folder` (which will hold `path`, or be it) exists or can be made, and is writable."""
    ancestor = _existing_ancestor(folder)
    if not ancestor.is_dir():
        raise OutputError(f"{what} {path}: {ancestor} is a file, not a folder; choose a path "
                          "whose folders are folders")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path}: no permission to write in {ancestor}; choose a "
                          "folder you can write to")


def output_file(path, inputs: Iterable = (), what: str = "output") -> Path:
    """Check, before any work, that `path` can receive a file; returns it as an absolute Path.

    Raises OutputError when it is a directory, an input of the command, read-only, or in a
    folder that cannot be created or written. `what` names the option in the messages."""
    if path is None or str(path).strip() == "":
        raise OutputError(f"{what}: empty path; give a file name")
    p = Path(path).expanduser().absolute()
    kind = _kind(p)
    if kind == "folder":
        raise OutputError(f"{what} {p} is a folder; give a file name, e.g. {p / 'out.json'}")
    if kind == "special":
        raise OutputError(f"{what} {p} is a device or special file, not a file; give a file "
                          "name (a pipe, a terminal and /dev/null are accepted)")
    for item in inputs:
        if item is not None and Path(item).exists() and same_file(p, item):
            raise OutputError(f"{what} {p} is an input of this command ({item}); writing it "
                              "would destroy that input. Choose another file name")
    if kind == "stream":
        return p  # written into, not renamed over: its folder does not matter
    _check_location(p, p.parent, what)
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"{what} {p} is read-only; choose another file name or make it "
                          "writable")
    if p.parent.is_dir():
        _probe(p.parent, p, what)
    return p


def output_files(wanted: dict, inputs: Iterable = ()) -> dict[str, Path]:
    """output_file() for each {name in messages: path} (None: not asked for), and no two of
    them the same file; returns {name: absolute Path} for those asked for."""
    paths: dict[str, Path] = {}
    for what, path in wanted.items():
        if not path:
            continue
        path = output_file(path, inputs, what)
        for other, seen in paths.items():
            if seen == path:
                raise OutputError(f"{what} and {other} are the same file {path}; give each its "
                                  "own name")
        paths[what] = path
    return paths


def _make_dirs(folder: Path) -> list[Path]:
    """mkdir -p that returns the folders it created (deepest last), made with the umask's mode."""
    created = []
    for parent in reversed([folder, *folder.parents]):
        if not parent.exists():
            parent.mkdir()
            created.append(parent)
    return created


def _remove_if_empty(folders: Iterable[Path]) -> None:
    for folder in sorted(folders, key=lambda f: len(f.parts), reverse=True):
        with contextlib.suppress(OSError):
            folder.rmdir()  # only succeeds when empty


@contextlib.contextmanager
def replacing(path) -> Iterator[Path]:
    """Yield a temporary path beside `path` (same suffix, for writers that go by it); on
    success it is renamed over `path`, keeping the mode of the file it replaces (or the
    umask's), and on failure it is removed together with any folder made for it."""
    path = Path(path)
    stream = _kind(path) == "stream"
    created = [] if stream else _make_dirs(path.parent)
    # a stream's output is built in the temporary folder: /dev or a pipe's folder is no place
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix,
                               dir=None if stream else path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        install(Path(tmp), path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        _remove_if_empty(created)
        raise


@contextlib.contextmanager
def staging_beside(path) -> Iterator[Path]:
    """Yield a temporary folder beside `path` for outputs built there and then installed, the
    folders above it made as `replacing` makes them (and removed again on failure)."""
    path = Path(path)
    created = _make_dirs(path.parent)
    try:
        with tempfile.TemporaryDirectory(prefix=f".{path.name}.", dir=path.parent) as tmp:
            yield Path(tmp)
    except BaseException:
        _remove_if_empty(created)
        raise


def install(src: Path, path: Path, mode: int | None = None) -> None:
    """Rename a finished file over `path` (same file system), with the mode of the file it
    replaces, or `mode`, or the umask's. A stream (`_kind`) is written into instead."""
    if _kind(path) == "stream":
        try:
            with open(src, "rb") as data, open(path, "wb") as out:
                shutil.copyfileobj(data, out)
        except OSError as exc:
            raise OutputError(f"{path}: writing failed ({exc.strerror or exc})") from None
        os.unlink(src)
        return
    if mode is None:
        try:
            mode = stat.S_IMODE(os.stat(path).st_mode)
        except OSError:
            mode = default_mode()
    os.chmod(src, mode)
    os.replace(src, path)


def write_file(path, data: bytes | str) -> Path:
    """Write `data` to `path` through a temporary file and a rename."""
    with replacing(path) as tmp:
        if isinstance(data, str):
            tmp.write_text(data)
        else:
            tmp.write_bytes(data)
    return Path(path)


def _files_under(root: Path) -> list[str]:
    out = []
    for dirpath, _dirs, files in os.walk(root):
        for name in files:
            out.append((Path(dirpath) / name).relative_to(root).as_posix())
    return sorted(out)


class OutputFolder:
    """A folder a command writes several files into (see the module docstring).

    Construct it before the work: that checks the path. Then either build the outputs in
    `stage()` and `commit(staged)`, or `prepare()` the folder for code that writes into it
    directly and `commit(direct=...)` the files it wrote. `discard()` on failure leaves the
    folder as it was (and removes it if this run created it)."""

    def __init__(self, path, command: str, inputs: Iterable = (), force: bool = False,
                 what: str = "output folder", writes: Iterable[str] = ()):
        self.path = Path(path).expanduser().absolute()
        self.command, self.force, self.what = command, bool(force), what
        self.inputs = [Path(p) for p in inputs if p is not None]
        if self.path.exists() and not self.path.is_dir():
            raise OutputError(f"{what} {self.path} is a file; give a folder (it is created "
                              "when missing)")
        _check_location(self.path, self.path, what)
        if self.path.is_dir() and not os.access(self.path, os.W_OK | os.X_OK):
            raise OutputError(f"{what} {self.path}: no permission to write in it; choose a "
                              "folder you can write to")
        here = self.path.resolve()
        for item in self.inputs:
            if item.resolve().is_relative_to(here):
                raise OutputError(f"{what} {self.path} holds an input of this command "
                                  f"({item}); choose a folder outside the inputs")
        self.old = self._read_manifest()
        if self.path.is_dir() and self.old is None and not self.force:
            entries = sorted(p.name for p in self.path.iterdir())
            if entries:
                shown = ", ".join(entries[:5]) + (", ..." if len(entries) > 5 else "")
                raise OutputError(
                    f"{what} {self.path} is not empty and was not written by {command} "
                    f"({len(entries)} entr{'ies' if len(entries) > 1 else 'y'}: {shown}); choose "
                    "a new or empty folder, or pass --force to write beside those files (none "
                    "of them is deleted)")
        if self.old and not self.force:
            changed = [rel for rel, digest in self.old.items() if (self.path / rel).is_file()
                       and sha256(self.path / rel) != digest]
            if changed:
                raise OutputError(
                    f"{what} {self.path}: {', '.join(changed[:5])} "
                    f"{'was' if len(changed) == 1 else 'were'} changed since {command} wrote "
                    f"{'it' if len(changed) == 1 else 'them'}; move "
                    f"{'it' if len(changed) == 1 else 'them'} away, or pass --force to replace "
                    "the outputs")
        # `writes`: the files a command writing directly (prepare) will write, checked now,
        # before the work; staged files are checked again at commit
        self._refuse_replacing_others([*writes, MANIFEST])
        self._staging: Path | None = None
        self._created: list[Path] = []
        self._snapshot: set[str] = set()

    @property
    def is_own(self) -> bool:
        """The folder holds this command's manifest: an earlier output it may refresh."""
        return self.old is not None

    def _read_manifest(self) -> dict | None:
        try:
            data = json.loads((self.path / MANIFEST).read_text())
        except (OSError, UnicodeDecodeError, ValueError):
            return None
        if not isinstance(data, dict) or data.get("format") != _FORMAT \
                or data.get("command") != self.command or not isinstance(data.get("files"), dict):
            return None
        # an edited manifest must not make a refresh touch anything outside the folder
        here = self.path.resolve()
        return {str(k): str(v) for k, v in data["files"].items()
                if not Path(str(k)).is_absolute() and ".." not in Path(str(k)).parts
                and (here / str(k)).resolve().is_relative_to(here)}

    # ----- writing ---------------------------------------------------------------------------
    def stage(self) -> Path:
        """A temporary folder beside the output, on the same file system, to build it in."""
        self._created += _make_dirs(self.path.parent)
        self._staging = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.tmp",
                                              dir=self.path.parent))
        return self._staging

    def prepare(self) -> Path:
        """Create the folder for code that writes into it directly; what is already there is
        remembered, so that commit() registers only the files written since."""
        self._created += _make_dirs(self.path)
        self._snapshot = self._stamps()
        return self.path

    def _stamps(self) -> dict[str, tuple[int, int]]:
        out = {}
        for rel in _files_under(self.path):
            st = os.stat(self.path / rel)
            out[rel] = (st.st_mtime_ns, st.st_size)
        return out

    def new_files(self) -> list[str]:
        """Files written (created or changed) in the folder since prepare()."""
        return [rel for rel, stamp in self._stamps().items()
                if rel != MANIFEST and self._snapshot.get(rel) != stamp]

    def commit(self, staged: Path | None = None, direct: Iterable[str] = (),
               prune: bool = True) -> list[str]:
        """Move the staged files into place, register files written directly, delete this
        command's stale files (unless not `prune`: a failed run keeps the old ones) and write
        the manifest. Returns the relative paths it holds."""
        staged_files = _files_under(staged) if staged is not None else []
        direct = [d for d in direct if d not in staged_files]
        if staged_files:
            try:
                self._refuse_replacing_others([*staged_files, MANIFEST])
            except OutputError:
                self.discard()
                raise
        conflicts = [c for c in (self._conflict(rel) for rel in staged_files) if c]
        if conflicts:
            self.discard()
            raise OutputError(f"{self.what} {self.path}: " + "; ".join(conflicts[:5])
                              + ("" if len(conflicts) <= 5 else f" (and {len(conflicts) - 5} "
                                 "more)") + ". Nothing was written")
        self._created += _make_dirs(self.path)
        for rel in staged_files:
            src, dst = staged / rel, self.path / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            if dst.is_file():
                os.chmod(src, stat.S_IMODE(os.stat(dst).st_mode))
            os.replace(src, dst)
        files = sorted(set(staged_files) | set(direct))
        if prune:
            self._delete_stale(set(files))
        else:  # still ours: the old files nobody changed
            files = sorted(set(files) | {rel for rel, digest in (self.old or {}).items()
                                         if (self.path / rel).is_file()
                                         and sha256(self.path / rel) == digest})
        record = {"format": _FORMAT, "command": self.command,
                  "files": {rel: sha256(self.path / rel) for rel in files
                            if (self.path / rel).is_file()}}
        write_file(self.path / MANIFEST, json.dumps(record, indent=1) + "\n")
        if staged is not None:
            shutil.rmtree(staged, ignore_errors=True)
        self._staging, self._created = None, []
        return files

    def discard(self) -> None:
        """Undo what this run did: the staging folder, and the folder itself (and its parents)
        if this run created them and they are still empty."""
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None
        _remove_if_empty(self._created)
        self._created = []

    # ----- rules -----------------------------------------------------------------------------
    def _conflict(self, rel: str) -> str | None:
        dst = self.path / rel
        if not (dst.exists() or dst.is_symlink()):
            return None
        if dst.is_dir():
            return f"{rel} would replace a folder"
        for item in self.inputs:
            if item.exists() and same_file(dst, item):
                return f"{rel} is an input of this command"
        recorded = (self.old or {}).get(rel)
        if recorded is None:  # --force replaces this command's outputs, never a user's file
            return (f"{rel} exists and was not written by {self.command}; move it away" if
                    self.force else f"{rel} exists and was not written by {self.command} (pass "
                    "--force to replace it)")
        if self.force:
            return None
        if sha256(dst) != recorded:
            return (f"{rel} was changed since {self.command} wrote it (pass --force to "
                    "replace it, or move it away)")
        return None

    def _refuse_replacing_others(self, names: list[str]) -> None:
        """--force lets a command write beside files it did not write, never over them: in a
        folder that is not its own, an output name already taken (its manifest included) stops
        the run. A folder the command wrote keeps _conflict's rules, where --force replaces the
        command's own outputs even if they were edited since."""
        if not self.force or self.is_own or not self.path.is_dir():
            return
        taken = sorted({rel for rel in names if (self.path / rel).exists()
                        or (self.path / rel).is_symlink()})
        if taken:
            shown = ", ".join(taken[:5]) + (f" (and {len(taken) - 5} more)" if len(taken) > 5
                                            else "")
            raise OutputError(
                f"{self.what} {self.path} was not written by {self.command} and already holds "
                f"{shown}, which {self.command} would write; --force writes beside other files "
                f"but never replaces them. Choose another {self.what} folder, or move those "
                "files away. Nothing was written")

    def _delete_stale(self, keep: set[str]) -> None:
        """Delete the files of the old manifest that this run did not write again, unless they
        were changed since: a changed file is the user's now."""
        folders = set()
        for rel, digest in (self.old or {}).items():
            path = self.path / rel
            if rel in keep or not path.is_file() or path.is_symlink():
                continue
            if sha256(path) == digest:
                path.unlink()
                folders.update(p for p in path.parents if p != self.path
                               and p.is_relative_to(self.path))
        _remove_if_empty(folders)


def register(folder, command: str, rel: str) -> bool:
    """Record a file written into an earlier output folder of `command` (export's policy.onnx in
    a train output), so that a refresh treats it as that command's; False if there is none."""
    folder = Path(folder)
    try:
        data = json.loads((folder / MANIFEST).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    if not isinstance(data, dict) or data.get("format") != _FORMAT \
            or data.get("command") != command or not isinstance(data.get("files"), dict):
        return False
    data["files"][rel] = sha256(folder / rel)
    write_file(folder / MANIFEST, json.dumps(data, indent=1) + "\n")
    return True

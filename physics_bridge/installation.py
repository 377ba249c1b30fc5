"""This installation of physics-bridge: how it was installed, the data files it ships inside its
packages (bundled policies, robot profiles), and what to do when one of them is lost.

Data files live inside the packages and are found with `importlib.resources`, never relative to
a checkout, so a wheel, `pip install .`, an editable install and a plain source tree find them
the same way. An installed (non-editable) copy also knows, from the installer's RECORD, every
file it should have; a file listed there but absent is damage, not an unknown name.
"""

from __future__ import annotations

import base64
import hashlib
import json
import platform
import sys
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata, resources
from pathlib import Path
from urllib.parse import unquote, urlparse

from .errors import DamagedInstallation

__all__ = ["DISTRIBUTION", "Installation", "installation", "data_path", "shipped",
           "record_problems", "install_origin", "installed_version", "version_text"]

DISTRIBUTION = "physics-bridge"
_ROOT = Path(__file__).resolve().parents[1]  # the folder that holds the packages


@dataclass(frozen=True)
class Installation:
    """kind: "installed" (a wheel, sdist or `pip install .`), "editable" or "source" (the
    packages imported from a folder that pip did not install, e.g. through PYTHONPATH)."""

    kind: str
    root: Path                     # the folder holding physics_bridge/, urdf_tools/, ...
    version: str | None            # the installed metadata's version; None for "source"
    origin: str | None = None      # where pip installed it from (wheel file, folder or URL)
    distribution: metadata.Distribution | None = None  # its metadata: requirements, RECORD

    def fix(self, path) -> str:
        """The command that puts back a lost or altered file of this installation."""
        if self.kind == "installed":
            target = self.origin or f"{DISTRIBUTION}=={self.version}"
            return (f"Reinstall it: {sys.executable} -m pip install --force-reinstall "
                    f"--no-deps {target}")
        try:
            rel = Path(path).resolve().relative_to(self.root)
        except ValueError:
            rel = Path(path)
        return f"Restore it in the checkout: git -C {self.root} checkout -- {rel.as_posix()}"


def install_origin(dist: metadata.Distribution) -> tuple[bool, str | None]:
    """(editable, where from) as pip recorded it in direct_url.json (PEP 610)."""
    try:
        info = json.loads(dist.read_text("direct_url.json") or "null")
    except json.JSONDecodeError:
        info = None
    if not isinstance(info, dict) or "url" not in info:
        return False, None  # installed from an index: the version pins it
    url = urlparse(info["url"])
    where = unquote(url.path) if url.scheme == "file" else info["url"]
    return bool(info.get("dir_info", {}).get("editable")), where


@lru_cache(maxsize=1)
def installation() -> Installation:
    """What is running now. Cached: it does not change within a process."""
    # pip writes RECORD; an .egg-info left in a checkout by a build has none and is skipped
    dist = next((d for d in metadata.distributions(name=DISTRIBUTION)
                 if d.read_text("RECORD") is not None), None)
    if dist is None:
        return Installation("source", _ROOT, None)
    editable, origin = install_origin(dist)
    mine = Path(str(dist.locate_file("physics_bridge/__init__.py"))).resolve()
    if not editable and mine == Path(__file__).resolve().with_name("__init__.py"):
        return Installation("installed", _ROOT, dist.version, origin, dist)
    if editable and origin and Path(origin).resolve() == _ROOT:
        return Installation("editable", _ROOT, dist.version, origin, dist)
    # another copy is installed and this one was imported from elsewhere (PYTHONPATH, a
    # checkout); that copy's metadata still tells which extras exist
    return Installation("source", _ROOT, None, distribution=dist)


@lru_cache(maxsize=1)
def _record() -> dict[str, object]:
    """RECORD's files of an installed copy, by posix path relative to site-packages."""
    inst = installation()
    if inst.kind != "installed":
        return {}
    return {str(f.as_posix()): f for f in inst.distribution.files or ()}


def data_path(package: str, *parts: str) -> Path:
    """The data file or folder `parts` inside `package`; DamagedInstallation, naming the file
    and the command that restores it, when it is not there."""
    path = Path(str(resources.files(package).joinpath(*parts)))
    if not path.exists():
        inst = installation()
        raise DamagedInstallation(path, f"missing from physics-bridge "
                                  f"{inst.version or '(source tree)'}", inst.fix(path))
    return path


def shipped(package: str, *parts: str) -> list[str]:
    """Names directly inside a data folder: those on disk plus those the installation's
    RECORD lists, so that a lost one still counts as shipped (and is then reported as damage
    by `data_path`) rather than as an unknown name."""
    folder = Path(str(resources.files(package).joinpath(*parts)))
    names = {p.name for p in folder.iterdir()} if folder.is_dir() else set()
    prefix = "/".join((package, *parts)) + "/"
    names.update(key[len(prefix):].split("/")[0] for key in _record() if key.startswith(prefix))
    return sorted(names)


def record_problems() -> list[tuple[Path, str]]:
    """Files of the installed packages that RECORD lists but that are missing or altered.
    Empty for an editable install or a source tree: their files are the checkout's."""
    record = _record()
    if not record:
        return []
    packages = set((installation().distribution.read_text("top_level.txt") or "").split())
    problems = []
    for key, entry in record.items():
        if entry.hash is None or key.split("/")[0] not in packages:
            continue  # RECORD itself and compiled files carry no hash; scripts are pip's
        path = Path(str(entry.locate()))
        if not path.is_file():
            problems.append((path, "missing"))
            continue
        digest = base64.urlsafe_b64encode(hashlib.new(entry.hash.mode, path.read_bytes())
                                          .digest()).rstrip(b"=").decode()
        if digest != entry.hash.value:
            problems.append((path, "altered"))
    return problems


def installed_version(distribution: str) -> str | None:
    """The installed version of a pip distribution, read from its metadata (no import)."""
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def version_text(prog: str) -> str:
    """What `--version` prints: this package and the engine versions that its figures need."""
    from . import __version__
    from .backends import known_backends

    engines = ", ".join(f"{pip} {installed_version(pip) or 'not installed'}"
                        for pip in known_backends().values())
    return f"{prog} {__version__} ({engines}; Python {platform.python_version()})"

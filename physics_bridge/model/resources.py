"""Resolution of mesh references in robot descriptions: `package://`, `file://` and relative paths.

A `package://NAME/SUB` reference is looked up by these rules, in order; a candidate folder is
taken only if it holds SUB, so a folder that merely shares the name never wins:

1. `--package NAME=DIR` (the caller's explicit map);
2. an ancestor of the URDF, at any depth, named NAME or whose `package.xml` says
   `<name>NAME</name>`, or a folder NAME beside one of the ancestors (example-robot-data keeps
   its URDFs four levels below `share/example-robot-data`, whose package.xml says
   `example_robot_descriptions`);
3. an install prefix `<prefix>/share/NAME`, for the prefixes of AMENT_PREFIX_PATH and
   CMAKE_PREFIX_PATH, and the `cmeel.prefix` that pip-installed robot packages use;
4. ROS_PACKAGE_PATH: `ROOT/NAME`, ROOT itself, or a `package.xml` named NAME up to three levels
   below ROOT (as rospack crawls); the folder name or the manifest name may match;
5. the nearest ancestor (up to six levels) that holds SUB (descriptions whose package name
   differs from their folder and that ship no package.xml);
6. NAME/SUB relative to the URDF's folder, which is what PyBullet does and what
   pybullet_data's Panda (`package://meshes/...`) relies on.

`PackageResolver.found` records which rule found each package, for urdf-fix's report.
"""

from __future__ import annotations

import os
import re
import sysconfig
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

__all__ = ["PackageResolver", "PackageLocation"]

_PACKAGE_NAME = re.compile(r"<name>\s*([^<\s]+)\s*</name>")
ROS_CRAWL_DEPTH = 3
PROBE_DEPTH = 6


def _package_xml_name(folder: Path) -> str | None:
    manifest = folder / "package.xml"
    if not manifest.is_file():
        return None
    try:
        match = _PACKAGE_NAME.search(manifest.read_text(errors="replace"))
    except OSError:
        return None
    return match.group(1) if match else None


def _env_paths(var: str) -> list[Path]:
    return [Path(p) for p in os.environ.get(var, "").split(os.pathsep) if p]


def _install_prefixes() -> list[Path]:
    prefixes = _env_paths("AMENT_PREFIX_PATH") + _env_paths("CMAKE_PREFIX_PATH")
    for key in ("purelib", "platlib"):
        prefixes.append(Path(sysconfig.get_paths()[key]) / "cmeel.prefix")
    return prefixes


@dataclass(frozen=True)
class PackageLocation:
    """Where package NAME was found and by which rule (see the module doc)."""

    name: str
    folder: Path | None
    rule: str

    def to_dict(self) -> dict:
        return {"folder": None if self.folder is None else str(self.folder), "rule": self.rule}


class PackageResolver:
    """Turns mesh file references into absolute paths (see the module doc for the rules)."""

    def __init__(self, base_dir, packages: Mapping[str, str] | None = None):
        self.base_dir = Path(base_dir).resolve()
        self.packages = {k: Path(v).resolve() for k, v in (packages or {}).items()}
        self.found: dict[str, PackageLocation] = {}

    def package_dir(self, name: str, sub: str = "") -> Path | None:
        """The folder of package `name` that holds `sub` (None when no rule finds one)."""
        known = self.found.get(name)
        if known is not None and known.folder is not None and (known.folder / sub).exists():
            return known.folder
        location = self._find(name, sub)
        if known is None or known.folder is None:
            self.found[name] = location
        return location.folder

    def _find(self, name: str, sub: str) -> PackageLocation:
        def holds(folder: Path) -> bool:
            return folder.is_dir() and (folder / sub).exists()

        if name in self.packages:
            return PackageLocation(name, self.packages[name], "--package")
        ancestors = [self.base_dir, *self.base_dir.parents]
        for folder in ancestors:
            if folder.name == name and holds(folder):
                return PackageLocation(name, folder, "ancestor folder named like the package")
            if _package_xml_name(folder) == name and holds(folder):
                return PackageLocation(name, folder, "ancestor with package.xml of that name")
            if holds(folder / name):
                return PackageLocation(name, folder / name, "folder beside an ancestor")
        for prefix in _install_prefixes():
            if holds(prefix / "share" / name):
                return PackageLocation(name, prefix / "share" / name, f"install prefix {prefix}")
        for root in _env_paths("ROS_PACKAGE_PATH"):
            found = self._ros_crawl(root, name, holds)
            if found is not None:
                return PackageLocation(name, found, "ROS_PACKAGE_PATH")
        for folder in ancestors[:PROBE_DEPTH + 1]:
            if sub and holds(folder):
                return PackageLocation(name, folder, "nearest ancestor holding the mesh paths")
        return PackageLocation(name, None, "not found")

    @staticmethod
    def _ros_crawl(root: Path, name: str, holds) -> Path | None:
        if holds(root / name):
            return root / name
        if (root.name == name or _package_xml_name(root) == name) and holds(root):
            return root
        if not root.is_dir():
            return None
        for dirpath, dirnames, files in os.walk(root):
            depth = len(Path(dirpath).relative_to(root).parts)
            if depth >= ROS_CRAWL_DEPTH:
                dirnames[:] = []
            if "package.xml" in files and _package_xml_name(Path(dirpath)) == name \
                    and holds(Path(dirpath)):
                return Path(dirpath)
        return None

    def resolve(self, uri: str) -> Path:
        """Absolute path for a mesh reference. It may not exist; callers check."""
        uri = uri.strip()
        if uri.startswith("file://"):
            path = Path(uri[len("file://"):])
            return path if path.is_absolute() else _resolved(self.base_dir / path)
        if uri.startswith("package://"):
            rest = uri[len("package://"):]
            name, _, sub = rest.partition("/")
            pkg = self.package_dir(name, sub)
            if pkg is not None:
                return _resolved(pkg / sub)
            relative = _resolved(self.base_dir / rest)
            if relative.exists():
                self.found[name] = PackageLocation(name, self.base_dir / name,
                                                   "relative to the URDF's folder")
            return relative
        path = Path(uri)
        return path if path.is_absolute() else _resolved(self.base_dir / path)


def _resolved(path: Path) -> Path:
    """`path` with its symlinks resolved; a symlink loop (which Path.resolve raises on) is kept
    as written, so that callers find no file there and report the mesh as missing."""
    try:
        return path.resolve()
    except (RuntimeError, OSError):
        return Path(os.path.abspath(path))

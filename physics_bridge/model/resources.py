"""Resolution of mesh references in robot descriptions: `package://`, `file://` and relative paths.

ROS packages are found, in order, from an explicit name->folder map, by walking up from the
URDF to a folder holding `package.xml` with that name, through ROS_PACKAGE_PATH, and by looking
for a folder of that name near the file. As a last resort the `package://` prefix is dropped and
the rest is taken relative to the URDF's folder, which is what PyBullet does and what
pybullet_data's Panda (`package://meshes/...`) relies on.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Mapping

_PACKAGE_NAME = re.compile(r"<name>\s*([^<\s]+)\s*</name>")


def _package_xml_name(folder: Path) -> str | None:
    manifest = folder / "package.xml"
    if not manifest.is_file():
        return None
    match = _PACKAGE_NAME.search(manifest.read_text(errors="replace"))
    return match.group(1) if match else None


class PackageResolver:
    """Turns mesh file references into absolute paths; `missing` lists what did not resolve."""

    def __init__(self, base_dir, packages: Mapping[str, str] | None = None):
        self.base_dir = Path(base_dir).resolve()
        self.packages = {k: Path(v).resolve() for k, v in (packages or {}).items()}
        self._cache: dict[str, Path | None] = {}

    def package_dir(self, name: str) -> Path | None:
        if name not in self._cache:
            self._cache[name] = self._find_package(name)
        return self._cache[name]

    def _find_package(self, name: str) -> Path | None:
        if name in self.packages:
            return self.packages[name]
        for folder in [self.base_dir, *self.base_dir.parents]:
            if _package_xml_name(folder) == name:
                return folder
        for root in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
            if not root:
                continue
            root_path = Path(root)
            for candidate in (root_path / name, root_path):
                if candidate.is_dir() and _package_xml_name(candidate) in (name, None) \
                        and candidate.name == name:
                    return candidate
        # A folder of that name beside the file or one or two levels up.
        for folder in [self.base_dir, *list(self.base_dir.parents)[:2]]:
            if folder.name == name:
                return folder
            if (folder / name).is_dir():
                return folder / name
        return None

    def resolve(self, uri: str) -> Path:
        """Absolute path for a mesh reference. It may not exist; callers check."""
        uri = uri.strip()
        if uri.startswith("file://"):
            path = Path(uri[len("file://"):])
            return path if path.is_absolute() else (self.base_dir / path).resolve()
        if uri.startswith("package://"):
            rest = uri[len("package://"):]
            name, _, sub = rest.partition("/")
            pkg = self.package_dir(name)
            if pkg is not None and (pkg / sub).exists():
                return (pkg / sub).resolve()
            fallback = (self.base_dir / rest).resolve()
            if fallback.exists() or pkg is None:
                return fallback
            return (pkg / sub).resolve()
        path = Path(uri)
        return path if path.is_absolute() else (self.base_dir / path).resolve()

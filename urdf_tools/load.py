"""Load stage: read a URDF (or xacro) with its source lines and parse it once.

Nothing here changes the input file. The tree returned is a private copy that later stages may
edit; the parse (`physics_bridge.model.urdf.read_urdf`) is the one the engines' loader uses, so
what `urdf-fix` accepts and what `make_engine` accepts cannot drift apart.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

from physics_bridge.errors import ModelLoadError
from physics_bridge.model.resources import PackageResolver
from physics_bridge.model.source import XmlSource, read_source
from physics_bridge.model.urdf import MeshRef, UrdfDescription, read_urdf

log = logging.getLogger(__name__)

__all__ = ["LoadedURDF", "MeshRef", "load", "parse_package_args", "parse_xacro_args"]


@dataclass(frozen=True)
class LoadedURDF:
    """A parsed robot description. `root` is a private copy; the input file is never touched.
    `description` holds the typed links and joints and the reader's findings."""

    path: Path
    name: str
    root: ET.Element
    lines: Mapping[int, int]          # id(element) -> source line
    description: UrdfDescription = field(repr=False)
    resolver: PackageResolver = field(repr=False)
    from_xacro: bool = False

    @property
    def meshes(self) -> tuple[MeshRef, ...]:
        return self.description.meshes

    def line_of(self, element: ET.Element) -> int | None:
        return self.lines.get(id(element))

    def source(self) -> XmlSource:
        return XmlSource(self.path, self.root, self.lines, self.from_xacro)

    def reparsed(self) -> "LoadedURDF":
        """The same file state with the (edited) tree parsed again."""
        return replace(self, description=read_urdf(self.source(), self.resolver))


def parse_xacro_args(items) -> dict[str, str]:
    """`name:=value` strings to a mapping; raises ModelLoadError on a malformed item."""
    out = {}
    for item in items or ():
        name, sep, value = item.partition(":=")
        if not sep or not name:
            raise ModelLoadError("--xacro-arg", f"expected name:=value, got {item!r}",
                                 hint="Write it as --xacro-arg name:=value")
        out[name] = value
    return out


def parse_package_args(items) -> dict[str, str]:
    """`NAME=DIR` strings to a mapping; the folder must exist."""
    out = {}
    for item in items or ():
        name, sep, folder = item.partition("=")
        if not sep or not name or not folder:
            raise ModelLoadError("--package", f"expected NAME=DIR, got {item!r}",
                                 hint="Write it as --package my_robot_description=/path/to/it")
        if not Path(folder).is_dir():
            raise ModelLoadError(folder, f"package folder for {name!r} does not exist",
                                 hint="Pass an existing folder to --package")
        out[name] = folder
    return out


def load(path, packages: Mapping[str, str] | None = None,
         xacro_args: Mapping[str, str] | None = None) -> LoadedURDF:
    """Read a URDF or xacro file; raises ModelLoadError naming file, line and what to do."""
    source = read_source(path, xacro_args)
    if source.root.tag != "robot":
        raise ModelLoadError(source.path, f"root element is <{source.root.tag}>, expected "
                             "<robot>", f"line {source.line_of(source.root)}",
                             "Pass a URDF file")
    resolver = PackageResolver(source.path.parent, packages)
    description = read_urdf(source, resolver)
    log.debug("loaded %s: %d links, %d meshes", source.path, len(description.links),
              len(description.meshes))
    return LoadedURDF(source.path, description.name, source.root, dict(source.lines),
                      description, resolver, source.from_xacro)

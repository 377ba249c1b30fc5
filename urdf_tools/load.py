"""Load stage: read a URDF (or xacro), keep source line numbers, and resolve every mesh reference.

Nothing here changes the input file. The tree returned is a private copy that later stages may
edit; `lines` maps each element to the line it started on, so findings can point at the source.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping
from xml.parsers import expat

from physics_bridge.errors import ModelLoadError
from physics_bridge.model.resources import PackageResolver

log = logging.getLogger(__name__)

__all__ = ["LoadedURDF", "MeshRef", "load", "parse_package_args", "parse_xacro_args"]


@dataclass(frozen=True)
class MeshRef:
    """One `<mesh>` element: where it sits, what it points to, and whether that file exists."""

    element: ET.Element
    link: str
    role: str                 # "visual" | "collision"
    index: int                # position of the visual/collision within its link
    ref: str                  # filename attribute as written
    path: Path                # resolved absolute path (may not exist)
    line: int

    @property
    def exists(self) -> bool:
        return self.path.is_file()

    @property
    def format(self) -> str:
        return self.path.suffix.lower().lstrip(".")


@dataclass(frozen=True)
class LoadedURDF:
    """A parsed robot description. `root` is a private copy; the input file is never touched."""

    path: Path
    name: str
    root: ET.Element
    lines: Mapping[int, int]          # id(element) -> source line
    meshes: tuple[MeshRef, ...]
    resolver: PackageResolver = field(repr=False)
    from_xacro: bool = False

    def line_of(self, element: ET.Element) -> int | None:
        return self.lines.get(id(element))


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


def _parse_with_lines(text: str, path: Path) -> tuple[ET.Element, dict[int, int]]:
    """ElementTree does not keep line numbers, so build the tree from expat events."""
    parser = expat.ParserCreate()
    stack: list[ET.Element] = []
    lines: dict[int, int] = {}
    holder: list[ET.Element] = []

    def start(tag, attrs):
        elem = ET.Element(tag, attrs)
        if stack:
            stack[-1].append(elem)
        else:
            holder.append(elem)
        stack.append(elem)
        lines[id(elem)] = parser.CurrentLineNumber

    def end(tag):
        stack.pop()

    def chars(data):
        if not stack:
            return
        parent = stack[-1]
        if len(parent):
            parent[-1].tail = (parent[-1].tail or "") + data
        else:
            parent.text = (parent.text or "") + data

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        raise ModelLoadError(path, f"malformed XML at line {exc.lineno}, column {exc.offset + 1}: "
                             f"{expat.ErrorString(exc.code)}",
                             hint="Fix the XML syntax at that position") from None
    return holder[0], lines


def _expand_xacro(path: Path, args: Mapping[str, str]) -> str:
    try:
        import xacro
    except ImportError:  # pragma: no cover - xacro is a declared dependency
        raise ModelLoadError(path, "xacro is not installed", hint="pip install xacro") from None
    try:
        doc = xacro.process_file(str(path), mappings=dict(args))
    except Exception as exc:  # xacro raises many types; report them as a load error
        raise ModelLoadError(path, f"xacro expansion failed: {exc}",
                             hint="Check the macro arguments (--xacro-arg name:=value)") from None
    return doc.toxml()


def mesh_refs(root, resolver: PackageResolver, base_dir: Path, lines: dict) -> tuple:
    """Every <mesh> of every link's visuals and collisions, with its resolved path (a path
    that does not exist when the filename is empty)."""
    meshes = []
    for link in root.findall("link"):
        for role in ("visual", "collision"):
            for index, item in enumerate(link.findall(role)):
                for mesh in item.iter("mesh"):
                    ref = mesh.get("filename") or ""
                    resolved = resolver.resolve(ref) if ref.strip() else base_dir / "<none>"
                    meshes.append(MeshRef(mesh, link.get("name") or "", role, index, ref,
                                          resolved, lines.get(id(mesh), 0)))
    return tuple(meshes)


def load(path, packages: Mapping[str, str] | None = None,
         xacro_args: Mapping[str, str] | None = None) -> LoadedURDF:
    """Read a URDF or xacro file; raises ModelLoadError naming file, line and what to do."""
    path = Path(path)
    if not path.exists():
        raise ModelLoadError(path, "file not found", hint="Check the path")
    if not path.is_file():
        raise ModelLoadError(path, "is not a file", hint="Pass the .urdf or .xacro file itself")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ModelLoadError(path, f"cannot read file: {exc.strerror}",
                             hint="Check the file permissions") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelLoadError(path, f"not UTF-8 text (byte {exc.start})",
                             hint="Save the file as UTF-8") from None
    is_xacro = path.suffix == ".xacro" or "<xacro:" in text
    if is_xacro:
        text = _expand_xacro(path, xacro_args or {})
    root, lines = _parse_with_lines(text, path)
    if root.tag != "robot":
        raise ModelLoadError(path, f"root element is <{root.tag}>, expected <robot>",
                             f"line {lines.get(id(root))}", "Pass a URDF file")
    resolver = PackageResolver(path.parent, packages)
    meshes = mesh_refs(root, resolver, path.parent, lines)
    name = root.get("name") or path.stem
    log.debug("loaded %s: %d links, %d meshes", path, len(root.findall("link")), len(meshes))
    return LoadedURDF(path.resolve(), name, root, lines, tuple(meshes), resolver, is_xacro)

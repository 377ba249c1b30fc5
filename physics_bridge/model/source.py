"""Reading a robot description file into an XML tree that remembers source lines.

ElementTree does not keep line numbers, so the tree is built from expat events; findings can
then point at the line of the element they are about. expat reads the bytes itself, so a file
that declares its encoding (`<?xml version="1.0" encoding="ISO-8859-1"?>`, or UTF-16 with a
byte-order mark) is read as declared. xacro files are expanded first.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping
from xml.parsers import expat

from ..errors import ModelLoadError

__all__ = ["XmlSource", "read_source", "parse_with_lines", "is_xacro", "is_mjcf", "MAX_DEPTH"]

# Elements nested deeper than this are refused. A URDF nests 5 levels and an MJCF one body per
# link; ElementTree's serialiser and copier recurse once per level (in Python, then in C, where
# 200,000 levels crash the interpreter), so depth is bounded while reading.
MAX_DEPTH = 500


@dataclass(frozen=True)
class XmlSource:
    """A parsed file: its root element and, per element id, the line it started on."""

    path: Path
    root: ET.Element
    lines: Mapping[int, int]
    from_xacro: bool = False

    def line_of(self, element) -> int | None:
        return self.lines.get(id(element))


class _TooDeep(Exception):
    def __init__(self, tag: str, line: int):
        super().__init__(tag, line)
        self.tag, self.line = tag, line


def parse_with_lines(data: bytes | str, path) -> tuple[ET.Element, dict[int, int]]:
    """(root, {id(element): line}); raises ModelLoadError with line and column on bad XML."""
    parser = expat.ParserCreate()
    stack: list[ET.Element] = []
    lines: dict[int, int] = {}
    holder: list[ET.Element] = []

    def start(tag, attrs):
        if len(stack) >= MAX_DEPTH:
            raise _TooDeep(tag, parser.CurrentLineNumber)
        elem = ET.Element(tag, attrs)
        if stack:
            stack[-1].append(elem)
        else:
            holder.append(elem)
        stack.append(elem)
        lines[id(elem)] = parser.CurrentLineNumber

    def end(tag):
        stack.pop()

    def chars(text):
        if not stack:
            return
        parent = stack[-1]
        if len(parent):
            parent[-1].tail = (parent[-1].tail or "") + text
        else:
            parent.text = (parent.text or "") + text

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise ModelLoadError(path, f"malformed XML at line {exc.lineno}, column {exc.offset + 1}: "
                             f"{expat.ErrorString(exc.code)}",
                             hint="Fix the XML syntax at that position, or save the file as "
                             "UTF-8 if it uses an encoding expat does not know") from None
    except _TooDeep as exc:
        raise ModelLoadError(path, f"<{exc.tag}> at line {exc.line} is nested more than "
                             f"{MAX_DEPTH} elements deep; a robot description nests far less",
                             hint="Check that the file is a URDF or MJCF") from None
    if not holder:
        raise ModelLoadError(path, "the file holds no XML element", hint="Pass a URDF or MJCF")
    return holder[0], lines


def is_xacro(path: Path, raw: bytes) -> bool:
    return path.suffix == ".xacro" or b"<xacro:" in raw


def _expand_xacro(path: Path, args: Mapping[str, str]) -> str:
    try:
        import xacro
    except ImportError:  # pragma: no cover - xacro is a declared dependency
        raise ModelLoadError(path, "xacro is not installed", hint="pip install xacro") from None
    try:
        doc = xacro.process_file(str(path), mappings=dict(args))
    except Exception as exc:  # xacro raises many types; report them as a load error
        # xacro's file stack still holds the included files it was reading: a line number in
        # an include's text would otherwise be read as one of the input's
        stack = [str(f) for f in (getattr(xacro, "filestack", None) or [])[1:] if f]
        where = f" (in {' included from '.join(reversed(stack))})" if stack else ""
        hint = ("A line and column are in that file" if stack else "Check") + (
            " the macro arguments (--xacro-arg name:=value)" if not stack else
            "; check it (an include must be a xacro or URDF XML file) and the macro arguments")
        raise ModelLoadError(path, f"xacro expansion failed{where}: {exc}", hint=hint) from None
    return doc.toxml()


def read_source(path, xacro_args: Mapping[str, str] | None = None) -> XmlSource:
    """Read and parse a URDF, xacro or MJCF file; raises ModelLoadError naming the file."""
    path = Path(path)
    if not path.exists():
        raise ModelLoadError(path, "file not found", hint="Check the path")
    if not path.is_file():
        raise ModelLoadError(path, "is not a file", hint="Pass the robot description file itself")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ModelLoadError(path, f"cannot read file: {exc.strerror}",
                             hint="Check the file permissions") from None
    if is_xacro(path, raw):
        root, lines = parse_with_lines(_expand_xacro(path, xacro_args or {}), path)
        return XmlSource(path.resolve(), root, lines, True)
    root, lines = parse_with_lines(raw, path)
    return XmlSource(path.resolve(), root, lines, False)


def is_mjcf(path) -> bool:
    """True when the file is MJCF (a <mujoco> root); raises ModelLoadError as read_source."""
    path = Path(path)
    return path.suffix.lower() != ".xacro" and read_source(path).root.tag == "mujoco"

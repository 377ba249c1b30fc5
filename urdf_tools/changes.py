"""A Change: one edit of the tree, the finding that caused it, and the values before and after.

Shared by every repair (repairs.py, decompose.py) so that the report lists them all alike.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

from physics_bridge.model.findings import jsonable

__all__ = ["Change", "named_element"]


@dataclass(frozen=True)
class Change:
    """One edit: which finding caused it, on which element, the value before and after."""

    code: str
    element: str
    action: str
    before: Any
    after: Any

    def to_dict(self) -> dict:
        return {"code": self.code, "element": self.element, "action": self.action,
                "before": jsonable(self.before), "after": jsonable(self.after)}


def named_element(root: ET.Element, tag: str, name: str | None) -> ET.Element | None:
    """The first child <tag name=name> of root, or None."""
    for e in root.findall(tag):
        if e.get("name") == name:
            return e
    return None

"""Findings: problems (or noteworthy facts) about a robot description, kept as data.

The readers collect every problem they meet in a list of findings instead of stopping at the
first one, so that `urdf-fix` can report them all; `load_robot_model` raises on the first one
an engine cannot survive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InvalidArgument

SEVERITIES = ("error", "warning", "info")


@dataclass(frozen=True)
class Finding:
    """One problem. `element` is a path such as `link[panda_link7]/inertial`; `line` is the
    source line when known; `before` is the value found; `name` the link or joint concerned."""

    code: str
    severity: str
    element: str
    message: str
    before: Any = None
    line: int | None = None
    name: str | None = None

    def __post_init__(self):
        if self.severity not in SEVERITIES:
            raise InvalidArgument(f"severity must be one of {SEVERITIES}, got {self.severity!r}")

    def where(self, path) -> str:
        """`file: line N, element` for messages."""
        line = f"line {self.line}, " if self.line else ""
        return f"{path}: {line}{self.element}"

    def to_dict(self) -> dict:
        return {"code": self.code, "severity": self.severity, "element": self.element,
                "line": self.line, "message": self.message, "before": jsonable(self.before)}


def jsonable(value):
    """`value` with numpy types and non-finite floats made JSON-safe."""
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, np.integer)):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    return value

"""Where physics_bridge keeps what it computes once per file content: converted meshes, convex
decompositions, repaired bundled robots. `PHYSICS_BRIDGE_CACHE` overrides the default
~/.cache/physics_bridge."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["cache_root", "content_key"]


def cache_root(kind: str) -> Path:
    """The cache folder for one kind of artefact (`coacd`, `meshes`, `robots`)."""
    base = os.environ.get("PHYSICS_BRIDGE_CACHE")
    root = Path(base) if base else Path.home() / ".cache" / "physics_bridge"
    return root / kind


def content_key(*parts: bytes | str) -> str:
    """A short hash of file contents and settings: the cache entry's name."""
    h = hashlib.sha256()
    for part in parts:
        h.update(part if isinstance(part, bytes) else part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]

"""Robot-pixel masks: where each engine draws the robot, and how much two such masks agree.

Comparing masks instead of pixels checks the camera convention (pose, projection, image
orientation) while ignoring what legitimately differs between renderers: light, shadows,
materials and the ground.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidArgument

__all__ = ["mask_iou"]


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks of one shape (1.0 when both are empty)."""
    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if a.shape != b.shape:
        raise InvalidArgument(f"masks differ in shape: {a.shape} vs {b.shape}")
    union = np.logical_or(a, b).sum()
    return 1.0 if union == 0 else float(np.logical_and(a, b).sum() / union)

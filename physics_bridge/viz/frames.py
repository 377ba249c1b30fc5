"""Frame composition: engines side by side, labels, text overlays and markers (Pillow).

Every function takes and returns RGB uint8 arrays (height, width, 3), as `engine.render` gives
them, so the same helpers serve videos, the demo's stills and urdf-fix's picture.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np

from ..errors import InvalidArgument

__all__ = ["side_by_side", "stack", "annotate", "draw_markers", "label_bar", "paste_masked"]

BACKGROUND = (255, 255, 255)
TEXT = (20, 20, 20)
GAP = 4  # [px] between panels


@lru_cache(maxsize=8)
def _font(size: int):
    from PIL import ImageFont

    return ImageFont.load_default(size)


def _check(image) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise InvalidArgument(f"expected an RGB uint8 image (height, width, 3), got "
                              f"{a.dtype} {a.shape}")
    return a


def side_by_side(images: Sequence[np.ndarray], gap: int = GAP) -> np.ndarray:
    """Images of the same height in one row, `gap` white pixels apart."""
    imgs = [_check(i) for i in images]
    if not imgs:
        raise InvalidArgument("side_by_side needs at least one image")
    heights = {i.shape[0] for i in imgs}
    if len(heights) != 1:
        raise InvalidArgument(f"side_by_side needs images of one height, got {sorted(heights)}")
    spacer = np.full((imgs[0].shape[0], gap, 3), BACKGROUND, dtype=np.uint8)
    parts = [imgs[0]]
    for i in imgs[1:]:
        parts += [spacer, i]
    return np.concatenate(parts, axis=1)


def stack(rows: Sequence[np.ndarray], gap: int = GAP) -> np.ndarray:
    """Images in one column, `gap` white pixels apart; narrower ones are padded on the right."""
    imgs = [_check(i) for i in rows]
    if not imgs:
        raise InvalidArgument("stack needs at least one image")
    width = max(i.shape[1] for i in imgs)
    padded = [np.pad(i, ((0, 0), (0, width - i.shape[1]), (0, 0)), constant_values=255)
              for i in imgs]
    spacer = np.full((gap, width, 3), BACKGROUND, dtype=np.uint8)
    parts = [padded[0]]
    for i in padded[1:]:
        parts += [spacer, i]
    return np.concatenate(parts, axis=0)


def label_bar(width: int, text: str, size: int = 14) -> np.ndarray:
    """A white strip `width` wide holding one line of text: a panel's title. The font shrinks
    (down to 9 px) for a long line to fit; the strip's height stays that of `size`."""
    from PIL import Image, ImageDraw

    bar = Image.new("RGB", (int(width), size + 8), BACKGROUND)
    draw = ImageDraw.Draw(bar)
    fit = size
    while fit > 9 and draw.textlength(text, font=_font(fit)) > width - 12:
        fit -= 1
    draw.text((6, 3 + (size - fit) // 2), text, fill=TEXT, font=_font(fit))
    return np.asarray(bar)


def annotate(image: np.ndarray, lines: Sequence[str], size: int = 13,
             position: str = "top-left", colors: Sequence | None = None) -> np.ndarray:
    """A copy of `image` with `lines` of text on a translucent box in one corner
    (`top-left` or `bottom-left`); `colors` gives an RGB per line."""
    from PIL import Image, ImageDraw

    base = Image.fromarray(_check(image)).convert("RGBA")
    if not lines:
        return np.asarray(base.convert("RGB"))
    font = _font(size)
    draw = ImageDraw.Draw(base)
    widths = [draw.textlength(line, font=font) for line in lines]
    line_h = size + 3
    box_w, box_h = int(max(widths)) + 10, line_h * len(lines) + 6
    y0 = 4 if position == "top-left" else base.height - box_h - 4
    overlay = Image.new("RGBA", base.size, (0, 0, 0, 0))
    ImageDraw.Draw(overlay).rectangle((4, y0, 4 + box_w, y0 + box_h), fill=(255, 255, 255, 190))
    base = Image.alpha_composite(base, overlay)
    draw = ImageDraw.Draw(base)
    for k, line in enumerate(lines):
        color = tuple(colors[k]) if colors is not None else TEXT
        draw.text((9, y0 + 3 + k * line_h), line, fill=color, font=font)
    return np.asarray(base.convert("RGB"))


def draw_markers(image: np.ndarray, pixels, color=(220, 30, 30), radius: int = 5) -> np.ndarray:
    """A copy of `image` with a ring at each (column, row) of `pixels`; NaN rows are skipped."""
    from PIL import Image, ImageDraw

    out = Image.fromarray(_check(image))
    draw = ImageDraw.Draw(out)
    for col, row in np.atleast_2d(np.asarray(pixels, dtype=float)):
        if np.isfinite(col) and np.isfinite(row):
            draw.ellipse((col - radius, row - radius, col + radius, row + radius),
                         outline=tuple(color), width=2)
    return np.asarray(out)


def paste_masked(base: np.ndarray, top: np.ndarray, mask: np.ndarray,
                 fade: float = 0.6) -> np.ndarray:
    """`top` where `mask` is True, over `base` faded towards white by `fade` (0 keeps it):
    shapes drawn over a dimmed robot, whatever their depth."""
    base, top = _check(base), _check(top)
    mask = np.asarray(mask, dtype=bool)
    if base.shape != top.shape or mask.shape != base.shape[:2]:
        raise InvalidArgument(f"paste_masked needs images and a mask of one size, got "
                              f"{base.shape}, {top.shape}, {mask.shape}")
    out = (base.astype(float) * (1 - fade) + 255.0 * fade).astype(np.uint8)
    out[mask] = top[mask]
    return out

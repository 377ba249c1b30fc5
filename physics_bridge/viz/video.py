"""Writing frames: MP4 through imageio's ffmpeg plugin (the `video` extra), GIF and PNG through
Pillow. Every file goes through `physics_bridge.outputs` (checked first, written under a
temporary name beside its destination and renamed), so an interrupted run leaves no
half-written video behind."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from ..errors import CapabilityMissing, InvalidArgument
from ..outputs import output_file, replacing

__all__ = ["VIDEO_SUFFIXES", "check_video_path", "write_video", "write_image"]

VIDEO_SUFFIXES = (".mp4", ".gif")
VIDEO_EXTRA_HINT = 'install the video extra: pip install "physics-bridge[video]"'


def check_video_path(path, what: str = "video") -> Path:
    """`path` as a Path if its suffix is one we write and, for MP4, the writer is installed;
    raises before any episode runs, so a bad argument costs nothing."""
    suffix = Path(str(path)).suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise InvalidArgument(f"{what} {str(path)!r} must end in .mp4 or .gif")
    p = output_file(path, what=what)  # a folder, a read-only file, no permission: now
    if suffix == ".mp4":
        _imageio()
    return p


def _imageio():
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (the plugin imageio uses for .mp4)
    except ModuleNotFoundError:
        raise CapabilityMissing(f"MP4 needs imageio and imageio-ffmpeg; {VIDEO_EXTRA_HINT}, "
                                "or write a .gif instead") from None
    return imageio


def _even(frame: np.ndarray) -> np.ndarray:
    """H.264 with 4:2:0 chroma needs even sides: pad one white row or column if odd."""
    h, w = frame.shape[:2]
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), constant_values=255)


def write_video(path, frames: Iterable[np.ndarray], fps: float) -> Path:
    """Write RGB uint8 frames of one size to `path` (.mp4 or .gif) at `fps` frames per second."""
    path = check_video_path(path)
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise InvalidArgument(f"no frames to write to {path}")
    if len({f.shape for f in frames}) != 1:
        raise InvalidArgument(f"frames for {path} differ in size: "
                              f"{sorted({f.shape for f in frames})}")
    if not fps > 0:
        raise InvalidArgument(f"fps must be > 0, got {fps}")
    with replacing(path) as tmp:
        if path.suffix.lower() == ".gif":
            from PIL import Image

            images = [Image.fromarray(f) for f in frames]
            # GIF delays are whole centiseconds; Pillow rounds the millisecond value given
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                           duration=round(1000.0 / fps), loop=0, optimize=False)
        else:
            imageio = _imageio()
            with imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                    quality=7, macro_block_size=1,
                                    ffmpeg_log_level="error") as writer:
                for f in frames:
                    writer.append_data(_even(f))
    return path


def write_image(path, image: np.ndarray) -> Path:
    """Write one RGB uint8 image (PNG, or any format Pillow knows by the suffix)."""
    from PIL import Image

    path = Path(path)
    with replacing(path) as tmp:
        Image.fromarray(np.asarray(image)).save(tmp)
    return path

"""Write a sequence of RGB frames (from `crowdzoo.viz.frames.render_frame`) as a GIF or an MP4 video.

GIF needs only imageio (a crowdzoo dependency, with Pillow). MP4 needs the ``imageio-ffmpeg`` package, which
ships its own ffmpeg binary: ``pip install imageio-ffmpeg``.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np

__all__ = ["write_video", "VIDEO_FORMATS", "mp4_available"]

VIDEO_FORMATS = (".gif", ".mp4")
"""File extensions `write_video` writes."""

_MP4_HINT = ("writing .mp4 needs the imageio-ffmpeg package (it ships its own ffmpeg): "
             "`pip install imageio-ffmpeg`; or write a .gif instead, which needs nothing more")


def mp4_available() -> bool:
    """Whether `write_video` can write MP4 here (imageio-ffmpeg is installed)."""
    return importlib.util.find_spec("imageio_ffmpeg") is not None


def _checked(frames: Iterable[np.ndarray]):
    shape = None
    for i, f in enumerate(frames):
        f = np.asarray(f)
        if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ValueError(f"frames[{i}] must be an (H, W, 3) uint8 RGB image, got {f.dtype} {f.shape}")
        if shape is None:
            shape = f.shape
        elif f.shape != shape:
            raise ValueError(f"frames[{i}] has shape {f.shape}, but frames[0] has {shape}: all frames must match")
        yield f
    if shape is None:
        raise ValueError("frames is empty: a video needs at least one frame")


def _even(f: np.ndarray) -> np.ndarray:
    """Pad with edge pixels to even height and width, which H.264 in yuv420p requires."""
    h, w = f.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return f
    return np.pad(f, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def write_video(frames: Iterable[np.ndarray], path, fps: float = 10) -> Path:
    """Write frames as an animated GIF or an MP4 (H.264) video, chosen by the file extension.

    Args:
        frames: RGB images, each of shape (H, W, 3) uint8, all the same shape; any iterable (a generator is
            consumed once; MP4 frames are streamed, GIF frames are held in memory until written).
        path: Output file, ending in ``.gif`` or ``.mp4``.
        fps: Frames per second (> 0). With crowdzoo's 0.1 s step, ``fps=10`` plays in real time. GIF stores
            frame durations in 1/100 s, so its rate is rounded to that.

    Returns:
        The path written.

    Raises:
        ValueError: Unknown extension, no frames, frames of a wrong or changing shape, or a bad `fps`.
        ModuleNotFoundError: ``.mp4`` without imageio-ffmpeg installed (the message says how to get it).
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in VIDEO_FORMATS:
        raise ValueError(f"path {str(path)!r}: unknown video extension {ext!r}; valid ones are {list(VIDEO_FORMATS)}")
    fps = float(fps)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    path.parent.mkdir(parents=True, exist_ok=True)

    if ext == ".gif":
        import imageio.v3 as iio

        stack = np.stack(list(_checked(frames)))
        iio.imwrite(path, stack, extension=".gif", plugin="pillow", duration=1000.0 / fps, loop=0)
        return path

    if not mp4_available():
        raise ModuleNotFoundError(_MP4_HINT, name="imageio_ffmpeg")
    import imageio.v2 as iio2

    checked = _checked(frames)
    first = next(checked)  # raises the empty-frames error before a file is created
    writer = iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                             pixelformat="yuv420p", macro_block_size=1, quality=7)
    try:
        writer.append_data(_even(first))
        for f in checked:
            writer.append_data(_even(f))
    finally:
        writer.close()
    return path

"""Animations from frames: GIF, APNG (.png) and WebP through Pillow, MP4 through the optional
`renderer[video]` extra (imageio-ffmpeg). Written atomically, like every output.

APNG and WebP are lossless (their first frame is the still render, pixel for pixel); GIF has 256
colours a frame (a palette of its own, no dithering); GIF and MP4 have no alpha channel.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterable

import numpy as np

from .errors import RendererError
from .files import atomic_write
from .formats import ANIMATION_FORMATS

__all__ = ["FORMATS", "check_animation_path", "check_fps", "save_animation", "write_animation"]

FORMATS = tuple(ANIMATION_FORMATS)
VIDEO_EXTRA = "pip install 'renderer[video]' (imageio-ffmpeg)"
MAX_FPS = 1000.0            # WebP counts in milliseconds: beyond 1000 fps a frame would last 0 ms
# APNG stores a frame's delay as 16-bit milliseconds (at most 65.5 s), GIF as 16-bit hundredths;
# a frame a minute is within both (and within WebP's and H.264's).
MIN_FPS = 1.0 / 60.0


def check_animation_path(path: str | os.PathLike, field: str = "--output") -> str:
    """The file's format (".gif", ...) or RendererError naming `field`: an unknown extension, or
    .mp4 without the video extra (checked before anything is rendered)."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise RendererError(f"{field}: an animation is {', '.join(FORMATS)} (APNG for .png), got {str(path)!r}")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise RendererError(f"{field}: .mp4 needs the optional video extra: {VIDEO_EXTRA}") from None
    return suffix


def check_fps(fps, field: str = "--fps") -> float:
    """fps as a float in [MIN_FPS, MAX_FPS] (a frame a minute to a frame a millisecond), else
    RendererError naming `field`: every format can store such a frame's duration."""
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or \
            not MIN_FPS <= fps <= MAX_FPS:
        raise RendererError(f"{field}: must be a number in [1/60, {MAX_FPS:g}] (a frame a minute to a frame "
                            f"a millisecond), got {fps!r}")
    return float(fps)


def save_animation(frames: Iterable[np.ndarray], path: str | os.PathLike, fps: float = 25.0) -> Path:
    """Write (H, W, 4) uint8 frames (row 0 at the top) as an endlessly looping animation whose
    format follows the extension; `path` is replaced only once the whole file is written."""
    suffix = check_animation_path(path)
    return atomic_write(path, lambda handle: write_animation(frames, handle, suffix, fps))


def write_animation(frames: Iterable[np.ndarray], handle, suffix: str, fps: float = 25.0) -> None:
    """The animation of `frames` in the format of `suffix` (one of FORMATS) into a binary file."""
    fps = check_fps(fps, "fps")
    if suffix == ".mp4":
        return _write_mp4(frames, handle, fps)
    from PIL import Image

    images = [Image.fromarray(np.ascontiguousarray(frame), "RGBA") for frame in frames]
    if not images:
        raise RendererError("frames: an animation needs at least one frame")
    duration = 1000.0 / fps               # milliseconds a frame
    if suffix == ".gif":
        # One palette a frame, no dithering (flat areas stay flat from frame to frame); maximum
        # coverage keeps rare colours (a highlight) within a few levels where median cut lost 90.
        images = [image.convert("RGB").quantize(256, method=Image.Quantize.MAXCOVERAGE, dither=Image.Dither.NONE)
                  for image in images]
        # GIF counts in hundredths of a second: 25 fps is exact, 24 fps plays at 25.
        options = dict(format="GIF", duration=10 * max(1, round(duration / 10)), disposal=1)
    elif suffix == ".webp":
        options = dict(format="WEBP", duration=round(duration), lossless=True, exact=True, method=4)
    elif suffix == ".png":
        options = dict(format="PNG", duration=duration)
    else:
        raise RendererError(f"format: an animation is {', '.join(FORMATS)}, got {suffix!r}")
    images[0].save(handle, save_all=True, append_images=images[1:], loop=0, **options)


def _write_mp4(frames: Iterable[np.ndarray], handle, fps: float) -> None:
    """H.264 in 4:2:0 through ffmpeg (imageio-ffmpeg), streamed frame by frame into a private
    temporary file, then copied to `handle`; an odd width or height is padded by one pixel
    (4:2:0 needs even sides)."""
    import imageio_ffmpeg

    with tempfile.TemporaryDirectory(prefix="renderer-mp4-") as directory:
        path = os.path.join(directory, "animation.mp4")
        writer = None
        try:
            for frame in frames:
                if writer is None:
                    height, width = frame.shape[:2]
                    writer = imageio_ffmpeg.write_frames(
                        path, (width, height), pix_fmt_in="rgb24", fps=fps, codec="libx264", macro_block_size=1,
                        output_params=["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"], ffmpeg_log_level="error")
                    writer.send(None)                  # start ffmpeg
                writer.send(np.ascontiguousarray(frame[..., :3]))
        finally:
            if writer is not None:
                writer.close()
        if writer is None:
            raise RendererError("frames: an animation needs at least one frame")
        with open(path, "rb") as encoded:
            shutil.copyfileobj(encoded, handle)

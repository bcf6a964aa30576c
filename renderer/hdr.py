"""Radiance RGBE (.hdr) images: read and written in NumPy, for environment maps.

An RGBE pixel is three 8-bit mantissas and a shared exponent e: value = m * 2^(e - 136), zero
where e = 0 (Bruce Walter's rgbe.c, the format's reference reader). Scanlines are flat or in the
adaptive run-length form of Radiance's newer writer (each of the four channels run-length coded
apart). Sizes come from the header and are checked before any pixel is decoded.
"""
from __future__ import annotations

import os

import numpy as np

from . import limits
from .errors import SceneError
from .inputs import read_regular, show_path

_MAGIC = (b"#?RADIANCE", b"#?RGBE")
_HEADER_LIMIT = 1 << 16        # bytes of header lines before the resolution line


def read_hdr(path: str | os.PathLike, field: str = "environment") -> np.ndarray:
    """(H, W, 3) float32 linear values of an RGBE file, row 0 at the top. SceneError naming
    `field` and the file for anything else: not RGBE, a bad header or size, truncated data."""
    shown = show_path(path)
    data = read_regular(path, field, limit=(limits.MAX_MESH_FILE_BYTES, "environment", "MAX_MESH_FILE_BYTES"))

    def bad(why: str) -> SceneError:
        return SceneError(f"{field}: {shown!r} is not a readable Radiance .hdr file: {why}")

    if not data.startswith(_MAGIC):
        raise bad("it does not start with #?RADIANCE or #?RGBE")
    end = data.find(b"\n\n", 0, _HEADER_LIMIT)
    if end < 0:
        raise bad("no end of header (an empty line) in its first 64 KiB")
    header = data[:end].split(b"\n")
    formats = [line.split(b"=", 1)[1].strip() for line in header if line.startswith(b"FORMAT=")]
    if formats and formats[-1] != b"32-bit_rle_rgbe":
        raise bad(f"FORMAT {formats[-1][:40].decode('latin-1')!r} (only 32-bit_rle_rgbe is read)")
    line_end = data.find(b"\n", end + 2)
    words = data[end + 2:line_end if line_end >= 0 else None].split()
    if line_end < 0 or len(words) != 4 or words[0] != b"-Y" or words[2] != b"+X" \
            or not words[1].isdigit() or not words[3].isdigit():
        raise bad("the resolution line is not '-Y <height> +X <width>' (the standard orientation)")
    height, width = int(words[1]), int(words[3])
    if not (1 <= width <= limits.MAX_TEXTURE_SIDE and 1 <= height <= limits.MAX_TEXTURE_SIDE):
        raise SceneError(f"{field}: {width} x {height} texels in {shown!r}; each side must be in "
                         f"[1, {limits.MAX_TEXTURE_SIDE}] (MAX_TEXTURE_SIDE)")
    rgbe = _scanlines(np.frombuffer(data, dtype=np.uint8, offset=line_end + 1), width, height, bad)
    exponent = rgbe[..., 3].astype(np.int32)
    scale = np.where(exponent > 0, np.ldexp(np.float32(1.0), exponent - 136), 0.0).astype(np.float32)
    return rgbe[..., :3].astype(np.float32) * scale[..., None]


def _scanlines(raw: np.ndarray, width: int, height: int, bad) -> np.ndarray:
    """(H, W, 4) uint8 RGBE from the pixel data: flat, or one run-length-coded scanline after another."""
    flat = width * height * 4
    if width < 8 or width > 0x7FFF or len(raw) < 4 or not (raw[0] == 2 and raw[1] == 2 and raw[2] < 128):
        if len(raw) < flat:
            raise bad(f"{len(raw)} bytes of pixels for {width} x {height} (truncated)")
        return raw[:flat].reshape(height, width, 4)
    out = np.empty((height, 4, width), dtype=np.uint8)
    position = 0
    data = raw.tobytes()                           # indexing bytes gives ints, fast enough per run
    for row in range(height):
        head = data[position:position + 4]
        if len(head) < 4 or head[0] != 2 or head[1] != 2 or (head[2] << 8 | head[3]) != width:
            raise bad(f"scanline {row} does not start as its run-length header says (truncated or damaged)")
        position += 4
        for channel in range(4):
            column = 0
            target = out[row, channel]
            while column < width:
                if position >= len(data):
                    raise bad(f"the data ends in scanline {row} (truncated)")
                count = data[position]
                position += 1
                if count > 128:                    # a run of one value
                    count -= 128
                    if position >= len(data):
                        raise bad(f"the data ends in scanline {row} (truncated)")
                    if count > width - column:
                        raise bad(f"a run overflows scanline {row}")
                    target[column:column + count] = data[position]
                    position += 1
                else:                              # count literal values
                    if position + count > len(data):
                        raise bad(f"the data ends in scanline {row} (truncated)")
                    if count == 0 or count > width - column:
                        raise bad(f"a literal overflows scanline {row}")
                    target[column:column + count] = np.frombuffer(data, np.uint8, count, position)
                    position += count
                column += count
    return out.transpose(0, 2, 1)


def to_rgbe(values: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 RGBE of (H, W, 3) finite values >= 0 (the largest channel sets the exponent)."""
    values = np.asarray(values, dtype=np.float64)
    largest = values.max(axis=-1)
    mantissa, exponent = np.frexp(largest)          # largest = mantissa 2^exponent, mantissa in [0.5, 1)
    visible = largest >= 1e-32
    scale = np.where(visible, mantissa * 256.0 / np.where(visible, largest, 1.0), 0.0)
    rgbe = np.zeros(values.shape[:-1] + (4,), dtype=np.uint8)
    rgbe[..., :3] = np.clip(np.floor(values * scale[..., None]), 0, 255)
    rgbe[..., 3] = np.where(visible, exponent + 128, 0)
    return rgbe


def write_hdr(path: str | os.PathLike, values: np.ndarray) -> None:
    """Write (H, W, 3) finite values >= 0 as a flat (not run-length-coded) RGBE file."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 3 or values.shape[2] != 3 or not np.isfinite(values).all() or (values < 0).any():
        raise ValueError(f"values: expected finite (H, W, 3) values >= 0, got shape {values.shape}")
    height, width = values.shape[:2]
    header = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {height} +X {width}\n".encode()
    with open(path, "wb") as handle:
        handle.write(header + to_rgbe(values).tobytes())

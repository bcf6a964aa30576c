"""Texture images from files: the size read from the file's own header (PNG, JPEG, GIF, BMP, TGA,
WebP) and checked before Pillow decodes a pixel, then decoded by that format's Pillow plugin only.

Checking the header first keeps a small file that claims a huge image (a decompression bomb)
from allocating anything, and keeps Pillow's own warnings (decompression bombs, truncated TIFF
reads) off the user's terminal: no image that passes the check can raise one.
"""
from __future__ import annotations

import io
import struct

import numpy as np

from . import limits

FORMATS = "PNG, JPEG, GIF, BMP, TGA or WebP"       # for messages


class ImageProblem(Exception):
    """Why image bytes cannot be a texture, in a few words (no path, never the file's text)."""


def _png(data: bytes) -> tuple[int, int]:
    if len(data) < 24 or data[12:16] != b"IHDR":
        raise ImageProblem("a PNG file without its header (IHDR)")
    return struct.unpack(">II", data[16:24])


# JPEG start-of-frame markers (baseline, progressive, lossless, arithmetic): the frame's size.
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def _jpeg(data: bytes) -> tuple[int, int]:
    offset = 2
    while offset + 4 <= len(data):
        if data[offset] != 0xFF:
            raise ImageProblem("a JPEG file with a broken marker sequence")
        marker = data[offset + 1]
        if marker == 0xFF:                       # fill byte
            offset += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            offset += 2
            continue
        length = int.from_bytes(data[offset + 2:offset + 4], "big")
        if marker in _SOF:
            if offset + 9 > len(data):
                break
            height, width = struct.unpack(">HH", data[offset + 5:offset + 9])
            return width, height
        if marker == 0xD9 or length < 2:
            break
        offset += 2 + length
    raise ImageProblem("a JPEG file without a frame header (SOF)")


def _gif(data: bytes) -> tuple[int, int]:
    if len(data) < 10:
        raise ImageProblem("a GIF file without its screen descriptor")
    return struct.unpack("<HH", data[6:10])


def _bmp(data: bytes) -> tuple[int, int]:
    if len(data) < 26:
        raise ImageProblem("a BMP file without its header")
    header = int.from_bytes(data[14:18], "little")
    if header == 12:                             # OS/2 BITMAPCOREHEADER
        return struct.unpack("<HH", data[18:22])
    width, height = struct.unpack("<ii", data[18:26])
    return width, abs(height)                    # a negative height is a top-down image


def _tga(data: bytes) -> tuple[int, int]:
    if len(data) < 18 or data[1] not in (0, 1) or data[2] not in (1, 2, 3, 9, 10, 11):
        raise ImageProblem(f"not a {FORMATS} image")
    return struct.unpack("<HH", data[12:16])


def _webp(data: bytes) -> tuple[int, int]:
    chunk = data[12:16]
    if chunk == b"VP8X" and len(data) >= 30:
        return 1 + int.from_bytes(data[24:27], "little"), 1 + int.from_bytes(data[27:30], "little")
    if chunk == b"VP8L" and len(data) >= 25 and data[20] == 0x2F:
        bits = int.from_bytes(data[21:25], "little")
        return 1 + (bits & 0x3FFF), 1 + ((bits >> 14) & 0x3FFF)
    if chunk == b"VP8 " and len(data) >= 30 and data[23:26] == b"\x9d\x01\x2a":
        width, height = struct.unpack("<HH", data[26:30])
        return width & 0x3FFF, height & 0x3FFF
    raise ImageProblem("a WebP file without a frame header")


# (Pillow's format name, how the file starts, its header reader); TGA has no signature.
_SIGNATURES = (("PNG", b"\x89PNG\r\n\x1a\n", _png), ("JPEG", b"\xff\xd8", _jpeg), ("GIF", b"GIF8", _gif),
               ("BMP", b"BM", _bmp), ("WEBP", b"RIFF", _webp))


def image_size(data: bytes, suffix: str = "") -> tuple[str, int, int]:
    """(Pillow format name, width, height) from the header of image bytes; ImageProblem if they are
    empty, not one of FORMATS (a TGA is known by its suffix, `.tga`) or without a usable header."""
    if not data:
        raise ImageProblem("an empty file")
    for name, signature, read in _SIGNATURES:
        if data.startswith(signature) and (name != "WEBP" or data[8:12] == b"WEBP"):
            width, height = read(data)
            return name, width, height
    if suffix.lower() in (".tga", ".targa"):
        width, height = _tga(data)
        return "TGA", width, height
    raise ImageProblem(f"not a {FORMATS} image")


def check_side(width: int, height: int) -> None:
    """ImageProblem unless each side is in [1, MAX_TEXTURE_SIDE]."""
    side = limits.MAX_TEXTURE_SIDE
    if not (1 <= width <= side and 1 <= height <= side):
        raise ImageProblem(f"{width} x {height} texels; each side must be in [1, {side}] (MAX_TEXTURE_SIDE)")


def decode(data: bytes, size: tuple[str, int, int]) -> np.ndarray:
    """The (H, W, 4) uint8 RGBA pixels of image bytes whose image_size is `size` (checked by
    check_side first), decoded by that format's Pillow plugin alone; ImageProblem if Pillow cannot
    decode them (a truncated or corrupt file) or finds another size than the header's. 16-bit
    grey images keep their high bytes."""
    from PIL import Image

    name, width, height = size
    try:
        with Image.open(io.BytesIO(data), formats=[name]) as image:
            if image.size != (width, height):
                raise ImageProblem(f"its header says {width} x {height} texels, Pillow reads {image.size[0]} x "
                                   f"{image.size[1]}")
            if image.mode.startswith("I;16") or image.mode == "I":
                grey = (np.asarray(image).astype(np.uint32) >> 8).astype(np.uint8)
                return np.dstack([grey, grey, grey, np.full_like(grey, 255)])
            return np.asarray(image.convert("RGBA"))
    except ImageProblem:
        raise
    except Exception as error:      # Pillow raises many types for corrupt data; each is the file's fault
        raise ImageProblem(f"cannot be decoded as {name} (Pillow raised {type(error).__name__})") from None

"""Radiance RGBE files: values within the format's 8-bit mantissa of what was written, flat and
run-length-coded scanlines alike, and every unreadable file a one-line SceneError naming it."""
from __future__ import annotations

import numpy as np
import pytest

from renderer.errors import SceneError
from renderer.hdr import read_hdr, to_rgbe, write_hdr


def rle_scanlines(rgbe: np.ndarray) -> bytes:
    """Radiance's run-length form, written independently here: per scanline the header 2 2 w/256
    w%256, then each channel as runs (128 + n, value) of 3+ equal bytes and literals (n, bytes)."""
    out = bytearray()
    height, width = rgbe.shape[:2]
    for row in rgbe:
        out += bytes([2, 2, width >> 8, width & 255])
        for channel in row.T:
            i = 0
            while i < width:
                j = i
                while j < width and j - i < 127 and channel[j] == channel[i]:
                    j += 1
                if j - i >= 3:
                    out += bytes([128 + j - i, int(channel[i])])
                    i = j
                    continue
                j = i
                while j < width and j - i < 128 and not (j + 2 < width and channel[j] == channel[j + 1] == channel[j + 2]):
                    j += 1
                j = max(j, i + 1)
                out += bytes([j - i]) + bytes(channel[i:j].tolist())
                i = j
    return bytes(out)


def environment(height=16, width=32) -> np.ndarray:
    rng = np.random.default_rng(5)
    values = np.exp(rng.normal(0.0, 3.0, (height, width, 3)))        # a wide range, as skies have
    values[:, :8] = [2.5, 0.75, 1e-3]                                 # runs
    values[0, 0] = 0.0
    return values


def test_flat_files_round_trip_within_the_mantissa(tmp_path):
    values = environment()
    write_hdr(tmp_path / "sky.hdr", values)
    read = read_hdr(tmp_path / "sky.hdr")
    assert read.shape == values.shape and read.dtype == np.float32
    largest = values.max(axis=-1, keepdims=True)
    assert (np.abs(read - values) <= largest / 128).all()             # two mantissa steps of the largest
    assert read[0, 0].tolist() == [0.0, 0.0, 0.0]


def test_run_length_coded_files_read_as_the_flat_ones(tmp_path):
    values = environment()
    write_hdr(tmp_path / "flat.hdr", values)
    header = f"#?RADIANCE\n# a comment\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=1.0\n\n-Y 16 +X 32\n".encode()
    (tmp_path / "rle.hdr").write_bytes(header + rle_scanlines(to_rgbe(values)))
    assert np.array_equal(read_hdr(tmp_path / "rle.hdr"), read_hdr(tmp_path / "flat.hdr"))


@pytest.mark.parametrize("content, expect", [
    (b"P6\n2 2\n255\n", "does not start with #?RADIANCE"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 8\n" + bytes(32), "FORMAT 'xyze'"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n", "no end of header"),
    (b"#?RADIANCE\n\n+Y 2 +X 8\n" + bytes(64), "resolution line"),
    (b"#?RADIANCE\n\n-Y 2 +X 8\n" + bytes(60), "truncated"),
    (b"#?RADIANCE\n\n-Y 1 +X 8\n\x02\x02\x00\x08\x85", "ends in scanline 0"),
    (b"#?RADIANCE\n\n-Y 1 +X 8\n\x02\x02\x00\x08\x8f\x01", "a run overflows scanline 0"),
    (b"#?RADIANCE\n\n-Y 99999 +X 99999\n", "99999 x 99999 texels"),
])
def test_unreadable_files_are_one_line_errors_naming_the_file(tmp_path, content, expect):
    path = tmp_path / "env.hdr"
    path.write_bytes(content)
    with pytest.raises(SceneError) as error:
        read_hdr(path)
    message = str(error.value)
    assert "\n" not in message and "env.hdr" in message and message.startswith("environment: ")
    assert expect.split("'")[0] in message, message


def test_write_refuses_values_it_cannot_store(tmp_path):
    for bad in (np.full((2, 2, 3), np.nan), np.full((2, 2, 3), -1.0), np.zeros((2, 2))):
        with pytest.raises(ValueError, match="values"):
            write_hdr(tmp_path / "x.hdr", bad)

"""Texture sampling as the GPU does it, in NumPy: wrap modes, nearest and bilinear filtering at
texel centres, the mipmap chain glGenerateMipmap builds and llvmpipe's level selection
(its piecewise-linear log2 of the squared footprint).

Images arrive as (H, W, 4) uint8 with row 0 at the top; GL's texel row 0 is the bottom
(texture coordinate v = 0), so levels are kept bottom row first here, values in [0, 1].
"""
from __future__ import annotations

import numpy as np

def wrap(index: np.ndarray, size: int, mode: str) -> np.ndarray:
    """Integer texel indices wrapped as GL does: REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT."""
    if mode == "repeat":
        return np.mod(index, size)
    if mode == "clamp":
        return np.clip(index, 0, size - 1)
    folded = np.mod(index, 2 * size) - size          # GL 3.3, table 3.19: (size - 1) - mirror(...)
    return (size - 1) - np.where(folded >= 0, folded, -(1 + folded))


def nearest(level: np.ndarray, uv: np.ndarray, mode: str) -> np.ndarray:
    """(N, 4) texels of a bottom-first (H, W, 4) float level at (N, 2) coordinates: floor(u W)."""
    height, width = level.shape[:2]
    i = wrap(np.floor(uv[:, 0] * width).astype(np.int64), width, mode)
    j = wrap(np.floor(uv[:, 1] * height).astype(np.int64), height, mode)
    return level[j, i]


def bilinear(level: np.ndarray, uv: np.ndarray, mode: str) -> np.ndarray:
    """(N, 4) bilinear samples: the four texels whose centres surround u W - 0.5, v H - 0.5."""
    height, width = level.shape[:2]
    x, y = uv[:, 0] * width - 0.5, uv[:, 1] * height - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    a, b = (x - x0)[:, None], (y - y0)[:, None]
    i0, j0 = x0.astype(np.int64), y0.astype(np.int64)
    i = (wrap(i0, width, mode), wrap(i0 + 1, width, mode))
    j = (wrap(j0, height, mode), wrap(j0 + 1, height, mode))
    return ((1 - a) * (1 - b) * level[j[0], i[0]] + a * (1 - b) * level[j[0], i[1]]
            + (1 - a) * b * level[j[1], i[0]] + a * b * level[j[1], i[1]])


def _halve(level: np.ndarray) -> np.ndarray:
    """One mipmap step of an (H, W, 4) uint8 level, as llvmpipe's glGenerateMipmap makes it
    (measured bit-exact on Mesa 22.3): where each side is even (or 1), horizontal pairs are
    averaged rounding half up, then vertical pairs of those the same way; an odd side is
    sampled bilinearly at the new texel centres (clamped) and rounded."""
    height, width = level.shape[:2]
    new_h, new_w = max(1, height // 2), max(1, width // 2)
    if height % 2 and height > 1 or width % 2 and width > 1:
        u, v = np.meshgrid((np.arange(new_w) + 0.5) / new_w, (np.arange(new_h) + 0.5) / new_h)
        sampled = bilinear(level.astype(np.float64), np.stack([u.ravel(), v.ravel()], axis=1), "clamp")
        return np.rint(sampled).reshape(new_h, new_w, 4).astype(np.int64)
    t = level.astype(np.int64)
    if width == 1:
        t = np.concatenate([t, t], axis=1)
    if height == 1:
        t = np.concatenate([t, t], axis=0)
    rows = (t[:, 0::2] + t[:, 1::2] + 1) >> 1
    return (rows[0::2] + rows[1::2] + 1) >> 1


def mipmaps(rgba: np.ndarray) -> list[np.ndarray]:
    """The mipmap chain as bottom-first float levels in [0, 1], down to 1 x 1 (`_halve`)."""
    level = rgba[::-1].astype(np.int64)
    chain = [level / 255.0]
    while level.shape[0] > 1 or level.shape[1] > 1:
        level = _halve(level)
        chain.append(level / 255.0)
    return chain


def fast_log2(x: np.ndarray) -> np.ndarray:
    """gallivm's lp_build_fast_log2: the exponent plus the mantissa's fraction, a piecewise-linear
    log2 exact at powers of two (x = m 2^e, m in [1, 2): e + m - 1)."""
    mantissa, exponent = np.frexp(x)                  # mantissa in [0.5, 1)
    return (exponent - 1) + (2.0 * mantissa - 1.0)


def level_of_detail(rho2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(magnify, level, blend) from rho2, the squared texel footprint of a pixel,
    max(|d(u W, v H)/dx|^2, |d(u W, v H)/dy|^2), as llvmpipe (Mesa 22.3) selects levels: lambda =
    fast_log2(rho2) / 2 (rho stays squared, the log halved), magnify where lambda <= 0; else
    the level floor(lambda) and the weight frac(lambda) of the next one (LINEAR_MIPMAP_LINEAR).
    Measured on llvmpipe, this fits within 2/255 where the exact log2 and fast_log2 of the
    unsquared rho are off by up to 7/255 and 10/255 (docs/lighting.md, "Textures")."""
    lam = 0.5 * fast_log2(np.maximum(rho2, 1e-300))
    magnify = lam <= 0.0
    lam = np.maximum(lam, 0.0)
    level = np.floor(lam).astype(np.int64)
    return magnify, level, lam - level


def sample(rgba: np.ndarray, uv: np.ndarray, filter: str, mode: str, rho2: np.ndarray | None = None,
           chain: list[np.ndarray] | None = None) -> np.ndarray:
    """(N, 4) texture colours at (N, 2) texture coordinates; rho2 (N,) for "mipmap" (see
    level_of_detail); chain: mipmaps(rgba) when already built."""
    if filter == "nearest":
        return nearest(rgba[::-1].astype(np.float64) / 255.0, uv, mode)
    if filter == "linear":
        return bilinear(rgba[::-1].astype(np.float64) / 255.0, uv, mode)
    chain = chain if chain is not None else mipmaps(rgba)
    magnify, level, blend = level_of_detail(rho2)
    last = len(chain) - 1
    level = np.clip(level, 0, last)
    out = np.empty((len(uv), 4))
    out[magnify] = bilinear(chain[0], uv[magnify], mode)
    for k in np.unique(level[~magnify]):
        sel = ~magnify & (level == k)
        colour = bilinear(chain[k], uv[sel], mode)
        if k < last:
            w = blend[sel][:, None]
            colour = np.where(w > 0, (1 - w) * colour + w * bilinear(chain[k + 1], uv[sel], mode), colour)
        out[sel] = colour
    return out

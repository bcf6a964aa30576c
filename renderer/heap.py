"""Keep freed memory in the process: glibc's malloc thresholds fixed for a rendering process.

By default glibc serves requests above a dynamic threshold (128 KiB at first) with mmap and gives
the free memory at the top of its heaps back to the OS whenever it exceeds a trim threshold (128
KiB, or twice the largest mmap'd block freed so far). llvmpipe's draw of a large mesh mallocs and
frees megabytes per frame, so in some heap states every frame hands them back and faults them in
again: thousands of page faults per frame of the default teapot (docs/architecture.md, "The heap").
Fixing both thresholds keeps that memory for the next frame.

The setting is process-wide, so the library never makes it on its own: the `renderer` command and
the worker processes renderer.batch spawns call keep_freed_memory() at their start, and a program
of its own that renders many frames may call it too. Pixels do not depend on it.
"""
from __future__ import annotations

import os

MMAP_THRESHOLD = 32 << 20      # glibc's largest: requests below it come from the heap (a 1080p frame)
TRIM_THRESHOLD = 256 << 20     # free memory a heap keeps at its top before it trims
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3      # mallopt's parameter numbers (malloc.h)


def is_glibc() -> bool:
    """Whether the C library this interpreter runs on is glibc."""
    try:
        return (os.confstr("CS_GNU_LIBC_VERSION") or "").startswith("glibc")
    except (AttributeError, ValueError, OSError):     # no confstr (Windows) or no such name: not glibc
        return False


def keep_freed_memory() -> bool:
    """Fix glibc's mmap and trim thresholds for this process (idempotent); False where the C
    library is not glibc (nothing is changed there)."""
    if not is_glibc():
        return False
    import ctypes

    mallopt = ctypes.CDLL(None).mallopt   # the C library the interpreter runs on
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))

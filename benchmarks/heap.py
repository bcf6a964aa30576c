"""The heap: frames of the default teapot in fresh processes, glibc's malloc thresholds as they
come and as renderer.heap.keep_freed_memory fixes them, the floor and the renderer alike.

The setting is process-wide and cannot be undone, so each run is a process of its own
(`python -m benchmarks.heap KIND SETTING WIDTH HEIGHT FRAMES` prints one JSON line); the runs
alternate round by round.
"""
from __future__ import annotations

import hashlib
import json
import resource
import subprocess
import sys
import time

import numpy as np

from benchmarks.cold_start import REPO
from benchmarks.timing import f, table
from renderer.heap import MMAP_THRESHOLD, TRIM_THRESHOLD, is_glibc, keep_freed_memory

# The renderer twice: holding the last Frame while the next renders (`frame = r.render(scene)` in a
# loop) and dropping each Frame at once; where a frame's array lies decides what glibc can trim.
KINDS = ("floor", "renderer", "renderer, frames dropped")
SETTINGS = ("default", "kept")


def _faults() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def child(kind: str, setting: str, width: int, height: int, frames: int) -> dict:
    """Median seconds and page faults per frame of `frames` frames after three untimed ones, and
    a digest of the last frame's pixels (rows bottom first for the floor, top first for the
    renderer)."""
    if setting == "kept" and not keep_freed_memory():
        raise SystemExit("benchmarks.heap: the C library is not glibc")
    from benchmarks.scenes import teapot_scene

    scene = teapot_scene()
    if kind == "floor":
        from benchmarks.floor import Floor
        from benchmarks.scenes import floor_spec
        from renderer.prepare import prepare_frame

        target = Floor(floor_spec(scene, prepare_frame(scene, width, height)), width, height)
        frame = target.frame
    else:
        from renderer.pipeline import Renderer

        target = Renderer(width, height)

        def frame():
            held = target.render(scene)
            return held.color if kind == "renderer" else None    # else the Frame goes at once
    try:
        for _ in range(3):
            frame()
        times, start_faults = [], _faults()
        for _ in range(frames):
            start = time.perf_counter()
            image = frame()
            times.append(time.perf_counter() - start)
        faults = (_faults() - start_faults) / frames
        if image is None:                                   # dropped: one more frame, kept
            image = target.render(scene).color
        digest = hashlib.blake2b(image.tobytes(), digest_size=16).hexdigest()
    finally:
        target.close()
    return {"seconds": float(np.median(times)), "faults": faults, "digest": digest}


def heap(bench) -> str:
    if bench.machine["backend"] != "egl":
        return f"Not measured: the floor uses EGL and this run's backend is {bench.machine['backend']}."
    if not is_glibc():
        return "Not measured: the C library is not glibc."
    config = bench.config
    cases = [(kind, setting, size) for size in config.warm_sizes for kind in KINDS for setting in SETTINGS]
    runs: dict[tuple, list[dict]] = {case: [] for case in cases}
    for round_ in range(config.heap_rounds):
        shift = round_ % len(cases)
        for kind, setting, (width, height) in cases[shift:] + cases[:shift]:
            argv = [sys.executable, "-m", "benchmarks.heap", *kind.split(), setting, str(width), str(height),
                    str(config.heap_frames)]
            out = subprocess.run(argv, cwd=REPO, check=True, capture_output=True, text=True).stdout
            runs[(kind, setting, (width, height))].append(json.loads(out.splitlines()[-1]))
    # A setting of the allocator changes no pixel: one image per program and size.
    same = all(len({run["digest"] for setting in SETTINGS for run in runs[(kind, setting, size)]}) == 1
               for kind in KINDS for size in config.warm_sizes)
    rows, results = [], []
    for kind, setting, (width, height) in cases:
        ms = 1e3 * float(np.median([run["seconds"] for run in runs[(kind, setting, (width, height))]]))
        faults = float(np.median([run["faults"] for run in runs[(kind, setting, (width, height))]]))
        results.append({"kind": kind, "setting": setting, "size": f"{width}x{height}", "ms": ms, "faults": faults})
        rows.append([kind, f"{width}x{height}", setting, f(ms), f"{faults:,.0f}"])
    bench.results["heap"] = {"rows": results, "same_images": same}
    by = {(r["kind"], r["setting"], r["size"]): r["ms"] for r in results}
    gains = "; ".join(f"{kind} at {size}: {by[(kind, 'kept', size)] / by[(kind, 'default', size)]:.2f}"
                      for size in dict.fromkeys(r["size"] for r in results) for kind in KINDS)
    return f"""Frames of the default teapot, the same Scene every frame, each run a fresh process: three
untimed frames, then the median of {config.heap_frames}; medians over {config.heap_rounds} alternating rounds of
every run. The floor reads into one preallocated array; "renderer" holds the last Frame while the
next one renders (`frame = r.render(scene)` in a loop), "renderer, frames dropped" lets each go at
once (`r.render(scene)`): where the frames' arrays lie decides what glibc hands back.
"default": glibc's malloc as it comes; "kept": `renderer.heap.keep_freed_memory()` first (mmap
threshold {MMAP_THRESHOLD >> 20} MiB, trim threshold {TRIM_THRESHOLD >> 20} MiB), as the `renderer` command, renderer.batch's worker
processes and this benchmark's own process do. Page faults are the process's minor faults per
timed frame (getrusage).

{table(["program", "size", "malloc", "ms / frame", "page faults / frame"], rows)}

Kept over default, ms per frame: {gains}. The last frame's pixels were
{"byte-identical" if same else "NOT the same"} in every run of a program and size, with either setting."""


if __name__ == "__main__":
    *kind, setting, width, height, frames = sys.argv[1:]
    print(json.dumps(child(" ".join(kind), setting, int(width), int(height), int(frames))))

"""Frames against the floor (benchmarks/floor.py): the small viewports, where the renderer's own
CPU work shows, and the warm frames at the larger sizes, MSAA off and on."""
from __future__ import annotations

import dataclasses
import itertools
import json
import subprocess
import sys
import tempfile
from collections import deque
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from benchmarks.cold_start import REPO
from benchmarks.config import Bench, Config
from benchmarks.floor import Floor
from benchmarks.scenes import floor_spec, icosphere_file, mesh_scene, teapot_scene
from benchmarks.timing import alternate, f, median_ms, medians, rounds_for, table
from renderer.gl_calls import counted_gl_calls
from renderer.views import orbit

ORBIT_STEP = 0.05          # degrees the camera turns about the target between frames of a moving run


def image_difference(ours: np.ndarray, floor_bottom_first: np.ndarray) -> tuple[int, int]:
    """(largest channel difference, pixels that differ) of the renderer's and the floor's frame."""
    difference = np.abs(ours.astype(np.int16) - floor_bottom_first[::-1].astype(np.int16))
    return int(difference.max()), int((difference.max(axis=-1) > 0).sum())


def gl_calls(frame) -> int:
    """The ModernGL calls one call of `frame()` makes, as renderer.gl_calls counts them."""
    with counted_gl_calls() as counts:
        frame()
    return sum(counts.values())


@contextmanager
def _pair(bench, scene, width: int, height: int, samples: int = 1):
    """A Renderer, its prepared frame of `scene` and a Floor drawing the same triangles, closed after."""
    with bench.renderer(width, height, samples) as renderer:
        prepared = renderer.prepare(scene)
        floor = Floor(floor_spec(scene, prepared), width, height, samples)
        try:
            yield renderer, prepared, floor
        finally:
            floor.close()


def _compare(pairs: list, rounds: int) -> list[tuple]:
    """(renderer, floor) frame functions, all of them alternating `rounds` times: for each pair the
    seconds of each, the image difference of one more frame of each and the GL calls of one more."""
    seconds = alternate({(i, k): pair[k] for i, pair in enumerate(pairs) for k in (0, 1)}, rounds)
    return [(seconds[i, 0], seconds[i, 1], image_difference(ours().color, floor()), (gl_calls(ours), gl_calls(floor)))
            for i, (ours, floor) in enumerate(pairs)]


def _grouped(ours_ms: list[float], floor_ms: list[float]) -> dict:
    """Medians over groups run apart (sets, processes), the ratio the median of theirs: pooled medians mix levels."""
    ratios = [ours / floor for ours, floor in zip(ours_ms, floor_ms, strict=True)]
    ours, floor = float(np.median(ours_ms)), float(np.median(floor_ms))
    return {"ours_ms": ours, "floor_ms": floor, "ratios": ratios, "ratio": float(np.median(ratios)),
            "overhead_us": 1e3 * (ours - floor)}


def _row(case, size, prepared, times: dict, difference, runs, calls, **extra) -> dict:
    return {"case": case, "size": size, "triangles": sum(d.mesh.triangle_count for d in prepared.draws), **times,
            "max_diff": difference[0], "diff_pixels": difference[1], "runs": runs, "ours_calls": calls[0],
            "floor_calls": calls[1], **extra}


def _cells(r: dict, ms_digits: int, ratio_digits: int) -> list:
    """A frame table's cells under `_headers`."""
    low, high = min(r["ratios"]), max(r["ratios"])
    return [f(r["ours_ms"], ms_digits), f(r["floor_ms"], ms_digits), f"**{f(r['ratio'], ratio_digits)}**",
            f"{f(low, ratio_digits)} - {f(high, ratio_digits)}", f"{r['overhead_us']:.0f}", r["ours_calls"],
            r["floor_calls"], f"{r['max_diff']} / {r['diff_pixels']}", r["runs"]]


def _headers(spread_over: str, rounds: str) -> list[str]:
    return ["renderer ms", "floor ms", "renderer / floor", f"renderer / floor over the {spread_over}",
            "overhead us / frame", "renderer GL calls / frame", "floor GL calls / frame",
            "max diff / pixels differing", rounds]


def small_viewport_runs(bench) -> list[dict]:
    """One process's small viewports: the same Scene and a new camera every frame, alternating."""
    config, size = bench.config, bench.config.small_size
    path, faces = icosphere_file(bench.tmp, config.small_sphere)
    results = []
    for name, scene in ((f"icosphere, {faces:,} triangles", mesh_scene(path)), ("default teapot", teapot_scene())):
        with _pair(bench, scene, size, size) as (still_r, prepared, still_floor), \
                _pair(bench, scene, size, size) as (moving_r, _, moving_floor):
            rounds = rounds_for(still_floor.frame, config.repeats, config.small_rounds, config.frame_seconds)
            views = orbit(scene, round(360 / ORBIT_STEP))[:rounds + 3]   # + the warm-up, compared and counted frames
            scenes = iter([dataclasses.replace(scene, camera=camera) for camera in views])   # built before the timing
            floor_eyes = iter([camera.eye for camera in views])
            same = (lambda: still_r.render(scene), still_floor.frame)
            moving = (lambda: moving_r.render(next(scenes)), lambda: moving_floor.frame(next(floor_eyes)))
            pairs = _compare([same], rounds) + _compare([moving], rounds)    # each alone: no other frames between
            compared = zip(("same Scene every frame", "new camera every frame"), pairs)
        for label, (ours, floor, difference, calls) in compared:
            results.append(_row(f"{name}: {label}", f"{size}x{size}", prepared,
                                _grouped([median_ms(ours)], [median_ms(floor)]), difference, rounds, calls))
    return results


def small_viewport(bench) -> str:
    # Medians over fresh processes: how fast one runs Python code can depend on where its code and data land.
    config = bench.config
    argv = [sys.executable, "-m", "benchmarks.frames", json.dumps(dataclasses.asdict(config)),
            bench.context or "auto", "kept" if bench.kept_memory else "default"]
    processes = [json.loads(subprocess.run(argv, cwd=REPO, check=True, capture_output=True, text=True)
                            .stdout.splitlines()[-1]) for _ in range(config.small_processes)]
    results = []
    for rows in zip(*processes, strict=True):
        results.append(dict(rows[0], **_grouped([row["ours_ms"] for row in rows], [row["floor_ms"] for row in rows]),
                            max_diff=max(row["max_diff"] for row in rows),
                            diff_pixels=max(row["diff_pixels"] for row in rows)))
    views = _many_views(bench)
    results.append(views)
    bench.results["small_viewport"] = results
    rows = [[r["case"], r["size"], f"{r['triangles']:,}", *_cells(r, 3, 2)] for r in results]
    return f"""Where rasterizing is cheap, so a frame costs mostly the renderer's own CPU work. "Same Scene": one
Scene object every frame (`Renderer.render`), the floor's uniforms unchanged. "New camera": a new Scene
every frame, its camera {ORBIT_STEP:g} degrees further round the target (`orbit`, built before the timing), the
floor uploading its new matrices. Each renderer and floor pair alternates on its own, {results[0]['runs']} rounds, in
each of {config.small_processes} fresh processes: medians of the rounds, then over the processes; the ratio is the median of
the processes' ratios (their range beside it). Last row, per view: `render_views(scene, orbit(scene,
{views['views']}))` against the floor drawing the same cameras, {views['runs']} rounds: **{views['ours_per_s']:.0f} views / s against the floor's {views['floor_per_s']:.0f}, \
{views['speed_ratio']:.2f} times its throughput**. GL calls: the ModernGL calls of one frame (`renderer.gl_calls`).
A moving teapot may be tessellated anew; the floor keeps the first frame's mesh.

{table(["case", "size", "triangles", *_headers("processes", "rounds per process")], rows)}"""


def _many_views(bench) -> dict:
    config, size = bench.config, bench.config.small_size
    path, faces = icosphere_file(bench.tmp, config.small_sphere)
    scene = mesh_scene(path)
    cameras = orbit(scene, config.small_views)
    eyes = [camera.eye for camera in cameras]        # orbit keeps target, up and the lens: the floor's
    with _pair(bench, scene, size, size) as (renderer, prepared, floor):
        differences = [image_difference(frame.color, floor.frame(eye))
                       for frame, eye in zip(renderer.render_views(scene, cameras), eyes, strict=True)]
        runs = {"ours": lambda: deque(renderer.render_views(scene, cameras), maxlen=0),   # each Frame dropped
                "floor": lambda: deque(map(floor.frame, eyes), maxlen=0)}
        times = medians(runs, config.repeats)
        calls = tuple(gl_calls(runs[run]) // len(cameras) for run in ("ours", "floor"))
    ours_ms, floor_ms = (times[run] / len(cameras) for run in ("ours", "floor"))
    return _row(f"icosphere, {faces:,} triangles: render_views, per view", f"{size}x{size}", prepared,
                _grouped([ours_ms], [floor_ms]), (max(d[0] for d in differences), sum(d[1] for d in differences)),
                config.repeats, calls, views=len(cameras), ours_per_s=1e3 / ours_ms, floor_per_s=1e3 / floor_ms,
                speed_ratio=floor_ms / ours_ms)


def warm_frames(bench) -> str:
    config = bench.config
    cases = [("default teapot", teapot_scene())]
    for subdivisions in config.warm_spheres:
        path, faces = icosphere_file(bench.tmp, subdivisions)
        cases.append((f"icosphere, {faces:,} triangles", mesh_scene(path)))
    results = []
    for samples, (width, height), (name, scene) in itertools.product(config.warm_samples, config.warm_sizes, cases):
        sets = []
        for _ in range(config.warm_sets):            # each set: a Renderer and the floor made anew
            with _pair(bench, scene, width, height, samples) as (renderer, prepared, floor):
                rounds = rounds_for(floor.frame, config.repeats, config.warm_rounds, config.frame_seconds)
                rounds = max(config.warm_set_rounds, -(-rounds // config.warm_sets))
                sets += _compare([(lambda: renderer.render(scene), floor.frame)], rounds)
        ours, floors, differences, calls = zip(*sets)
        results.append(_row(name, f"{width}x{height}", prepared, _grouped(list(map(median_ms, ours)),
                                                                         list(map(median_ms, floors))),
                            tuple(map(max, zip(*differences))), sum(map(len, ours)), calls[-1], samples=samples))
    bench.results["warm_frames"] = results
    rows = [[r["case"], r["size"], r["samples"], f"{r['triangles']:,}", *_cells(r, 2, 3)] for r in results]
    sets = (f"{config.warm_sets} sets, each with the renderer and the floor made anew (two instances of one program "
            f"can come out a few percent apart), alternating: medians of each set's rounds, then over the sets; the "
            f"ratio is the median of the sets' ratios (their range beside it)")
    return f"""`Renderer.render(scene)` of one already parsed Scene every frame (a new (H, W, 4) array with
row 0 at the top each time) against the floor drawing the same triangles into a preallocated array
(rows bottom first), MSAA resolve included where samples = 4; {sets}.

{table(["scene", "size", "MSAA", "triangles", *_headers("sets", "rounds")], rows)}"""


def floor_note(bench) -> str:
    with _pair(bench, teapot_scene(), 8, 8) as (_, _, floor):
        info = floor.ctx.info
    return f"""The floor (benchmarks/floor.py) is a plain ModernGL program with none of the renderer's code: its own
EGL context, GLSL (per-fragment Phong, one point light) and NumPy matrices, and per frame only make-current,
clear, draw (depth test; back-face culling where the renderer culls) and glReadPixels into a preallocated
array, of the renderer's triangle arrays taken once before the timing. "max diff / pixels differing"
compares the two images byte by byte (8-bit levels; the floor normalizes with GLSL's normalize, the renderer
overflow-safely, so a few pixels may round one level apart). Its context: {info['GL_RENDERER']},
{info['GL_VERSION']}."""


if __name__ == "__main__":
    # python -m benchmarks.frames CONFIG CONTEXT MALLOC: one process's small viewports as JSON.
    config_json, context, malloc = sys.argv[1:]
    if malloc == "kept":
        from renderer.heap import keep_freed_memory

        keep_freed_memory()
    with tempfile.TemporaryDirectory(prefix="renderer-bench-") as tmp:
        child = Bench(Config(**json.loads(config_json)), None if context == "auto" else context, Path(tmp),
                      kept_memory=malloc == "kept")
        print(json.dumps(small_viewport_runs(child)))

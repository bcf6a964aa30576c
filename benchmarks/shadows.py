"""Shadows: run time against error. For each light kind, filter and map size, the teapot over a
ground plane drawn with the light's map kept (a repeated frame or a new camera) and with a new
map each frame (the light moving), beside the frame without shadows; and the share of the
receivers' pixels whose shadowed/lit class differs from the reference's exact ray-cast shadows.
Then the 1080p frame of the 328k-triangle icosphere under one shadowed directional light."""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from benchmarks.scenes import icosphere_file
from benchmarks.timing import alternate, f, median_ms, table
from renderer.shadows import DEFAULT_MAP_SIZE, MAX_SHADOW_TEXTURE_BYTES

MAX_CUBE_MAP = int((MAX_SHADOW_TEXTURE_BYTES // 24) ** 0.5)     # 6 faces of 4-byte texels: 6,688, so 4096

LIGHTS = {
    "directional": {"type": "directional", "direction": [1.2, -2.0, -0.4]},
    "spot": {"type": "spot", "position": [-3.0, 7.0, 2.0], "direction": [3.0, -7.0, -2.0], "cutoff": 30.0,
             "exponent": 2.0},
    "point": {"type": "point", "position": [-2.0, 5.0, 2.5]},
}


def teapot_on_ground(kind: str, shadows: bool = True, **light) -> dict:
    """The shipped teapot (its material, camera and tolerance) over a 16 x 16 white ground plane."""
    return {"background": [0.08, 0.09, 0.11, 1.0], "ambient": [0.1, 0.1, 0.1],
            "camera": {"eye": [5.5, 4.5, 8.0], "target": [0.2, 1.0, 0.0], "fovy": 38.0, "near": 1.0, "far": 40.0},
            "lights": [{**LIGHTS[kind], "shadows": shadows, **light}],
            "materials": {"porcelain": {"ambient": [0.35, 0.12, 0.10], "diffuse": [0.80, 0.22, 0.16],
                                        "specular": [0.9, 0.9, 0.9], "shininess": 60.0},
                          "ground": {"ambient": [1.0, 1.0, 1.0], "diffuse": [1.0, 1.0, 1.0]}},
            "objects": [{"bezier": "teapot", "material": "porcelain", "rotate": [-90.0, 1.0, 0.0, 0.0],
                         "tolerance_px": 0.5},
                        {"mesh": "plane", "material": "ground", "scale": [8.0, 1.0, 8.0]}]}


def _moving(scene: dict):
    """A function returning `scene` with its light nudged by a new 1e-6 each call: a new map
    every frame, the image the same to the eye."""
    count = [0]

    def next_scene():
        count[0] += 1
        light = dict(scene["lights"][0])
        key = "position" if "position" in light else "direction"
        light[key] = [light[key][0] + 1e-6 * count[0], *light[key][1:]]
        return {**scene, "lights": [light]}
    return next_scene


def _classes(on: np.ndarray, off: np.ndarray) -> np.ndarray:
    return (on[..., :3] != off[..., :3]).any(axis=2)


def _band(exact: np.ndarray, pixels: int) -> np.ndarray:
    from renderer.masks import dilate3x3

    band = exact & dilate3x3(~exact) | ~exact & dilate3x3(exact)
    for _ in range(pixels):
        band = dilate3x3(band)
    return band


def shadows(bench) -> str:
    config = bench.config
    width, height = config.shadow_size
    error_width, error_height = config.shadow_error_size
    rows, results = [], []
    exact = {}
    with bench.renderer(error_width, error_height) as r:
        from renderer.pipeline import Renderer

        with Renderer(error_width, error_height, backend="reference") as reference:
            for kind in LIGHTS:
                on = reference.render(teapot_on_ground(kind), outputs=("color",)).color
                off = reference.render(teapot_on_ground(kind, shadows=False)).color
                exact[kind] = _classes(on, off)
        covered = r.render(teapot_on_ground("directional", shadows=False), outputs=("object_id",)).object_id > 0
        gpu_off = {kind: r.render(teapot_on_ground(kind, shadows=False)).color for kind in LIGHTS}
        errors = {}
        for kind in LIGHTS:
            judged = covered & ~_band(exact[kind], 2)
            for filter_ in ("hard", "pcf"):
                for size in config.shadow_map_sizes:
                    if kind == "point" and size > MAX_CUBE_MAP:
                        continue
                    gpu = _classes(r.render(teapot_on_ground(kind, shadow_map_size=size, shadow_filter=filter_)).color,
                                   gpu_off[kind])
                    wrong = gpu != exact[kind]
                    errors[(kind, filter_, size)] = (float(wrong[covered].mean()), float(wrong[judged].mean()))
    with bench.renderer(width, height) as r:
        for kind in LIGHTS:
            off_scene = teapot_on_ground(kind, shadows=False)
            moving_off = _moving(off_scene)
            base = alternate({"off": lambda: r.render(off_scene), "off, light moving": lambda: r.render(moving_off())},
                             config.repeats)
            off_ms, moving_off_ms = median_ms(base["off"]), median_ms(base["off, light moving"])
            for filter_ in ("hard", "pcf"):
                for size in config.shadow_map_sizes:
                    if kind == "point" and size > MAX_CUBE_MAP:
                        rows.append([kind, filter_, size, "-", "refused: a cube map of 6 faces above 1 GiB "
                                     "(MAX_SHADOW_TEXTURE_BYTES)", "-", "-", "-", "-", "-"])
                        continue
                    scene = teapot_on_ground(kind, shadow_map_size=size, shadow_filter=filter_)
                    moving = _moving(scene)
                    repeats = config.repeats if size <= 2048 else max(2, config.repeats // 3)
                    t = alternate({"kept": lambda: r.render(scene), "new": lambda: r.render(moving()),
                                   "off": lambda: r.render(off_scene)}, repeats)
                    kept, new, off = (median_ms(t[name]) for name in ("kept", "new", "off"))
                    everywhere, outside = errors[(kind, filter_, size)]
                    results.append({"kind": kind, "filter": filter_, "size": size, "kept_ms": kept, "new_ms": new,
                                    "off_ms": off, "error": everywhere, "outside_band": outside})
                    rows.append([kind, filter_, size, f(off), f(kept), f(kept / off), f(new), f(new / off),
                                 f(100 * everywhere, 3), f(100 * outside, 3)])
            rows.append([kind, "none", "-", f(off_ms), "-", "-", f"{f(moving_off_ms)} (light moving)", "-", "-", "-"])
    bench.results["shadows"] = results
    big = _large_frame(bench)
    return f"""The teapot (tolerance_px 0.5) over a white 16 x 16 ground plane, one light with `shadows = true`
at {width}x{height}. "off" is the same frame without shadows; "kept" repeats the frame, its map kept (as a
new camera does: an orbit, `render_views`); "new" nudges the light by 1e-6 each frame, so every frame
renders its map. Frame ms = `Renderer.render` (prepare, draw, read-back), medians of {config.repeats}
rounds (a third of them, at least 2, for maps above 2048), each row's three alternating. Error: the share of
covered pixels whose class (shadowed: the colour differs from the frame without shadows) differs from the
reference's exact ray-cast shadows at {error_width}x{error_height}, everywhere and outside a 2-pixel band
around the exact boundary.

{table(["light", "filter", "map", "off ms", "kept ms", "kept / off", "new ms", "new / off", "wrong %",
        "wrong % outside 2 px"], rows)}

{big}"""


def _large_frame(bench) -> str:
    """The 1080p frame (config.shadow_big_size) of the icosphere of config.shadow_big_sphere
    subdivisions over a plane, one directional light, default map, with and without shadows."""
    from renderer.scene import Scene

    config = bench.config
    width, height = config.shadow_big_size
    path, triangles = icosphere_file(bench.tmp, config.shadow_big_sphere)

    def scene(shadows: bool) -> Scene:
        return Scene.from_dict({
            "ambient": [0.1, 0.1, 0.1],
            "camera": {"eye": [0.0, 1.5, 3.5], "target": [0.0, -0.2, 0.0], "fovy": 45.0, "near": 0.5, "far": 20.0},
            "lights": [{**LIGHTS["directional"], "shadows": shadows}],
            "objects": [{"mesh": path, "shading": "phong"},
                        {"mesh": "plane", "scale": [4.0, 1.0, 4.0], "translate": [0.0, -1.0, 0.0]}]})

    on, off = scene(True), scene(False)
    with bench.renderer(width, height) as r:
        cameras = itertools.cycle([dataclasses.replace(on, camera=dataclasses.replace(on.camera, eye=(0.001 * k, 1.5, 3.5)))
                                   for k in range(2)])
        lights = (dataclasses.replace(on, lights=(dataclasses.replace(on.lights[0], direction=(-1.0 + 1e-6 * k, -2.0, -0.7)),))
                  for k in itertools.count(1))
        t = alternate({"off": lambda: r.render(off), "on": lambda: r.render(on),
                       "on, new camera": lambda: r.render(next(cameras))}, config.repeats)
        fresh = alternate({"new map": lambda: r.render(next(lights))}, max(2, config.repeats // 3))
    off_ms, on_ms, camera_ms, new_ms = (median_ms(x) for x in (t["off"], t["on"], t["on, new camera"], fresh["new map"]))
    bench.results["shadows_big"] = {"off_ms": off_ms, "on_ms": on_ms}
    rows = [["without shadows", f(off_ms), "1.00"], ["shadows, map kept (the same frame)", f(on_ms), f(on_ms / off_ms)],
            ["shadows, map kept (a new camera)", f(camera_ms), f(camera_ms / off_ms)],
            ["shadows, a new map each frame (the light moving)", f(new_ms), f(new_ms / off_ms)]]
    return f"""A {width}x{height} frame of the icosphere of {triangles:,} triangles on a plane under one directional
light, default map ({DEFAULT_MAP_SIZE}, hard), medians of {config.repeats} alternating rounds (the new-map row: of
{max(2, config.repeats // 3)}):

{table(["frame", "ms", "/ without shadows"], rows)}"""

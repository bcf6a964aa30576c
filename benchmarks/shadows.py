"""Shadows: run time against error, for each light kind, filter and map size, of the teapot over
a ground plane (its map kept, or new each frame); then a large model's 1080p frame."""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from benchmarks.scenes import icosphere_file, with_eye
from benchmarks.timing import f, medians, table
from renderer.masks import dilate3x3, edge_band
from renderer.pipeline import Renderer
from renderer.scene import Scene
from renderer.shadows import DEFAULT_MAP_SIZE, MAX_SHADOW_TEXTURE_BYTES

MAX_CUBE_MAP = int((MAX_SHADOW_TEXTURE_BYTES // 24) ** 0.5)     # 6 faces of 4-byte texels: 6,688, so 4096
FILTERS = ("hard", "pcf")

LIGHTS = {
    "directional": {"type": "directional", "direction": [1.2, -2.0, -0.4]},
    "spot": {"type": "spot", "position": [-3.0, 7.0, 2.0], "direction": [3.0, -7.0, -2.0], "cutoff": 30.0, "exponent": 2.0},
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
    """`scene` with its light nudged by a new 1e-6 at each call: a new map every frame, the same image to the eye."""
    light, nudges = scene["lights"][0], itertools.count(1)
    key = "position" if "position" in light else "direction"
    return lambda: {**scene, "lights": [{**light, key: [light[key][0] + 1e-6 * next(nudges), *light[key][1:]]}]}


def _shadowed(on: np.ndarray, off: np.ndarray) -> np.ndarray:
    """The pixels a shadow darkens: their colour differs from the frame without shadows."""
    return (on[..., :3] != off[..., :3]).any(axis=2)


def _errors(bench) -> dict:
    """(light, filter, map) -> the share of covered pixels misclassified against the reference's
    exact ray-cast shadows, everywhere and outside a 2-pixel band around their boundary."""
    width, height = bench.config.shadow_error_size
    errors = {}
    with bench.renderer(width, height) as r, Renderer(width, height, backend="reference") as reference:
        covered = r.render(teapot_on_ground("directional", shadows=False), outputs=("object_id",)).object_id > 0
        for kind in LIGHTS:
            off = teapot_on_ground(kind, shadows=False)
            exact = _shadowed(reference.render(teapot_on_ground(kind), outputs=("color",)).color,
                              reference.render(off).color)
            judged = covered & ~dilate3x3(dilate3x3(edge_band(exact)))   # the boundary's pixels and 2 more each side
            gpu_off = r.render(off).color
            for filter_, size in itertools.product(FILTERS, bench.config.shadow_map_sizes):
                if kind != "point" or size <= MAX_CUBE_MAP:
                    scene = teapot_on_ground(kind, shadow_map_size=size, shadow_filter=filter_)
                    wrong = _shadowed(r.render(scene).color, gpu_off) != exact
                    errors[(kind, filter_, size)] = (float(wrong[covered].mean()), float(wrong[judged].mean()))
    return errors


def shadows(bench) -> str:
    config = bench.config
    width, height = config.shadow_size
    errors = _errors(bench)
    rows, results = [], []
    with bench.renderer(width, height) as r:
        for kind in LIGHTS:
            off_scene = teapot_on_ground(kind, shadows=False)
            moving_off = _moving(off_scene)
            base = medians({"off": lambda: r.render(off_scene), "moving": lambda: r.render(moving_off())},
                           config.repeats)
            for filter_, size in itertools.product(FILTERS, config.shadow_map_sizes):
                if (kind, filter_, size) not in errors:
                    rows.append([kind, filter_, size, "-", "refused: a cube map of 6 faces above 1 GiB "
                                 "(MAX_SHADOW_TEXTURE_BYTES)", "-", "-", "-", "-", "-"])
                    continue
                scene = teapot_on_ground(kind, shadow_map_size=size, shadow_filter=filter_)
                moving = _moving(scene)
                repeats = config.repeats if size <= 2048 else max(2, config.repeats // 3)
                t = medians({"kept": lambda: r.render(scene), "new": lambda: r.render(moving()),
                             "off": lambda: r.render(off_scene)}, repeats)
                everywhere, outside = errors[(kind, filter_, size)]
                results.append({"kind": kind, "filter": filter_, "size": size, "kept_ms": t["kept"],
                                "off_ms": t["off"], "error": everywhere})
                rows.append([kind, filter_, size, f(t["off"]), f(t["kept"]), f(t["kept"] / t["off"]), f(t["new"]),
                             f(t["new"] / t["off"]), f(100 * everywhere, 3), f(100 * outside, 3)])
            rows.append([kind, "none", "-", f(base["off"]), "-", "-", f"{f(base['moving'])} (light moving)",
                         "-", "-", "-"])
    bench.results["shadows"] = results
    error_width, error_height = config.shadow_error_size
    return f"""The teapot (tolerance_px 0.5) over a white 16 x 16 plane, one light with `shadows = true`,
{width}x{height}. "off": the frame without shadows; "kept": the frame again, its map kept (as a new camera
keeps it); "new": the light nudged by 1e-6 each frame, so each frame renders its map. Frame ms =
`Renderer.render`, medians of {config.repeats} rounds (a third, at least 2, for maps above 2048), a row's three
alternating. Error: the share of covered pixels shadowed (their colour changed by the shadows) or not unlike
the reference's exact ray-cast shadows at {error_width}x{error_height}, everywhere and outside a 2-pixel band
around their boundary.

{table(["light", "filter", "map", "off ms", "kept ms", "kept / off", "new ms", "new / off", "wrong %",
        "wrong % outside 2 px"], rows)}

{_large_frame(bench)}"""


def _large_frame(bench) -> str:
    config = bench.config
    width, height = config.shadow_big_size
    path, triangles = icosphere_file(bench.tmp, config.shadow_big_sphere)
    on, off = (Scene.from_dict({
        "ambient": [0.1, 0.1, 0.1],
        "camera": {"eye": [0.0, 1.5, 3.5], "target": [0.0, -0.2, 0.0], "fovy": 45.0, "near": 0.5, "far": 20.0},
        "lights": [{**LIGHTS["directional"], "shadows": shadows}],
        "objects": [{"mesh": path, "shading": "phong"},
                    {"mesh": "plane", "scale": [4.0, 1.0, 4.0], "translate": [0.0, -1.0, 0.0]}]})
        for shadows in (True, False))
    cameras = itertools.cycle([with_eye(on, (0.001 * k, 1.5, 3.5)) for k in range(2)])
    (x, y, z), light = on.lights[0].direction, on.lights[0]          # a new map each frame: the light nudged
    lights = (dataclasses.replace(on, lights=(dataclasses.replace(light, direction=(x + 1e-6 * k, y, z)),))
              for k in itertools.count(1))
    new_map_repeats = max(2, config.repeats // 3)
    with bench.renderer(width, height) as r:
        t = medians({"off": lambda: r.render(off), "on": lambda: r.render(on),
                     "on, new camera": lambda: r.render(next(cameras))}, config.repeats)
        t |= medians({"new map": lambda: r.render(next(lights))}, new_map_repeats)
    rows = [[label, f(t[name]), f(t[name] / t["off"])] for name, label in (
        ("off", "without shadows"), ("on", "shadows, map kept (the same frame)"),
        ("on, new camera", "shadows, map kept (a new camera)"),
        ("new map", "shadows, a new map each frame (the light moving)"))]
    return f"""A {width}x{height} frame of a {triangles:,}-triangle icosphere on a plane, one directional light,
the default map ({DEFAULT_MAP_SIZE}, hard); medians of {config.repeats} alternating rounds ({new_map_repeats} for
a new map):

{table(["frame", "ms", "/ without shadows"], rows)}"""

"""Skip what a scene doesn't need: each saving's frame off and on, alternating, and the largest
image difference between the two (0: the saving changes no pixel)."""
from __future__ import annotations

import dataclasses

import numpy as np

import renderer.gl
from benchmarks.scenes import icosphere_file, mesh_scene, teapot_scene
from benchmarks.timing import f, medians, table
from renderer.lights import EyeLight
from renderer.mesh import sphere
from renderer.prepare import prepare_frame
from renderer.scene import Scene


def _diff(a: np.ndarray, b: np.ndarray) -> str:
    return f"max image diff {int(np.abs(a.astype(np.int16) - b.astype(np.int16)).max())}"


def _row(bench, what: str, before: str, after: str, functions: dict, note: str = "") -> list:
    """A saving's table row: `functions` draw its frame before and after, in that order."""
    b, a = medians(functions, bench.config.repeats).values()
    return [what, before, f(b), after, f(a), f(b / a), note]


def shader_variant(bench, width, height) -> list:
    """The variant the scene needs against one with every feature compiled in that leaves the
    image as it is (8 lights, 7 of them dark, spot, attenuation; two-sided lighting would relight
    the visible inside of the open teapot), both drawn by a GLBackend."""
    with bench.renderer(width, height) as special, bench.renderer(width, height) as general:
        prepared = special.prepare(teapot_scene())
        dark = EyeLight(0, np.zeros(3), np.array([0.0, 0.0, -1.0]), np.zeros(3), np.zeros(3), np.zeros(3),
                        np.array([1.0, 0.0, 0.0]), -1.0, 0.0)
        padded = dataclasses.replace(prepared, lights=prepared.lights + (dark,) * (8 - len(prepared.lights)))
        specialized, variant = special.render_prepared(prepared).color, renderer.gl.shader_variant
        renderer.gl.shader_variant = lambda frame, draw, outputs: dict(
            variant(frame, draw, outputs), HAS_SPOT=True, HAS_ATTENUATION=True, HAS_SPECULAR=True)
        try:                                              # the general frame is compiled now, once
            note = _diff(specialized, general.render_prepared(padded).color)
        finally:
            renderer.gl.shader_variant = variant
        return _row(bench, "shader variant (teapot, Phong, 1 point light)",
                    "all features: 8 lights, spot, attenuation, specular", "specialized by #define",
                    {"general": lambda: general.render_prepared(padded),
                     "specialized": lambda: special.render_prepared(prepared)}, note)


def culling(bench, width, height) -> list:
    """Frustum culling of objects (a row of spheres of which the camera sees a few) and of Bezier
    patches by their control nets (a close-up of the teapot's spout): prepare_frame + draw with
    cull=False against cull=True, on two Renderers."""
    n, teapot = bench.config.row_spheres, teapot_scene()
    row = Scene.from_dict({
        "camera": {"eye": [0, 1, 8], "target": [0, 0, 0], "fovy": 40.0, "near": 0.5, "far": 400.0},
        "lights": [{"type": "directional", "direction": [-1, -1, -1]}], "materials": {"m": {"diffuse": [0.7, 0.5, 0.3]}},
        "objects": [{"mesh": "sphere", "segments": 96, "material": "m", "translate": [3.0 * i, 0, 0]} for i in range(n)]})
    spout = dataclasses.replace(teapot, camera=dataclasses.replace(teapot.camera, eye=(4.5, 2.4, 1.8),
                                                                   target=(3.0, 2.0, 0.0), fovy=30.0))
    rows = []
    for what, scene, count in (
            (f"frustum culling of objects ({n} spheres of {sphere(96).triangle_count:,} triangles in a row)", row,
             lambda p: f"{len(p.draws)} drawn"),
            ("culling of Bezier patches by control net (spout close-up)", spout,
             lambda p: f"{sum(d.mesh.triangle_count for d in p.draws):,} triangles")):
        def frame(r, cull: bool):
            return r.render_prepared(prepare_frame(scene, width, height, cache=r.mesh_cache, cull=cull))

        with bench.renderer(width, height) as on, bench.renderer(width, height) as off:
            culled = prepare_frame(scene, width, height, cache=on.mesh_cache)
            unculled = prepare_frame(scene, width, height, cache=off.mesh_cache, cull=False)
            note = "prepare + draw; " + _diff(on.render_prepared(culled).color, off.render_prepared(unculled).color)
            rows.append(_row(bench, what, f"off: {count(unculled)}", f"on: {count(culled)}",
                             {"off": lambda: frame(off, False), "on": lambda: frame(on, True)}, note))
    return rows


def backface_culling(bench) -> list:
    path, faces = icosphere_file(bench.tmp, bench.config.backface_sphere)
    with bench.renderer(640, 480) as r:
        prepared = r.prepare(mesh_scene(path))
        no_cull = dataclasses.replace(prepared, draws=tuple(dataclasses.replace(d, cull_back=False)
                                                            for d in prepared.draws))
        return _row(bench, f"back-face culling (closed icosphere, {faces:,} triangles, 640x480)", "off", "on",
                    {"off": lambda: r.render_prepared(no_cull), "on": lambda: r.render_prepared(prepared)},
                    _diff(r.render_prepared(prepared).color, r.render_prepared(no_cull).color))


def skipping(bench) -> str:
    width, height = bench.config.large_size
    rows = [shader_variant(bench, width, height), *culling(bench, width, height), backface_culling(bench)]
    with bench.renderer(width, height) as r:
        scene = teapot_scene()
        rows.append(_row(bench, f"depth read-back (teapot, {width}x{height})", "outputs color, depth", "outputs color",
                         {"on": lambda: r.render(scene, outputs=("color", "depth")), "off": lambda: r.render(scene)}))
    return f"""Each row: the same frame with the saving off and on, alternating, median ms of {bench.config.repeats}
(warm frames, read-back included, {width}x{height} unless stated). "max image diff" checks that the
saving does not change the image (0 = identical). Culling off is `prepare_frame(..., cull=False)`.

{table(["what", "before", "ms", "after", "ms", "before / after", "note"], rows)}"""

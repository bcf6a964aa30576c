"""Skip what a scene doesn't need: each saving measured off and on, alternating, with the
largest image difference between the two (0: the saving changes no pixel).

One function per saving; each returns its table rows (what, before, ms, after, ms, ratio, note).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from benchmarks.harness import ShaderHarness
from benchmarks.scenes import icosphere_file, mesh_scene, teapot_scene
from benchmarks.tessellation import screen_error
from benchmarks.timing import alternate, f, median_ms, table

DEPTH = ("color", "depth")   # the outputs of a frame with depth


def _diff(a: np.ndarray, b: np.ndarray) -> int:
    return int(np.abs(a.astype(np.int16) - b.astype(np.int16)).max())


def _row(what, before, before_times, after, after_times, note="") -> list:
    b, a = median_ms(before_times), median_ms(after_times)
    return [what, before, f(b), after, f(a), f(b / a), note]


def shader_variant(bench, width, height) -> list:
    """The variant the scene needs against one with every feature compiled in."""
    from renderer.prepare import prepare_frame
    from renderer.shading import EyeLight

    with bench.renderer(width, height) as r:
        prepared = prepare_frame(teapot_scene(), width, height, cache=r.mesh_cache)
    dark = EyeLight(kind=0, position=np.zeros(3), axis=np.array([0.0, 0.0, -1.0]), ambient=np.zeros(3),
                    diffuse=np.zeros(3), specular=np.zeros(3), attenuation=np.array([1.0, 0.0, 0.0]),
                    cos_cutoff=-1.0, exponent=0.0)
    padded = dataclasses.replace(prepared, lights=prepared.lights + (dark,) * (8 - len(prepared.lights)))

    def everything(frame, draw):
        # Every feature that leaves this scene's image unchanged (two-sided lighting would not:
        # it relights the visible inside of the open teapot).
        return dict(frame.defines(draw), NUM_LIGHTS=8, HAS_SPOT=True, HAS_ATTENUATION=True, HAS_SPECULAR=True)

    special = ShaderHarness(prepared, bench.backend)
    general = ShaderHarness(prepared, bench.backend, defines=everything, uniform_frame=padded)
    try:
        diff = _diff(special.frame(), general.frame())
        t = alternate({"general": general.frame, "specialized": special.frame}, bench.config.repeats)
    finally:
        special.close(), general.close()
    return [_row("shader variant (teapot, Phong, 1 point light)", "all features: 8 lights, spot, attenuation, "
                 "specular", t["general"], "specialized by #define", t["specialized"], f"max image diff {diff}")]


def caches(bench, width, height) -> list:
    """A new Renderer's first frame against its second, and a camera-only change."""
    scene = teapot_scene()
    moved = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, eye=(5.6, 4.4, 8.1)))
    firsts, seconds, cameras = [], [], []
    for _ in range(bench.config.cache_rounds):
        with bench.renderer(width, height) as r:
            for times, frame_scene in ((firsts, scene), (seconds, scene), (cameras, moved)):
                start = time.perf_counter()
                r.render(frame_scene)
                times.append(time.perf_counter() - start)
    return [_row("caches (teapot): first frame of a new Renderer vs second", "first (compile, tessellate, "
                 "upload)", firsts, "second (same scene)", seconds,
                 f"then a camera-only change: {median_ms(cameras):.2f} ms")]


def _culling_row(bench, what, scene, width, height, count) -> list:
    """prepare_frame + draw with cull=False against cull=True, on two Renderers."""
    from renderer.prepare import prepare_frame

    with bench.renderer(width, height) as on, bench.renderer(width, height) as off:
        culled = prepare_frame(scene, width, height, cache=on.mesh_cache)
        unculled = prepare_frame(scene, width, height, cache=off.mesh_cache, cull=False)
        diff = _diff(on.render_prepared(culled).color, off.render_prepared(unculled).color)
        t = alternate({"off": lambda: off.render_prepared(prepare_frame(scene, width, height, cache=off.mesh_cache,
                                                                        cull=False)),
                       "on": lambda: on.render_prepared(prepare_frame(scene, width, height, cache=on.mesh_cache))},
                      bench.config.repeats)
    return [_row(what, f"off: {count(unculled)}", t["off"], f"on: {count(culled)}", t["on"],
                 f"prepare + draw; max image diff {diff}")]


def object_culling(bench, width, height) -> list:
    """Frustum culling of objects: a row of spheres of which the camera sees a few."""
    from renderer.mesh import sphere
    from renderer.scene import as_scene

    n = bench.config.row_spheres
    path = bench.tmp / "row.toml"
    objects = "\n".join(f'[[objects]]\nmesh = "sphere"\nsegments = 96\nmaterial = "m"\ntranslate = [{3.0 * i}, 0, 0]\n'
                        for i in range(n))
    path.write_text(f"""[camera]\neye = [0, 1, 8]\ntarget = [0, 0, 0]\nfovy = 40.0\nnear = 0.5\nfar = 400.0\n
[[lights]]\ntype = "directional"\ndirection = [-1, -1, -1]\n[materials.m]\ndiffuse = [0.7, 0.5, 0.3]\n{objects}""")
    triangles = sphere(96).triangle_count
    return _culling_row(bench, f"frustum culling of objects ({n} spheres of {triangles:,} triangles in a row)",
                        as_scene(path), width, height, lambda p: f"{len(p.draws)} drawn")


def patch_culling(bench, width, height) -> list:
    """Culling of Bezier patches by their control net: a close-up of the spout."""
    scene = teapot_scene()
    close = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, eye=(4.5, 2.4, 1.8),
                                                                 target=(3.0, 2.0, 0.0), fovy=30.0))
    return _culling_row(bench, "culling of Bezier patches by control net (spout close-up)", close, width, height,
                        lambda p: f"{sum(d.mesh.triangle_count for d in p.draws):,} triangles")


def backface_culling(bench) -> list:
    """Back-face culling of a closed mesh at 640x480."""
    from renderer.prepare import prepare_frame

    path, faces = icosphere_file(bench.tmp, bench.config.backface_sphere)
    scene = mesh_scene(path)
    with bench.renderer(640, 480) as r:
        prepared = prepare_frame(scene, 640, 480, cache=r.mesh_cache)
        no_cull = dataclasses.replace(prepared, draws=tuple(dataclasses.replace(d, cull_back=False)
                                                            for d in prepared.draws))
        diff = _diff(r.render_prepared(prepared).color, r.render_prepared(no_cull).color)
        t = alternate({"off": lambda: r.render_prepared(no_cull), "on": lambda: r.render_prepared(prepared)},
                      bench.config.repeats)
    return [_row(f"back-face culling (closed icosphere, {faces:,} triangles, 640x480)", "off", t["off"], "on",
                 t["on"], f"max image diff {diff}")]


def depth_readback(bench, width, height) -> list:
    scene = teapot_scene()
    with bench.renderer(width, height) as r:
        t = alternate({"on": lambda: r.render(scene, outputs=DEPTH), "off": lambda: r.render(scene)},
                      bench.config.repeats)
    return [_row(f"depth read-back (teapot, {width}x{height})", "outputs color, depth", t["on"], "outputs color", t["off"])]


def resolve_blit(bench, width, height) -> list:
    """A resolve blit at samples = 1 against reading the draw target (the harness, not a Renderer)."""
    from renderer.prepare import prepare_frame

    with bench.renderer(width, height) as r:
        prepared = prepare_frame(teapot_scene(), width, height, cache=r.mesh_cache)
    blit = ShaderHarness(prepared, bench.backend, force_resolve=True)
    direct = ShaderHarness(prepared, bench.backend)
    try:
        diff = _diff(blit.frame(), direct.frame())
        t = alternate({"blit": blit.frame, "direct": direct.frame}, bench.config.repeats)
    finally:
        blit.close(), direct.close()
    return [_row(f"resolve blit at samples = 1 (teapot, {width}x{height}, shader harness)", "always blit", t["blit"],
                 "read the draw target", t["direct"], f"max image diff {diff}")]


def _smallest_uniform_grid(patches, mvp, width, height, target: float) -> tuple[int, object, float]:
    """The smallest uniform n whose measured screen error is at most `target` (coarse steps up,
    then back down); returns (n, mesh, error)."""
    from renderer import tessellate

    def measured(n):
        mesh = tessellate.tessellate(patches, subdivisions=n)
        return mesh, screen_error(mesh, patches, mvp, width, height)

    n = 1
    mesh, error = measured(n)
    while error > target and n < 128:
        n += 1 if n < 16 else 4
        mesh, error = measured(n)
    while n > 1:
        smaller, smaller_error = measured(n - 1)
        if smaller_error > target:
            break
        n, mesh, error = n - 1, smaller, smaller_error
    return n, mesh, error


def pixel_tolerance(bench, width, height) -> list:
    """A pixel tolerance against the uniform grid of equal measured screen-space error."""
    from renderer import bezier, tessellate
    from renderer.prepare import prepare_frame

    patches = bezier.teapot_patches()
    repeats = bench.config.repeats
    rows = []
    for tolerance_px in bench.config.tolerances_px:
        scene = teapot_scene(tolerance_px=tolerance_px)
        with bench.renderer(width, height) as r:
            prepared = prepare_frame(scene, width, height, cache=r.mesh_cache)
            draw = prepared.draws[0]
            grid = tessellate.grid_for_tolerance(patches, tessellate.patch_tolerances_from_pixels(
                patches, draw.model_view, prepared.projection, width, height, tolerance_px))
            adaptive = tessellate.tessellate(patches, subdivisions=grid)
            target = screen_error(adaptive, patches, draw.mvp, width, height)
            n, uniform, error = _smallest_uniform_grid(patches, draw.mvp, width, height, target)
            uniform_scene = teapot_scene(subdivisions=n)
            t_cpu = alternate({"uniform": lambda: tessellate.tessellate(patches, subdivisions=n),
                               "adaptive": lambda: tessellate.tessellate(patches, subdivisions=grid)}, repeats)
            t_gpu = alternate({"uniform": lambda: r.render(uniform_scene), "adaptive": lambda: r.render(scene)},
                              repeats)
        rows.append([f"pixel tolerance vs uniform grid (teapot, {width}x{height}, equal screen error)",
                     f"uniform n = {n}: {uniform.triangle_count:,} triangles, {error:.3f} px",
                     f"{median_ms(t_cpu['uniform']):.1f} + {median_ms(t_gpu['uniform']):.1f}",
                     f"tolerance_px = {tolerance_px:g}: {adaptive.triangle_count:,} triangles, {target:.3f} px",
                     f"{median_ms(t_cpu['adaptive']):.1f} + {median_ms(t_gpu['adaptive']):.1f}",
                     f(uniform.triangle_count / adaptive.triangle_count) + " (triangles)",
                     "ms = tessellation + warm frame"])
    return rows


def skipping(bench) -> str:
    width, height = bench.config.skip_size
    rows = (shader_variant(bench, width, height) + caches(bench, width, height)
            + object_culling(bench, width, height) + patch_culling(bench, width, height) + backface_culling(bench)
            + depth_readback(bench, width, height) + resolve_blit(bench, width, height)
            + pixel_tolerance(bench, width, height))
    bench.results["skipping"] = rows
    return f"""Each row: the same frame with the saving off and on, alternating, median ms of {bench.config.repeats}
(warm frames, read-back included, {width}x{height} unless stated). "max image diff" checks that the
saving does not change the image (0 = identical). Culling off is `prepare_frame(..., cull=False)`.

{table(["what", "before", "ms", "after", "ms", "before / after", "note"], rows)}

The screen-space error of a tessellation is measured, not assumed: every triangle is sampled on a
barycentric lattice (6 steps a side) and each sample, and the surface point at the same
interpolated (u, v), are projected with the frame's P @ V @ M; the error is the largest distance
between the two in pixels. The uniform grid is the smallest n whose measured error is at most that
of the pixel tolerance."""

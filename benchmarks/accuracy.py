"""Run time against error of the teapot: its tessellations (uniform and error-bounded grids) and
its shading (Gouraud and Phong over the uniform grids)."""
from __future__ import annotations

import numpy as np

from benchmarks.scenes import teapot_scene
from benchmarks.timing import f, medians, rendering, table
from renderer import bezier, tessellate
from renderer.compare import compare
from renderer.prepare import prepare_frame


def tessellation(bench) -> str:
    config = bench.config
    patches = bezier.teapot_patches()
    repeats = config.tess_repeats
    width, height = config.large_size
    specs = [("uniform", f"n = {n}", {"subdivisions": n}) for n in config.n_values]
    specs += [("tolerance", f"tol = {t:g}", {"tolerance": t}) for t in config.tolerances]
    with bench.renderer(width, height) as r:
        cpu = medians({label: (lambda o: lambda: tessellate.tessellate(patches, **o))(option)
                       for _, label, option in specs}, repeats)
        gpu = medians(rendering(r, {label: prepare_frame(teapot_scene(**option), width, height, cache=r.mesh_cache)
                                    for _, label, option in specs}), repeats)
    rows, results = [], []
    for kind, label, option in specs:
        mesh = tessellate.tessellate(patches, **option)
        error = tessellate.max_error(mesh, patches)
        results.append({"kind": kind, "label": label, "error": error, "cpu_ms": cpu[label], "gpu_ms": gpu[label]})
        rows.append([kind, label, f"{mesh.triangle_count:,}", f"{error:.3g}",
                     f"{option['tolerance']:.3g}" if kind == "tolerance" else "", f(cpu[label]), f(gpu[label])])
    bench.results["tessellation"] = results
    return f"""The 32 Utah teapot patches. Measured error = `tessellate.max_error` (the largest distance between mesh
and surface at the same (u, v), sampled both ways), object units; the teapot is about 6 units wide. CPU =
`tessellate.tessellate` (welded, crack-free, analytic normals). Frame = `render_prepared` of the default scene
with that tessellation at {width}x{height} (draw and read-back; buffers cached). Medians of {repeats}, each
column's runs alternating over all the settings.

{table(["grid", "setting", "triangles", "measured error", "requested tolerance", "CPU ms", f"frame ms ({width}x{height})"], rows)}"""


def shading(bench) -> str:
    config = bench.config
    width, height = config.large_size
    repeats = config.tess_repeats
    rows, results = [], []
    with bench.renderer(width, height) as r:
        reference = r.render(teapot_scene(subdivisions=config.reference_n), shading="phong").color
        frames = {(n, s): prepare_frame(teapot_scene(subdivisions=n), width, height, shading=s, cache=r.mesh_cache)
                  for n in config.n_values for s in ("gouraud", "phong")}
        times = medians(rendering(r, frames), repeats)
        images = {key: r.render_prepared(frame).color for key, frame in frames.items()}
    for (n, kind), image in images.items():
        report = compare(image, reference)
        mean = float(np.mean(report.mean_abs_error[:3]))
        results.append({"n": n, "shading": kind, "ms": times[(n, kind)], "mean_error": mean})
        rows.append([n, kind, f(times[(n, kind)]), f(mean, 3), max(report.max_abs_error[:3]),
                     "inf" if np.isinf(report.psnr) else f(report.psnr, 1),
                     "n/a" if report.flip_mean is None else f(report.flip_mean, 4)])
    bench.results["shading"] = results
    return f"""Each uniform teapot tessellation lit per vertex (Gouraud) and per fragment (Phong) at {width}x{height},
against Phong on n = {config.reference_n} (the same GPU path): 8-bit levels over pixels covered in both (mean
of R, G, B; max over them), PSNR over the image, FLIP mean (`renderer.compare.compare`; n/a without
flip-evaluator). Frame ms = `render_prepared` (draw and read-back), median of {repeats}, all rows alternating.

{table(["n", "shading", "frame ms", "mean abs error", "max abs error", "PSNR dB", "FLIP"], rows)}"""

"""Tessellation of the 32 teapot patches: uniform and error-bounded grids (measured error,
CPU time, frame time), the recursive de Casteljau path, and the screen-space error measure.
"""
from __future__ import annotations

import numpy as np

from benchmarks.recursive import tessellate_recursive
from benchmarks.scenes import teapot_scene
from benchmarks.timing import alternate, f, g, median_ms, table, timed


def tessellation(bench) -> str:
    from renderer import bezier, tessellate
    from renderer.prepare import prepare_frame

    config = bench.config
    patches = bezier.teapot_patches()
    repeats = config.tess_repeats
    width, height = config.tess_size
    specs = [("uniform", f"n = {n}", {"subdivisions": n}) for n in config.n_values]
    specs += [("tolerance", f"tol = {t:g}", {"tolerance": t}) for t in config.tolerances]
    rows, results = [], []
    with bench.renderer(width, height) as r:
        # All settings alternate in one loop, so a burst of load elsewhere hits them alike.
        cpu = alternate({label: (lambda o: lambda: tessellate.tessellate(patches, **o))(option)
                         for _, label, option in specs}, repeats)
        frames = {label: prepare_frame(teapot_scene(**option), width, height, cache=r.mesh_cache)
                  for _, label, option in specs}
        gpu = alternate({label: (lambda p: lambda: r.render_prepared(p))(frames[label])
                         for _, label, _ in specs}, repeats)
    for kind, label, option in specs:
        mesh = tessellate.tessellate(patches, **option)
        error = tessellate.max_error(mesh, patches)
        cpu_ms, gpu_ms = median_ms(cpu[label]), median_ms(gpu[label])
        results.append({"kind": kind, "label": label, "triangles": mesh.triangle_count, "error": error,
                        "cpu_ms": cpu_ms, "gpu_ms": gpu_ms})
        rows.append([kind, label, f"{mesh.triangle_count:,}", g(error),
                     g(option["tolerance"]) if kind == "tolerance" else "", f(cpu_ms), f(gpu_ms)])
    recursive = [[f"depth {depth} (n = {2 ** depth})", f"{tessellate_recursive(patches, depth)[0].shape[0]:,}",
                  f(timed(lambda: tessellate_recursive(patches, depth), repeats))]
                 for depth in config.recursive_depths]
    bench.results["tessellation"] = results
    return f"""The 32 Utah teapot patches. Measured error = `tessellate.max_error` (largest distance between
mesh and surface at the same (u, v), sampled both ways), object units; the teapot is about 6
units wide. CPU = `tessellate.tessellate` (welded, crack-free mesh with analytic normals), median
of {repeats}. Frame = `render_prepared` of the default scene with that tessellation at {width}x{height}
(draw and read-back; buffers cached), median of {repeats}. Each column's runs alternate over all
the settings.

{table(["grid", "setting", "triangles", "measured error", "requested tolerance", "CPU ms", f"frame ms ({width}x{height})"], rows)}

The recursive de Casteljau tessellation (benchmarks/recursive.py: every patch split into quadrants
`depth` times, vectorized over patches, unwelded quads), median of {repeats}:

{table(["recursion", "triangles", "CPU ms"], recursive)}"""


def screen_error(mesh, patches, mvp: np.ndarray, width: int, height: int, samples: int = 6) -> float:
    """Largest distance in pixels between projected mesh points and projected surface points at
    the same (u, v): every triangle of a tessellate.BezierMesh sampled on a barycentric lattice.

    mvp: (4, 4) float64 object -> clip; points behind the eye are skipped."""
    from renderer.bezier import patch_eval
    from renderer.transforms import clip_to_window

    i, j = np.meshgrid(np.arange(samples + 1), np.arange(samples + 1), indexing="ij")
    keep = i + j <= samples
    lam = np.stack([i[keep], j[keep], samples - i[keep] - j[keep]], axis=1) / samples
    tri = mesh.indices.astype(np.int64)
    worst = 0.0
    chunk = max(1, 200_000 // len(lam))
    for start in range(0, len(tri), chunk):
        t = slice(start, start + chunk)
        x = np.einsum("lk,tkc->tlc", lam, mesh.positions[tri[t]]).reshape(-1, 3)
        uv = np.einsum("lk,tkc->tlc", lam, mesh.triangle_uv[t]).reshape(-1, 2)
        pid = np.repeat(mesh.triangle_patch[t], len(lam))
        (s,) = patch_eval(patches, pid, uv[:, 0], uv[:, 1], order=0)
        a = x @ mvp[:3, :3].T + mvp[:3, 3]
        b = s @ mvp[:3, :3].T + mvp[:3, 3]
        wa = x @ mvp[3, :3] + mvp[3, 3]
        wb = s @ mvp[3, :3] + mvp[3, 3]
        front = (wa > 0) & (wb > 0)
        d = (clip_to_window(np.column_stack([a, wa])[front], width, height)
             - clip_to_window(np.column_stack([b, wb])[front], width, height))
        if len(d):
            worst = max(worst, float(np.linalg.norm(d, axis=1).max()))
    return worst

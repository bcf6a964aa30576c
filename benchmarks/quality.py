"""Accuracy against cost: Gouraud vs Phong over uniform teapot grids, and float64- vs
float32-built matrices by projected pixel error at growing world offsets.
"""
from __future__ import annotations

import numpy as np

from benchmarks.scenes import teapot_scene
from benchmarks.timing import alternate, f, g, median_ms, table


def shading(bench) -> str:
    from renderer.compare import compare
    from renderer.prepare import prepare_frame

    config = bench.config
    width, height = config.shading_size
    repeats = config.tess_repeats
    rows, results = [], []
    with bench.renderer(width, height) as r:
        reference = r.render(teapot_scene(subdivisions=config.reference_n), shading="phong").color
        frames = {(n, s): prepare_frame(teapot_scene(subdivisions=n), width, height, shading=s, cache=r.mesh_cache)
                  for n in config.n_values for s in ("gouraud", "phong")}
        times = alternate({key: (lambda p: lambda: r.render_prepared(p))(frame) for key, frame in frames.items()},
                          repeats)
        images = {key: r.render_prepared(frame).color for key, frame in frames.items()}
    for (n, kind), image in images.items():
        ms = median_ms(times[(n, kind)])
        report = compare(image, reference)
        mean = float(np.mean(report.mean_abs_error[:3]))
        worst = max(report.max_abs_error[:3])
        results.append({"n": n, "shading": kind, "ms": ms, "mean_error": mean, "max_error": worst,
                        "psnr": report.psnr, "flip": report.flip_mean})
        rows.append([n, kind, f(ms), f(mean, 3), worst, "inf" if np.isinf(report.psnr) else f(report.psnr, 1),
                     "n/a" if report.flip_mean is None else f(report.flip_mean, 4)])
    bench.results["shading"] = results
    return f"""Each uniform teapot tessellation drawn with per-vertex (Gouraud) and per-fragment (Phong)
lighting at {width}x{height}, against Phong on n = {config.reference_n} (the same GPU path). Errors in
8-bit levels over pixels covered in both images (mean of R, G, B; max over R, G, B), PSNR over the
whole image, FLIP mean (`renderer.compare.compare`; n/a without flip-evaluator). Frame ms =
`render_prepared` (draw and read-back), median of {repeats}, all rows alternating.

{table(["n", "shading", "frame ms", "mean abs error", "max abs error", "PSNR dB", "FLIP"], rows)}"""


def _window(mvp, points, dtype, width: int, height: int):
    """Window x, y of object points through mvp, every step in `dtype` (the GPU's is float32)."""
    p = np.hstack([points, np.ones((len(points), 1))]).astype(dtype)
    from renderer.transforms import clip_to_window

    return clip_to_window(p @ np.asarray(mvp, dtype).T, width, height)


def matrices(bench) -> str:
    from renderer import transforms

    rng = np.random.default_rng(5)
    width, height = 1920, 1080
    cameras = bench.config.cameras

    def errors(offset: float, n_cameras: int):
        out64, out32 = [], []
        for _ in range(n_cameras):
            target = offset + rng.uniform(-1, 1, 3)
            direction = rng.normal(size=3)
            eye = target + direction / np.linalg.norm(direction) * rng.uniform(2, 20)
            view = transforms.look_at(eye, target, (0.0, 1.0, 0.0))
            projection = transforms.perspective(rng.uniform(30, 90), width / height, 0.1, 100.0)
            model = transforms.translate(np.full(3, offset)) @ transforms.rotate(rng.uniform(0, 360), rng.normal(size=3))
            local = rng.uniform(-1, 1, (500, 3))             # object space: what the vertex buffer holds
            exact = _window(projection @ view @ model, local, np.float64, width, height)
            ours = _window(projection @ (view @ model), local.astype(np.float32), np.float32, width, height)
            f32 = lambda m: m.astype(np.float32)             # noqa: E731
            built32 = f32(projection) @ (f32(view) @ f32(model))   # products in float32
            theirs = _window(built32, local.astype(np.float32), np.float32, width, height)
            visible = np.all(np.abs(exact - [width / 2, height / 2]) < [width, height], axis=1)
            out64.append(np.abs(ours - exact)[visible].max(initial=0.0))
            out32.append(np.abs(theirs - exact)[visible].max(initial=0.0))
        return np.array(out64), np.array(out32)

    rows, results = [], []
    for offset in (0.0, 1e2, 1e3, 1e4, 1e5, 1e6):
        e64, e32 = errors(offset, cameras if offset == 0.0 else max(2, cameras // 4))
        results.append({"offset": offset, "f64_max": float(e64.max()), "f32_max": float(e32.max())})
        rows.append([f"{offset:g}", g(np.median(e64)), g(e64.max()), g(np.median(e32)), g(e32.max())])
    bench.results["matrices"] = results
    whole = [r["offset"] for r in results if r["f32_max"] >= 1.0]
    worst64 = max(r["f64_max"] for r in results)
    finding = (f"Matrices built in float32 are off by a pixel or more from a world offset of {whole[0]:g} on; "
               if whole else "Matrices built in float32 stay within a pixel at every offset tried; ")
    finding += f"float64-built ones stay within {worst64:.3g} px at every offset."
    return f"""Projected positions at 1920x1080, in pixels, against the exact float64 projection of the same
points. "float64 (ours)": V, P, M built and multiplied in float64, P @ (V @ M) rounded to float32
once, applied to float32 vertices in float32 as the GPU does. "float32": each matrix rounded to
float32 after it is built and the products taken in float32. {cameras} random cameras (eye 2-20 units
from the target, fovy 30-90 degrees; a quarter as many at each nonzero offset) with 500 random object
points each, the object and camera translated together by the world offset.

{table(["world offset", "float64: median max px", "float64: worst px", "float32: median max px", "float32: worst px"], rows)}

{finding}"""

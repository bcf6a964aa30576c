"""Frames against the floor: small viewports (where the renderer's own CPU work shows) and
warm frames at 640x480 and 1080p, each the renderer's median, the floor's median, the ratio
and the overhead per frame in microseconds, alternating in one process.
"""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.cold_start import REPO
from benchmarks.floor import Floor
from benchmarks.harness import ShaderHarness
from benchmarks.scenes import floor_spec, icosphere_file, mesh_scene, orbit_eyes, teapot_scene, with_eye
from benchmarks.timing import alternate, f, median_ms, rounds_for, table

ORBIT_STEP = 0.05          # degrees the camera turns about the target between frames of a moving run


def image_difference(ours: np.ndarray, floor_bottom_first: np.ndarray) -> tuple[int, int]:
    """(largest channel difference, pixels that differ) between the renderer's frame (rows top
    first) and the floor's (rows bottom first)."""
    difference = np.abs(ours.astype(np.int16) - floor_bottom_first[::-1].astype(np.int16))
    return int(difference.max()), int((difference.max(axis=-1) > 0).sum())


def _pair(bench, scene, width: int, height: int, samples: int = 1):
    """A Renderer, its prepared frame of `scene` and a Floor drawing the same triangles."""
    from renderer.prepare import prepare_frame

    renderer = bench.renderer(width, height, samples)
    prepared = prepare_frame(scene, width, height, cache=renderer.mesh_cache)
    return renderer, prepared, Floor(floor_spec(scene, prepared), width, height, samples)


def _result(name, size, triangles, ours_ms, floor_ms, difference, runs, **extra) -> dict:
    return {"case": name, "size": size, "triangles": triangles, "ours_ms": ours_ms, "floor_ms": floor_ms,
            "ratio": ours_ms / floor_ms, "overhead_us": 1e3 * (ours_ms - floor_ms),
            "max_diff": difference[0], "diff_pixels": difference[1], "runs": runs, **extra}


def _backend_ms(renderer, pairs: list) -> tuple[float, float]:
    """(uploads, backend's extra) in ms for new cameras. Each round draws a new camera's
    PreparedFrame, the same PreparedFrame again (which the backend redraws without set-up) and
    its twin (the same camera prepared again: an equal PreparedFrame, another object, so the
    full path, computing the same uniform bytes but finding them in the program already).
    Uploads = new minus twin; the extra = new minus the repeat. Medians."""
    new, repeat, twin = [], [], []
    renderer.render_prepared(pairs[0][0])              # warm-up
    for fresh, same_camera in pairs[1:]:
        for prepared, times in ((fresh, new), (fresh, repeat), (same_camera, twin)):
            start = time.perf_counter()
            renderer.render_prepared(prepared)
            times.append(time.perf_counter() - start)
    return median_ms(new) - median_ms(twin), median_ms(new) - median_ms(repeat)


def small_viewport_runs(bench) -> list[dict]:
    """One process's measurement of the small viewports (64x64): a 5,120-triangle icosphere and
    the default teapot, the same Scene every frame and a new Scene (a new camera) every frame."""
    from renderer.prepare import prepare_frame

    config = bench.config
    size = config.small_size
    path, faces = icosphere_file(bench.tmp, config.small_sphere)
    results = []
    for name, scene in ((f"icosphere, {faces:,} triangles", mesh_scene(path)), ("default teapot", teapot_scene())):
        still_r, prepared, still_floor = _pair(bench, scene, size, size)
        moving_r, _, moving_floor = _pair(bench, scene, size, size)
        twin = Floor(floor_spec(scene, prepared), size, size)     # the A/A control (see warm_frames)
        try:
            rounds = rounds_for(still_floor.frame, config.repeats, config.small_rounds, config.frame_seconds)
            eyes = orbit_eyes(scene, rounds + 2, ORBIT_STEP)          # + the warm-up frame
            scenes = [with_eye(scene, eye) for eye in eyes]           # built before the timing
            counters = {"ours": iter(range(len(eyes))), "floor": iter(range(len(eyes)))}
            still = image_difference(still_r.render(scene).color, still_floor.frame())
            times = alternate({
                "ours, same": lambda: still_r.render(scene),
                "floor, same": still_floor.frame,
                "ours, moving": lambda: moving_r.render(scenes[next(counters["ours"])]),
                "floor, moving": lambda: moving_floor.frame(eyes[next(counters["floor"])]),
                "twin": twin.frame,
            }, rounds)
            moved = image_difference(moving_r.render(scenes[-1]).color, moving_floor.frame(eyes[-1]))
            # prepare_frame alone for cameras not seen before (the orbit the other way round).
            others = [with_eye(scene, eye) for eye in orbit_eyes(scene, rounds + 2, -ORBIT_STEP)[1:]]
            counter = iter(range(len(others)))
            prepare_ms = median_ms(alternate({"prepare": lambda: moving_r.prepare(others[next(counter)])},
                                             rounds)["prepare"])
            # The uploads: a frame of a new camera's PreparedFrame, then its twin's (cameras of a
            # third orbit).
            third = [with_eye(scene, eye) for eye in orbit_eyes(scene, rounds + 2, 2 * ORBIT_STEP)[1:]]
            uploads_ms, backend_ms = _backend_ms(moving_r, [
                (moving_r.prepare(view), prepare_frame(view, size, size, cache=moving_r.mesh_cache)) for view in third])
        finally:
            for closing in (still_r, moving_r, still_floor, moving_floor, twin):
                closing.close()
        triangles = sum(d.mesh.triangle_count for d in prepared.draws)
        for kind, difference in (("same", still), ("moving", moved)):
            label = "same Scene every frame" if kind == "same" else "new camera every frame"
            results.append(_result(f"{name}: {label}", f"{size}x{size}", triangles,
                                   median_ms(times[f"ours, {kind}"]), median_ms(times[f"floor, {kind}"]),
                                   difference, rounds, prepare_ms=prepare_ms, uploads_ms=uploads_ms,
                                   backend_ms=backend_ms,
                                   **({"twin_ms": median_ms(times["twin"])} if kind == "same" else {})))
    return results


# The figures of one process's small viewports that are times: the median over the processes is taken.
_SMALL_TIMES = ("ours_ms", "floor_ms", "prepare_ms", "uploads_ms", "backend_ms", "twin_ms")


def _small_viewport_child(bench) -> list[dict]:
    """small_viewport_runs in a fresh process (`python -m benchmarks.frames CONFIG BACKEND MALLOC`)."""
    argv = [sys.executable, "-m", "benchmarks.frames", json.dumps(dataclasses.asdict(bench.config)),
            bench.backend or "auto", "kept" if bench.kept_memory else "default"]
    out = subprocess.run(argv, cwd=REPO, check=True, capture_output=True, text=True).stdout
    return json.loads(out.splitlines()[-1])


def small_viewport(bench) -> str:
    """The small viewports, each figure the median over config.small_processes fresh processes:
    how fast a process runs Python code can depend on where its code and data land in memory
    (the same prepare, back to back, has been seen to take up to twice as long in one fresh
    process as in another, and to vary little within one)."""
    config = bench.config
    size = config.small_size
    processes = [_small_viewport_child(bench) for _ in range(config.small_processes)]
    results = []
    for rows in zip(*processes, strict=True):
        merged = dict(rows[0])
        for key in _SMALL_TIMES:
            if key in merged:
                merged[key] = float(np.median([row[key] for row in rows]))
        merged.update(ratio=merged["ours_ms"] / merged["floor_ms"],
                      overhead_us=1e3 * (merged["ours_ms"] - merged["floor_ms"]),
                      max_diff=max(row["max_diff"] for row in rows),
                      diff_pixels=max(row["diff_pixels"] for row in rows),
                      ratios=[row["ratio"] for row in rows], prepare_all=[row["prepare_ms"] for row in rows])
        results.append(merged)
    bench.results["small_viewport"] = results
    path, faces = icosphere_file(bench.tmp, config.small_sphere)
    views = _many_views(bench, mesh_scene(path), size, faces)
    costs = []
    for same, moving in zip(results[::2], results[1::2]):
        costs.append(f"{same['case'].split(':')[0]}: {1e3 * (moving['ours_ms'] - same['ours_ms']):.0f} us "
                     f"(the floor's: {1e3 * (moving['floor_ms'] - same['floor_ms']):.0f} us); `Renderer.prepare` "
                     f"of a new camera, timed alone: {1e3 * moving['prepare_ms']:.0f} us "
                     f"({1e3 * min(moving['prepare_all']):.0f} to {1e3 * max(moving['prepare_all']):.0f} us over the "
                     f"processes), and its uploads: "
                     f"{1e3 * moving['uploads_ms']:.0f} us, together "
                     f"**{1e3 * (moving['prepare_ms'] + moving['uploads_ms']):.0f} us** (the backend's whole extra "
                     f"over a repeat of the frame: {1e3 * moving['backend_ms']:.0f} us)")
    twins = " and ".join(f"{r['twin_ms'] / r['floor_ms']:.3f} ({r['case'].split(':')[0]})" for r in results[::2])
    rows = [[r["case"], r["size"], f"{r['triangles']:,}", f(r["ours_ms"], 3), f(r["floor_ms"], 3),
             f"**{r['ratio']:.2f}**", f"{min(r['ratios']):.2f} - {max(r['ratios']):.2f}", f"{r['overhead_us']:.0f}",
             f"{r['max_diff']} / {r['diff_pixels']}", r["runs"]]
            for r in results]
    return f"""The regime where rasterizing is cheap, so a frame costs mostly the renderer's own CPU work.
"Same Scene": `Renderer.render(scene)` of one Scene object every frame, against the floor drawing the
same triangles with its uniforms unchanged. "New camera": a new Scene every frame, its camera turned
{ORBIT_STEP:g} degrees further about the target each time (the Scenes are built before the timing),
against the floor building and uploading its new matrices every frame. The four runs of a scene
alternate round by round, {results[0]['runs']} rounds, in each of {config.small_processes} fresh processes (how fast a
process runs Python code can depend on where its code and data land in memory); every time is
the median of the process's rounds, then the median over the processes, and the ratio's range
over the processes is given beside it. Overhead = renderer minus floor, per frame.
The floor draws the triangles of the renderer's first frame; a moving teapot may be tessellated anew
by the renderer as the camera turns, the floor keeps the first mesh. A fifth run alternating with
them, a twin of the floor (the same program, triangles and uniforms in a context of its own: an A/A
control), took {twins} times the floor's same-Scene time: differences of that size are this run's noise.

{table(["case", "size", "triangles", "renderer ms", "floor ms", "renderer / floor",
        "renderer / floor over the processes", "overhead us / frame", "max diff / pixels differing",
        "rounds per process"], rows)}

`Renderer.render_views(scene, orbit(scene, {views['views']}))` of the icosphere (every view drawn and read
back; the loop takes each Frame and drops it) against the floor drawing the same {views['views']} cameras one at
a time (a new camera, a frame, a read-back each); medians of {views['runs']} alternating rounds of all the views.

{table(["case", "size", "triangles", "views", "renderer views / s", "floor views / s", "renderer / floor (views / s)",
        "renderer ms / view", "floor ms / view", "overhead us / view", "max diff / pixels differing (all views)",
        "rounds"],
       [[views["case"], views["size"], f"{views['triangles']:,}", views["views"], f"{views['ours_per_s']:.0f}",
         f"{views['floor_per_s']:.0f}", f"**{views['speed_ratio']:.2f}**", f(views["ours_ms"], 3),
         f(views["floor_ms"], 3), f"{views['overhead_us']:.0f}", f"{views['max_diff']} / {views['diff_pixels']}",
         views["runs"]]])}

What a new camera costs over the same Scene (new camera minus same Scene, medians; prepare_frame,
the uniform uploads and the slower frame that follows more CPU work on this machine), and the two
parts timed alone: `Renderer.prepare` of scenes with cameras not seen before, back to back, and
the uploads as `render_prepared` of a new camera's PreparedFrame minus that of its twin (the same
camera prepared again, an equal PreparedFrame: both frames take the full path and compute the same
uniform bytes, only the first sends them; the difference also holds what llvmpipe does with changed
uniforms). In brackets, the backend's whole extra for a new camera: its frame minus the same
PreparedFrame drawn again right after it, which the backend redraws with no set-up (the uniform
bytes, the draw memo, the state checks and the uploads):
{"; ".join(costs)}."""


def _many_views(bench, scene, size: int, faces: int) -> dict:
    """render_views of config.small_views orbit cameras against the floor drawing the same
    cameras one at a time; per-view medians and views per second."""
    from renderer.views import orbit

    config = bench.config
    cameras = orbit(scene, config.small_views)
    eyes = [camera.eye for camera in cameras]        # orbit keeps target, up and the lens: the floor's
    renderer, prepared, floor = _pair(bench, scene, size, size)
    try:
        differences = [image_difference(frame.color, floor.frame(eye))
                       for frame, eye in zip(renderer.render_views(scene, cameras), eyes, strict=True)]

        def ours():
            for _ in renderer.render_views(scene, cameras):
                pass

        def floors():
            for eye in eyes:
                floor.frame(eye)

        times = alternate({"ours": ours, "floor": floors}, config.repeats)
    finally:
        renderer.close(), floor.close()
    count = len(cameras)
    ours_ms, floor_ms = median_ms(times["ours"]) / count, median_ms(times["floor"]) / count
    result = _result(f"icosphere, {faces:,} triangles: render_views", f"{size}x{size}",
                     sum(d.mesh.triangle_count for d in prepared.draws), ours_ms, floor_ms,
                     (max(d[0] for d in differences), sum(d[1] for d in differences)), config.repeats,
                     views=count, ours_per_s=1e3 / ours_ms, floor_per_s=1e3 / floor_ms, speed_ratio=floor_ms / ours_ms)
    bench.results["small_viewport_views"] = result
    return result


def _warm_set(bench, scene, width: int, height: int, samples: int, times: dict) -> tuple:
    """One set of the warm frames: a Renderer, the floor, the harness and the twin made anew,
    alternating; their seconds are added to `times`. Returns the image differences (floor,
    harness, twin), the frame's triangles and the set's own ratios (renderer / floor, twin / floor)."""
    config = bench.config
    renderer, prepared, floor = _pair(bench, scene, width, height, samples)
    harness = ShaderHarness(prepared, bench.backend, samples=samples)
    # The A/A control: a second instance of the floor, the same program drawing the same
    # triangles in its own context. Its ratio to the first is this run's noise.
    twin = Floor(floor_spec(scene, prepared), width, height, samples)
    try:
        ours = renderer.render(scene).color
        difference = image_difference(ours, floor.frame())
        harness_difference = image_difference(ours, harness.frame())
        # the floor's frame turned top first, as image_difference takes its first image
        twin_difference = image_difference(floor.frame()[::-1], twin.frame())
        rounds = rounds_for(floor.frame, config.repeats, config.warm_rounds, config.frame_seconds)
        rounds = max(config.warm_set_rounds, -(-rounds // config.warm_sets))
        measured = alternate({"ours": lambda: renderer.render(scene), "harness": harness.frame,
                              "floor": floor.frame, "twin": twin.frame}, rounds)
        for run, seconds in measured.items():
            times[run] += seconds
    finally:
        renderer.close(), floor.close(), harness.close(), twin.close()
    floor_ms = median_ms(measured["floor"])
    ratios = (median_ms(measured["ours"]) / floor_ms, median_ms(measured["twin"]) / floor_ms)
    return ((difference, harness_difference, twin_difference), sum(d.mesh.triangle_count for d in prepared.draws),
            ratios)


def _spread(ratios: list[float]) -> str:
    """The range of a ratio over the sets (each set's own medians)."""
    return f"{min(ratios):.3f} - {max(ratios):.3f}"


_GL_PACK_INVERT_MESA = 0x8758


def _read_backs(bench, scene, width: int, height: int) -> dict | None:
    """The read-back alone, after the floor's frame has finished (glFinish): the floor's kind
    (rows bottom first into its preallocated array) against the renderer's (rows top first by
    GL_MESA_pack_invert, into a new array each frame), alternating; plain ModernGL and ctypes
    calls on the floor's context. None where the driver has no GL_MESA_pack_invert."""
    import ctypes

    from renderer.prepare import prepare_frame

    floor = Floor(floor_spec(scene, prepare_frame(scene, width, height)), width, height)
    try:
        if "GL_MESA_pack_invert" not in floor.ctx.extensions:
            return None
        egl = ctypes.CDLL("libEGL.so.1")
        egl.eglGetProcAddress.restype, egl.eglGetProcAddress.argtypes = ctypes.c_void_p, (ctypes.c_char_p,)
        pixel_store = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_int)(egl.eglGetProcAddress(b"glPixelStorei"))
        images = {}

        def timed_read(top_first: bool) -> float:
            floor.frame()                        # draws, reads bottom first (untimed), then:
            floor.ctx.finish()
            pixel_store(_GL_PACK_INVERT_MESA, int(top_first))
            out = np.empty_like(floor.out) if top_first else floor.out
            start = time.perf_counter()
            floor.fbo.read_into(out, components=4, alignment=1)
            seconds = time.perf_counter() - start
            pixel_store(_GL_PACK_INVERT_MESA, 0)  # the floor's own reads stay bottom first
            images[top_first] = out
            return seconds

        rounds = bench.config.warm_rounds
        seconds: dict = {False: [], True: []}
        for round_ in range(rounds + 1):         # the first round is a warm-up
            for top_first in ((False, True) if round_ % 2 else (True, False)):
                value = timed_read(top_first)
                if round_:
                    seconds[top_first].append(value)
        same = bool(np.array_equal(images[True], images[False][::-1]))
    finally:
        floor.close()
    return {"size": f"{width}x{height}", "bottom_us": 1e3 * median_ms(seconds[False]),
            "top_us": 1e3 * median_ms(seconds[True]), "same": same, "rounds": rounds}


# The renderer's unit vectors (its length, then a division per component: each rounded once)
# and GLSL's normalize(), which the floor uses, as they read in the expanded fragment shader.
_BUILTIN_NORMALIZE = (
    ("len > MIN_LENGTH ? v / len : vec3(0.0)", "normalize(v)"),                          # the normal
    ("d > resolution ? to_light / d : vec3(0.0)", "normalize(to_light)"),                # the light vector
    ("position_length > MIN_LENGTH ? view / position_length : vec3(0.0)", "normalize(view)"),   # the view
)


def builtin_normalize(source: str) -> str:
    """The fragment shader `source` with its three unit vectors taken by GLSL's normalize()."""
    for exact, builtin in _BUILTIN_NORMALIZE:
        if exact not in source:
            raise ValueError(f"builtin_normalize: the fragment shader has no {exact!r}")
        source = source.replace(exact, builtin)
    return source


# The products the renderer takes ready-made (shaders/lighting.glsl, renderer.gl.colour_products),
# each formed where it is used instead, as the floor forms them; and the declarations of the
# operands that only those forms read.
_PRODUCTS_IN_SHADER = (
    ("= u_ambient_emissive;", "= u_ke + u_ka * u_global_ambient;"),
    ("u_diffuse_product[i]", "(u_kd * u_light_diffuse[i])"),
    ("u_specular_product[i]", "(u_ks * u_light_specular[i])"),
)
_PRODUCT_OPERANDS = ("uniform float u_alpha;", "uniform float u_alpha;\nuniform vec3 u_ks;\n"
                     "#if NUM_LIGHTS > 0\nuniform vec3 u_light_specular[NUM_LIGHTS];\n#endif")


def products_in_shader(source: str) -> str:
    """A vertex or fragment shader `source` with the colour products formed where they are used."""
    for ready_made, formed in (_PRODUCT_OPERANDS, *_PRODUCTS_IN_SHADER):
        if ready_made not in source:
            raise ValueError(f"products_in_shader: the shader has no {ready_made!r}")
        source = source.replace(ready_made, formed)
    return source


def product_operands(prepared, draw) -> list[tuple[str, bytes]]:
    """The float32 uniforms products_in_shader's forms read besides the renderer's: ks and each Ls."""
    return [("u_ks", np.asarray(draw.material.specular, "f4").tobytes()),
            ("u_light_specular", np.asarray([light.specular for light in prepared.lights], "f4").tobytes())]


def _edit_cost(bench, scene, width: int, height: int, edit, extra_uniforms=None) -> dict:
    """The renderer's shaders in the bare harness as they are against the same with its fragment
    shader edited by `edit` (reading `extra_uniforms` too), alternating, in config.warm_sets sets of
    fresh pairs (as the warm rows); medians over all the sets' rounds and the image difference."""
    from renderer.prepare import prepare_frame

    config = bench.config
    prepared = prepare_frame(scene, width, height)
    rounds = max(config.warm_set_rounds, -(-config.warm_rounds // config.warm_sets))
    times: dict = {"as_is": [], "edited": []}
    difference = (0, 0)
    for _ in range(config.warm_sets):
        as_is = ShaderHarness(prepared, bench.backend)
        edited = ShaderHarness(prepared, bench.backend, edit_fragment=edit, extra_uniforms=extra_uniforms)
        try:
            difference = max(difference, image_difference(as_is.frame()[::-1], edited.frame()))
            for run, seconds in alternate({"as_is": as_is.frame, "edited": edited.frame}, rounds).items():
                times[run] += seconds
        finally:
            as_is.close(), edited.close()
    return {"size": f"{width}x{height}", "as_is_ms": median_ms(times["as_is"]),
            "edited_ms": median_ms(times["edited"]), "max_diff": difference[0], "diff_pixels": difference[1],
            "rounds": len(times["as_is"])}


def warm_frames(bench) -> str:
    """The same Scene every frame at the larger sizes, MSAA off and on."""
    config = bench.config
    cases = [("default teapot", teapot_scene())]
    for subdivisions in config.warm_spheres:
        path, faces = icosphere_file(bench.tmp, subdivisions)
        cases.append((f"icosphere, {faces:,} triangles", mesh_scene(path)))
    results = []
    for samples in config.warm_samples:
        for width, height in config.warm_sizes:
            for name, scene in cases:
                times = {"ours": [], "harness": [], "floor": [], "twin": []}
                # Each set in contexts of its own: two instances of one program came out up to a few
                # percent apart in one alternation, and in another order in the next set.
                sets = [_warm_set(bench, scene, width, height, samples, times) for _ in range(config.warm_sets)]
                difference, harness_difference, twin_difference = (
                    tuple(max(one[0][k][i] for one in sets) for i in range(2)) for k in range(3))
                results.append(_result(name, f"{width}x{height}", sets[0][1], median_ms(times["ours"]),
                                       median_ms(times["floor"]), difference, len(times["ours"]), samples=samples,
                                       harness_ms=median_ms(times["harness"]), harness_diff=harness_difference[0],
                                       twin_ms=median_ms(times["twin"]), twin_diff=twin_difference[0],
                                       set_ratios=[one[2][0] for one in sets], twin_set_ratios=[one[2][1] for one in sets]))
    bench.results["warm_frames"] = results
    cheapest = cases[1]                          # the smaller icosphere: where the read weighs most
    reads = [r for r in (_read_backs(bench, cheapest[1], w, h) for w, h in config.warm_sizes) if r is not None]
    bench.results["read_backs"] = reads
    units = [_edit_cost(bench, cheapest[1], w, h, builtin_normalize) for w, h in config.warm_sizes]
    bench.results["unit_vectors"] = units
    products = [_edit_cost(bench, cheapest[1], w, h, products_in_shader, product_operands)
                for w, h in config.warm_sizes]
    bench.results["products"] = products
    rows = [[r["case"], r["size"], r["samples"], f"{r['triangles']:,}", f(r["ours_ms"]), f(r["harness_ms"]),
             f(r["floor_ms"]), f"**{r['ratio']:.3f}**", _spread(r["set_ratios"]), f"{r['overhead_us']:.0f}",
             f"{1e3 * (r['ours_ms'] - r['harness_ms']):.0f}", f(r["twin_ms"]), f"{r['twin_ms'] / r['floor_ms']:.3f}",
             _spread(r["twin_set_ratios"]),
             f"{r['max_diff']} / {r['diff_pixels']}", r["harness_diff"], r["twin_diff"], r["runs"]] for r in results]
    loop = [1e3 * (r["ours_ms"] - r["harness_ms"]) for r in results]
    shaders = [r["harness_ms"] / r["floor_ms"] for r in results]
    spread = [abs(r["twin_ms"] / r["floor_ms"] - 1) for r in results]
    faster = sum(x < 0 for x in loop)
    noise = (f" In {faster} of {len(loop)} rows the renderer was faster than the bare harness of its own shaders: "
             f"there the difference is below the noise of this machine." if faster else "")
    noise += (f" The floor's twin (the A/A control) differed from the floor by {100 * np.median(spread):.1f}% in the "
              f"median row and by up to {100 * max(spread):.1f}%: differences of that size between any two columns "
              f"are this run's noise.")
    sets = (f"medians over {config.warm_sets} sets, each made anew (the renderer, the floor and the two below, "
            f"each in a context of its own), the four runs alternating within a set (rounds: all the sets' "
            f"together); two instances of one program came out a few percent apart in one set and in another "
            f"order in the next, so the sets share that out; beside each ratio its range over the sets "
            f"(each set's own medians)" if config.warm_sets > 1
            else "medians, the runs alternating")
    return f"""`Renderer.render(scene)` of one already parsed Scene every frame (a new (H, W, 4) array with
row 0 at the top each time) against the floor drawing the same triangles into a preallocated array
(rows bottom first), MSAA resolve included where samples = 4; {sets}. To
tell the renderer's frame loop from its shaders, a third column runs the renderer's own shader
variant and uniform values in a bare harness (benchmarks/harness.py: clear, draw, read, nothing
else): renderer minus harness is the frame loop's cost, harness against floor the shaders'. A
fourth column, the floor's twin, is a second instance of the floor (the same program and
triangles in a context of its own), alternating with the other three: an A/A control, whose
ratio to the floor would be 1 on a quiet machine.

{table(["scene", "size", "MSAA", "triangles", "renderer ms", "harness ms", "floor ms", "renderer / floor",
        "renderer / floor over the sets", "overhead us / frame", "renderer - harness us", "twin ms", "twin / floor",
        "twin / floor over the sets",
        "max diff / pixels differing (floor)", "max diff (harness)", "max diff (twin)", "rounds"], rows)}

Medians over these rows: the frame loop (renderer minus harness) costs {np.median(loop):.0f} us per frame, and
the renderer's shaders take {np.median(shaders):.2f} times the floor's time (harness / floor).{noise}

{_read_back_text(reads, results, cheapest[0])}

{_unit_vector_text(units, results, cheapest[0])}

{_products_text(products, results, cheapest[0])}"""


def _floor_ms(results: list[dict], case: str, size: str) -> float:
    """The floor's frame of `case` at `size` without MSAA, the measure of a cost timed alone."""
    return next(r["floor_ms"] for r in results if r["case"] == case and r["size"] == size and r["samples"] == 1)


def _edit_rows(edits: list[dict], results: list[dict], case: str) -> list[list]:
    """One row per size of an _edit_cost measurement: the times, their difference (as it is minus
    edited) and its share of the floor's frame, the image difference and the rounds."""
    rows = []
    for edit in edits:
        floor_ms = _floor_ms(results, case, edit["size"])
        extra = 1e3 * (edit["as_is_ms"] - edit["edited_ms"])
        rows.append([edit["size"], f(edit["as_is_ms"]), f(edit["edited_ms"]), f"{extra:.0f}",
                     f"{100 * extra / (1e3 * floor_ms):.1f}%", f"{edit['max_diff']} / {edit['diff_pixels']}",
                     edit["rounds"]])
    return rows


def _unit_vector_text(units: list[dict], results: list[dict], case: str) -> str:
    """The unit-vector table: what the renderer's exact unit vectors cost over normalize()."""
    return f"""The renderer's unit vectors alone: its fragment shader in the bare harness ({case}, MSAA 1)
as it is and with its three unit vectors (the normal, the view and the light vector) taken by GLSL's
normalize() instead, as the floor takes them (builtin_normalize in benchmarks/frames.py), alternating
in sets of fresh pairs as in the rows above; medians over all the sets' rounds. The renderer divides
each component by the vector's length, so that each is rounded once; how normalize() rounds is left
to the driver. The difference is what the renderer's way costs on this driver; the last column but
one counts the pixels it changes.

{table(["size", "as it is ms", "with normalize() ms", "difference us",
        f"difference / floor's frame ({case}, MSAA 1)", "max diff / pixels differing", "rounds"],
       _edit_rows(units, results, case))}"""


def _products_text(products: list[dict], results: list[dict], case: str) -> str:
    """The products table: what forming the colour products per fragment would cost."""
    return f"""The renderer's ready-made colour products alone: its fragment shader in the bare harness ({case},
MSAA 1) as it is and with ke + ka Ga, kd Ld and ks Ls formed per fragment instead, as the floor forms
them (products_in_shader in benchmarks/frames.py; the renderer forms them once per draw on the CPU,
docs/lighting.md), alternating in sets of fresh pairs as in the rows above; medians over all the
sets' rounds. A negative difference is time the renderer's shader saves; the last column but one
counts the pixels it changes.

{table(["size", "as it is ms", "products per fragment ms", "difference us",
        f"difference / floor's frame ({case}, MSAA 1)", "max diff / pixels differing", "rounds"],
       _edit_rows(products, results, case))}"""


def _read_back_text(reads: list[dict], results: list[dict], case: str) -> str:
    """The read-back table: what rows top first in a new array cost over the floor's read."""
    if not reads:
        return "The read-back alone: not measured (the driver has no GL_MESA_pack_invert)."
    rows = []
    for read in reads:
        floor_ms = _floor_ms(results, case, read["size"])
        extra = read["top_us"] - read["bottom_us"]
        rows.append([read["size"], f"{read['bottom_us']:.0f}", f"{read['top_us']:.0f}", f"{extra:.0f}",
                     f"{100 * extra / (1e3 * floor_ms):.1f}%", "yes" if read["same"] else "**no**", read["rounds"]])
    return f"""The read-back alone, timed after the floor's frame has finished (glFinish), on the floor's context:
its own read (rows bottom first, into its preallocated array) against the renderer's kind (rows top
first by GL_MESA_pack_invert, into a new array every frame), alternating; medians. The difference is
what rows in image order and a frame the caller may keep cost on this driver, and the floor does not
pay. The last column but one checks that the two reads hold the same image, rows reversed.

{table(["size", "floor's read us", "top first, new array us", "difference us",
        f"difference / floor's frame ({case}, MSAA 1)", "same image", "rounds"], rows)}"""


FLOOR_NOTE = """The floor (benchmarks/floor.py) is a plain ModernGL program with none of the renderer's code: its
own context (EGL), its own GLSL (per-fragment Phong with one point light), its own view, projection
and normal matrices built with NumPy, and per frame only make-current, clear, draw (depth test, and
back-face culling where the renderer culls) and glReadPixels into a preallocated array. It draws the
renderer's own triangle arrays, taken once before the timing. "max diff / pixels differing" compares
the two images of the same frame byte by byte (8-bit levels; the floor normalizes vectors with GLSL's
normalize, the renderer with an overflow-safe one, so a few pixels may round one level apart)."""


if __name__ == "__main__":
    # python -m benchmarks.frames CONFIG BACKEND MALLOC: one process's small viewports as JSON.
    config_json, backend, malloc = sys.argv[1:]
    if malloc == "kept":
        from renderer.heap import keep_freed_memory

        keep_freed_memory()
    from benchmarks.run import Bench, Config

    config = Config(**json.loads(config_json))
    with tempfile.TemporaryDirectory(prefix="renderer-bench-") as tmp:
        child = Bench(config, None if backend == "auto" else backend, Path(tmp), kept_memory=malloc == "kept")
        print(json.dumps(small_viewport_runs(child)))

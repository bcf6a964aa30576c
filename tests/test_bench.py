"""`renderer bench --quick` writes its tables of measured numbers; the Renderer's hot-path caches
(prepared frame, uniform values, top-first read-back) never change what a frame shows.

No test here asserts a time: the machine is shared, so only the presence and consistency of
the measured numbers is checked, and the caches are checked against uncached renders.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import re

import numpy as np
import pytest

from renderer import bench
from renderer.scene import Material, Scene


def _tables(markdown: str) -> dict[str, list[list[str]]]:
    """Every Markdown table under each '## ' heading: rows of cells (header row included)."""
    tables, section = {}, None
    for line in markdown.splitlines():
        if line.startswith("## "):
            section = line[3:].strip()
        elif line.startswith("|") and not line.startswith("|---"):
            tables.setdefault(section, []).append([c.strip() for c in line.strip("|").split("|")])
    return tables


def _number(cell: str) -> float:
    return float(cell.replace("*", "").replace(",", ""))


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    directory = tmp_path_factory.mktemp("bench")
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(["--quick", "--output", str(directory / "benchmarks.md"),
                              "--plot", str(directory)])
    assert bench.run(args) == 0
    return directory, (directory / "benchmarks.md").read_text()


def test_quick_bench_writes_every_section(quick_run):
    directory, text = quick_run
    for heading in ("Machine", "End to end", "Cold start", "Tessellation", "Shading", "Matrices",
                    "Skip what a scene doesn't need"):
        assert f"## {heading}" in text
    assert "renderer bench --quick" in text                      # the command that produced it
    assert re.search(r"GL_RENDERER \| \S", text)
    plots = sorted(p.name for p in directory.glob("*.png"))
    try:
        import matplotlib  # noqa: F401
        assert plots == ["end_to_end.png", "shading.png", "tessellation.png"]
    except ImportError:
        assert plots == []


def test_end_to_end_table_holds_measured_ratios(quick_run):
    _, text = quick_run
    rows = _tables(text)["End to end: warm frames against the plain ModernGL floor"]
    header, body = rows[0], rows[1:]
    assert len(body) >= 4                                        # teapot and an icosphere, MSAA off and on
    col = {name: header.index(name) for name in ("floor ms", "ours ms", "ours / floor", "max abs diff (ours, floor)")}
    for row in body:
        floor, ours, ratio = (_number(row[col[k]]) for k in ("floor ms", "ours ms", "ours / floor"))
        assert floor > 0 and ours > 0
        assert ratio == pytest.approx(ours / floor, abs=2e-3)    # the ratio is of the printed medians
        assert _number(row[col["max abs diff (ours, floor)"]]) == 0      # the floor drew the same image


def test_tessellation_table_errors_fall_with_n(quick_run):
    _, text = quick_run
    rows = _tables(text)["Tessellation"]
    header = rows[0]
    uniform = [r for r in rows[1:] if r[0] == "uniform"]
    errors = [_number(r[header.index("measured error")]) for r in uniform]
    triangles = [_number(r[header.index("triangles")]) for r in uniform]
    assert errors == sorted(errors, reverse=True) and triangles == sorted(triangles)
    for row in rows[1:]:
        if row[0] == "tolerance":     # the measured error honours the requested tolerance
            assert _number(row[header.index("measured error")]) <= _number(row[header.index("requested tolerance")])


def test_cold_start_and_matrices_tables(quick_run):
    _, text = quick_run
    cold = {r[0]: r[1] for r in _tables(text)["Cold start"] if len(r) == 2}
    ours = _number(cold["`python -m renderer render -o out.png` (default teapot scene, 640x480)"])
    bare = _number(cold["`python scripts/bare_cold_start.py out.png`"])
    assert _number(cold["ratio"].split()[0]) == pytest.approx(ours / bare, abs=0.01)
    assert "none of `trimesh`" in text                            # a render imports no mesh-file or compare code
    matrices = _tables(text)["Matrices: float64 vs float32"][1:]
    worst64 = [_number(r[2]) for r in matrices]
    assert max(worst64) < 0.01                                   # float64-built matrices: sub-pixel everywhere


def test_screen_error_is_zero_for_a_flat_patch_and_matches_a_hand_projection():
    from renderer import tessellate

    # A bilinear (flat) patch is reproduced exactly by any grid: no screen error at all.
    corners = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 1, 0], [1, 1, 0]]], float)
    t = np.linspace(0, 1, 4)
    flat = np.array([[corners[0, 0] * (1 - a) * (1 - b) + corners[1, 0] * a * (1 - b)
                      + corners[0, 1] * (1 - a) * b + corners[1, 1] * a * b for b in t] for a in t])[None]
    mesh = tessellate.tessellate(flat, subdivisions=2)
    mvp = np.eye(4)
    mvp[3] = [0, 0, -1, 3]                                      # w = 3 - z: a plain perspective divide
    assert bench.screen_error(mesh, flat, mvp, 100, 100) < 1e-9
    # Lift the middle control points: the 1 x 1 grid misses the bulge by a known amount.
    bulged = flat.copy()
    bulged[0, 1:3, 1:3, 2] = 0.3
    coarse = tessellate.tessellate(bulged, subdivisions=1)
    # Surface height at the centre: sum of b_i(1/2) b_j(1/2) z_ij = (6/8)^2 * 0.3 (inner weights 3/8 each).
    z = 0.3 * (6 / 8) ** 2
    centre = np.array([0.5, 0.5, z])
    # At the patch centre the flat mesh point is (0.5, 0.5, 0); project both by hand.
    project = lambda p: (p[:2] / (3.0 - p[2]) + 1.0) * 50.0     # noqa: E731
    expected = np.linalg.norm(project(centre) - project(np.array([0.5, 0.5, 0.0])))
    measured = bench.screen_error(coarse, bulged, mvp, 100, 100, samples=2)
    assert measured >= expected - 1e-9                          # the centre is one of the samples
    assert measured < 2.0 * expected                            # and nothing is far worse than it


# --- the Renderer's hot-path caches -----------------------------------------------------------------

def _two_colour_scene(eye=(0.0, 0.0, 7.0)) -> Scene:
    return Scene.from_dict({
        "background": [0.0, 0.0, 0.0, 1.0],
        "camera": {"eye": list(eye), "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 40.0, "near": 1.0, "far": 20.0},
        "lights": [{"type": "directional", "direction": [0, 0, -1], "specular": [0, 0, 0]}],
        "materials": {"red": {"diffuse": [0.9, 0.0, 0.0]}, "green": {"diffuse": [0.0, 0.9, 0.0]}},
        "objects": [{"mesh": "sphere", "material": "red", "translate": [-1.2, 0, 0]},
                    {"mesh": "sphere", "material": "green", "translate": [1.2, 0, 0]}],
    })


def _fresh(gl_factory, scene, backend, **kwargs):
    with gl_factory.new_renderer(backend, 80, 60) as r:
        return r.render(scene, **kwargs)


def test_two_draws_sharing_a_program_keep_their_own_uniforms(renderer_for, backend, gl_factory):
    r = renderer_for(80, 60)
    scene = _two_colour_scene()
    first = r.render(scene).color
    r.render(_two_colour_scene(eye=(0.5, 0.3, 7.0)))            # different matrices in between
    again = r.render(scene).color
    np.testing.assert_array_equal(first, again)
    # Left sphere red only, right sphere green only: no uniform leaked between the two draws.
    left, right = first[30, 20, :3].astype(int), first[30, 60, :3].astype(int)
    assert left[0] > 150 and left[1] == 0 and right[1] > 150 and right[0] == 0
    np.testing.assert_array_equal(first, _fresh(gl_factory, scene, backend).color)


def test_a_changed_material_or_camera_is_rendered_afresh(renderer_for, backend, gl_factory):
    r = renderer_for(80, 60)
    scene = _two_colour_scene()
    before = r.render(scene).color
    scene.materials["red"] = Material(diffuse=(0.0, 0.0, 0.9))   # the mutable part of a frozen Scene
    after = r.render(scene).color
    assert after[30, 20, 2] > 150 and after[30, 20, 0] == 0 and before[30, 20, 0] > 150
    np.testing.assert_array_equal(after, _fresh(gl_factory, scene, backend).color)
    moved = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, eye=(0.0, 2.0, 7.0)))
    np.testing.assert_array_equal(r.render(moved).color, _fresh(gl_factory, moved, backend).color)
    flat = r.render(scene, shading="flat").color                # the shading override is part of the key
    np.testing.assert_array_equal(flat, _fresh(gl_factory, scene, backend, shading="flat").color)


def test_a_rewritten_mesh_file_is_loaded_again(renderer_for, tmp_path):
    r = renderer_for(80, 60)
    path = tmp_path / "tri.obj"
    path.write_text("v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n")
    scene = Scene.from_dict({"camera": {"eye": [0, 0, 4], "target": [0, 0, 0], "up": [0, 1, 0]},
                             "lights": [{"type": "directional", "direction": [0, 0, -1]}],
                             "objects": [{"mesh": str(path)}]})
    small = (r.render(scene).color[..., :3] > 0).any(-1).sum()
    path.write_text("v -2 -2 0\nv 2 -2 0\nv 0 2 0\nf 1 2 3\n")
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10 ** 9))   # a new mtime even on coarse clocks
    large = (r.render(scene).color[..., :3] > 0).any(-1).sum()
    assert large > 2 * small > 0


def test_depth_rows_match_colour_rows(renderer_for):
    # Top-first read-back (GL_MESA_pack_invert or a flipped copy) applies to depth as well.
    r = renderer_for(80, 60)
    scene = _two_colour_scene()
    scene = dataclasses.replace(scene, background=(0.0, 0.0, 1.0, 1.0),
                                camera=dataclasses.replace(scene.camera, target=(0.0, -1.0, 0.0)))
    frame = r.render(scene, depth=True)
    covered = frame.color[..., 2] < 255                         # the spheres have no blue at all
    np.testing.assert_array_equal(covered, frame.depth < 1.0)
    top, bottom = covered[:30].sum(), covered[30:].sum()
    assert top > bottom          # looking below the spheres: they sit in the upper half

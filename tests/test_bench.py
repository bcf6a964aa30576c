"""The documentation benchmark (benchmarks/): a smoke run writes every section with measured
numbers and only where it is told; the floor shares no code with the renderer and draws the
same image; prepare_frame(cull=False); the Renderer's hot-path caches never change a frame.

No test here asserts a time: only the presence and consistency of the measured numbers. The
smoke run's checks and the full quick run are marked slow (deselected by default, run by .ci/run).
"""
from __future__ import annotations

import ast
import dataclasses
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks import heap, run
from benchmarks.floor import Floor
from benchmarks.frames import builtin_normalize, image_difference
from benchmarks.harness import ShaderHarness
from benchmarks.recursive import tessellate_recursive
from benchmarks.scenes import floor_spec, icosphere_file, mesh_scene, orbit_eyes, teapot_scene, with_eye
from benchmarks.tessellation import screen_error
from gl_helpers import require_backend
from renderer.bezier import patch_points, teapot_patches
from renderer.scene import Material, Scene
from renderer.tessellate import tessellate

DEPTH = ("color", "depth")   # the outputs of a frame with depth

REPO = Path(__file__).resolve().parent.parent
TEAPOT = teapot_patches()


def _tables(markdown: str) -> dict[str, list[list[str]]]:
    """Every Markdown table under each '## ' heading: rows of cells (header row included)."""
    tables, section = {}, None
    for line in markdown.splitlines():
        if line.startswith("## "):
            section = line[3:].strip()
        elif line.startswith("|") and not line.startswith("|---"):
            tables.setdefault(section, []).append([c.strip() for c in line.strip("|").split("|")])
    return tables


def _body_rows(markdown: str) -> dict[str, list[list[str]]]:
    """Like _tables, without the header rows (a row followed by |---|) of every table."""
    lines, rows, section = markdown.splitlines(), {}, None
    for line, following in zip(lines, lines[1:] + [""]):
        if line.startswith("## "):
            section = line[3:].strip()
        elif line.startswith("|") and not line.startswith("|---") and not following.startswith("|---"):
            rows.setdefault(section, []).append([c.strip() for c in line.strip("|").split("|")])
    return rows


def _number(cell: str) -> float:
    return float(cell.replace("*", "").replace(",", "").split()[0])


def _rounded(cell: str) -> tuple[float, float]:
    """A printed number and half a unit of its last printed digit (how far rounding moved it)."""
    text = cell.replace("*", "").replace(",", "").split()[0]
    decimals = len(text.split(".")[1]) if "." in text else 0
    return float(text), 0.5 * 10.0 ** -decimals


def _table_with(markdown: str, section: str, column: str) -> tuple[list[str], list[list[str]]]:
    """(header, body rows) of the table in `section` whose header has `column`."""
    rows = _tables(markdown)[section]
    start = next(i for i, row in enumerate(rows) if column in row)
    header = rows[start]
    end = next((i for i in range(start + 1, len(rows)) if len(rows[i]) != len(header) or rows[i][0] == header[0]),
               len(rows))
    return header, rows[start + 1:end]


def _git_status() -> str | None:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        return None
    return subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=REPO,
                          capture_output=True, text=True, check=True).stdout


@pytest.fixture(scope="module")
def egl():
    require_backend("egl")                       # the floor and the bare script use EGL


# The smoke run takes about 15 s (fresh processes for several sections): the tests that read it are
# marked slow, so that the default run stays within its budget.
@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, egl):
    directory = tmp_path_factory.mktemp("bench")
    before = _git_status()
    # The allocator setting is process-wide: this test process keeps glibc's defaults (the heap
    # section's child processes and tests/test_heap.py exercise the real call).
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(run, "keep_freed_memory", lambda: True)
        assert run.main(["--smoke", "--output", str(directory / "benchmarks.md"), "--plot", str(directory)]) == 0
    return directory, (directory / "benchmarks.md").read_text(), before, _git_status()


@pytest.mark.slow
def test_a_run_writes_only_where_it_is_told(smoke_run):
    directory, text, before, after = smoke_run
    assert before == after                                       # nothing in the checkout changed
    written = sorted(p.name for p in directory.iterdir())
    try:
        import matplotlib  # noqa: F401
        assert written == ["benchmarks.md", "frames.png", "shading.png", "tessellation.png"]
        assert "![frames](frames.png)" in text
    except ImportError:
        assert written == ["benchmarks.md"]


@pytest.mark.slow
def test_every_section_appears_with_numbers(smoke_run):
    _, text, _, _ = smoke_run
    assert f"`python benchmarks/run.py --smoke --output " in text   # the command that produced it
    tables = _body_rows(text)
    for title, _ in run.SECTIONS:
        assert f"\n## {title}\n" in text, title
        if title in ("Machine", "The floor"):
            continue
        rows = tables[title]
        assert rows, title
        for row in rows:                                          # every table row holds a measured number
            assert any(re.match(r"\**-?\d[\d,]*(\.\d+)?", cell) for cell in row), (title, row)


@pytest.mark.slow
def test_the_machine_is_described_from_what_was_detected(smoke_run):
    from benchmarks.machine import cpu_model
    from renderer.context import create_context

    _, text, _, _ = smoke_run
    with create_context() as gl:
        info = gl.info
    assert f"| GL_RENDERER | {info.renderer} |" in text and f"| GL_VERSION | {info.version} |" in text
    assert f"{cpu_model()}, {os.cpu_count()} logical CPUs" in text
    assert ("a software rasterizer" in text) == info.software
    for stale in ("2-core", "no GPU", "not available to this task", "1.14 -> 1.03", "0.85 ms"):
        assert stale not in text


@pytest.mark.slow
def test_frame_tables_hold_consistent_figures(smoke_run):
    _, text, _, _ = smoke_run
    tables = _tables(text)
    small, views = tables["Small viewports against the floor"][:5], tables["Small viewports against the floor"][5:]
    assert len(small) == 1 + 4                                   # icosphere and teapot, same and new camera
    assert all(row[1] == "64x64" for row in small[1:])
    assert _number(small[1][2]) == 5120
    over = small[0].index("renderer / floor over the processes")   # the smoke run takes two processes
    for row in small[1:]:
        low, high = (float(x) for x in row[over].split(" - "))
        assert 0 < low <= high
    # render_views of the icosphere: views per second are 1000 / ms per view; the ratio is theirs
    assert len(views) == 2 and views[1][1] == "64x64" and _number(views[1][2]) == 5120
    view = dict(zip(views[0], views[1]))
    (ours, d_ours), (floor, d_floor) = _rounded(view["renderer ms / view"]), _rounded(view["floor ms / view"])
    assert abs(_number(view["renderer views / s"]) - 1e3 / ours) <= 1e3 * d_ours / (ours - d_ours) ** 2 + 0.5
    assert abs(_number(view["floor views / s"]) - 1e3 / floor) <= 1e3 * d_floor / (floor - d_floor) ** 2 + 0.5
    ratio, d_ratio = _rounded(view["renderer / floor (views / s)"])
    assert (floor - d_floor) / (ours + d_ours) - d_ratio <= ratio <= (floor + d_floor) / (ours - d_ours) + d_ratio
    assert abs(_number(view["overhead us / view"]) - 1e3 * (ours - floor)) <= 1e3 * (d_ours + d_floor) + 0.5
    assert _number(view["max diff / pixels differing (all views)"]) <= 1
    warm = tables["Warm frames against the floor"]
    warm = warm[:next((i for i, row in enumerate(warm) if row[0] == "size"), len(warm))]   # the read-backs follow
    for title, rows in (("Small viewports against the floor", small), ("Warm frames against the floor", warm)):
        header, body = rows[0], rows[1:]
        col = {name: next(i for i, h in enumerate(header) if h.startswith(name))
               for name in ("renderer ms", "floor ms", "renderer / floor", "overhead us / frame",
                            "max diff / pixels differing")}
        for row in body:
            # The printed figures are rounded: each check allows exactly the rounding of its cells.
            (ours, d_ours), (floor, d_floor) = _rounded(row[col["renderer ms"]]), _rounded(row[col["floor ms"]])
            assert ours > 0 and floor > d_floor
            ratio, d_ratio = _rounded(row[col["renderer / floor"]])
            assert (ours - d_ours) / (floor + d_floor) - d_ratio <= ratio <= (ours + d_ours) / (floor - d_floor) + d_ratio
            overhead = _number(row[col["overhead us / frame"]])
            assert abs(overhead - 1e3 * (ours - floor)) <= 1e3 * (d_ours + d_floor) + 0.5
            assert _number(row[col["max diff / pixels differing"]]) <= 1    # the floor drew the same image
            if "harness ms" in header:                                   # the renderer's shaders, bare: same bytes
                assert _number(row[header.index("max diff (harness)")]) == 0
                harness, d_harness = _rounded(row[header.index("harness ms")])
                loop = _number(row[header.index("renderer - harness us")])
                assert abs(loop - 1e3 * (ours - harness)) <= 1e3 * (d_ours + d_harness) + 0.5
                # The A/A control: the floor's twin draws the same bytes, and its ratio is its time's
                assert _number(row[header.index("max diff (twin)")]) == 0
                twin, d_twin = _rounded(row[header.index("twin ms")])
                aa, d_aa = _rounded(row[header.index("twin / floor")])
                assert (twin - d_twin) / (floor + d_floor) - d_aa <= aa <= (twin + d_twin) / (floor - d_floor) + d_aa
                for column in ("renderer / floor over the sets", "twin / floor over the sets"):   # each set's own
                    low, high = (float(x) for x in row[header.index(column)].split(" - "))
                    assert 0 < low <= high


@pytest.mark.slow
def test_the_read_back_table_compares_the_same_image(smoke_run):
    """The read-back alone: one row per warm size, both reads holding the same image (rows
    reversed), the difference their printed times' (to rounding)."""
    _, text, _, _ = smoke_run
    section = text.split("## Warm frames against the floor")[1].split("\n## ")[0]
    if "The read-back alone: not measured" in section:
        pytest.skip("this driver has no GL_MESA_pack_invert")
    header, body = _table_with(text, "Warm frames against the floor", "floor's read us")
    assert [row[0] for row in body] == ["96x72"]
    for row in body:
        cell = dict(zip(header, row))
        assert cell["same image"] == "yes"
        bottom, top = _number(cell["floor's read us"]), _number(cell["top first, new array us"])
        assert bottom > 0 and top > 0
        assert abs(_number(cell["difference us"]) - (top - bottom)) <= 1
        assert int(cell["rounds"]) >= 1


@pytest.mark.slow
@pytest.mark.parametrize("edited,most", [("with normalize() ms", 1), ("products per fragment ms", 0)])
def test_the_shader_edit_tables_time_both_shaders(smoke_run, edited, most):
    """The unit vectors and the colour products alone: one row per warm size, both shaders timed,
    the difference their printed times' (to rounding); normalize() may round a level apart, the
    products formed per fragment give the same pixels."""
    _, text, _, _ = smoke_run
    header, body = _table_with(text, "Warm frames against the floor", edited)
    assert [row[0] for row in body] == ["96x72"]
    for row in body:
        cell = dict(zip(header, row))
        (as_is, d_as_is), (other, d_other) = (_rounded(cell[c]) for c in ("as it is ms", edited))
        assert as_is > 0 and other > 0
        assert abs(_number(cell["difference us"]) - 1e3 * (as_is - other)) <= 1e3 * (d_as_is + d_other) + 0.5
        largest, pixels = (int(x) for x in cell["max diff / pixels differing"].split(" / "))
        assert 0 <= largest <= most and 0 <= pixels <= 96 * 72 and (largest == 0) == (pixels == 0)
        assert int(cell["rounds"]) >= 1


@pytest.mark.slow
def test_new_camera_costs_add_up(smoke_run):
    """Each scene's prepare + uploads figure is the sum of its two parts as printed, and the
    backend's whole extra for a new camera is printed beside it."""
    _, text, _, _ = smoke_run
    found = re.findall(r"timed alone: (-?\d+) us \((-?\d+) to (-?\d+) us over the processes\), and its uploads: "
                       r"(-?\d+) us, together \*\*(-?\d+) us\*\* "
                       r"\(the backend's whole extra over a repeat of the frame: (-?\d+) us\)", text)
    assert len(found) == 2                                       # icosphere and teapot
    for prepare, low, high, uploads, together, _ in found:
        assert int(prepare) > 0 and abs(int(prepare) + int(uploads) - int(together)) <= 1
        assert int(low) <= int(prepare) <= int(high)             # the median of the processes' figures


@pytest.mark.slow
def test_tessellation_table_errors_fall_with_n(smoke_run):
    _, text, _, _ = smoke_run
    rows = _tables(text)["Tessellation"]
    header = rows[0]
    uniform = [r for r in rows[1:] if r[0] == "uniform"]
    errors = [_number(r[header.index("measured error")]) for r in uniform]
    triangles = [_number(r[header.index("triangles")]) for r in uniform]
    assert len(uniform) >= 2 and errors == sorted(errors, reverse=True) and triangles == sorted(triangles)
    for row in rows[1:]:
        if row[0] == "tolerance":     # the measured error honours the requested tolerance
            assert _number(row[header.index("measured error")]) <= _number(row[header.index("requested tolerance")])


@pytest.mark.slow
def test_cold_start_and_matrices_tables(smoke_run):
    _, text, _, _ = smoke_run
    cold = {r[0]: r[1] for r in _tables(text)["Cold start"] if len(r) == 2}
    ours_rows = [label for label in cold if label.endswith("render -o out.png` (default scene, 640x480)")]
    assert len(ours_rows) == 1 and ours_rows[0] in ("`renderer render -o out.png` (default scene, 640x480)",
                                                    "`python -m renderer render -o out.png` (default scene, 640x480)")
    ours = _number(cold[ours_rows[0]])
    bare = _number(cold["`python scripts/bare_cold_start.py out.png` (640x480)"])
    assert _number(cold["ratio"]) == pytest.approx(ours / bare, abs=0.01)
    again = _number(cold["the bare script again, as a third command (the A/A control)"])
    assert _number(cold["its ratio to the bare script"]) == pytest.approx(again / bare, abs=0.01)
    assert "none of `trimesh`" in text                            # a render imports no mesh-file or compare code
    matrices = _tables(text)["Matrices: float64 vs float32"][1:]
    assert max(_number(r[2]) for r in matrices) < 0.01            # float64-built matrices: sub-pixel everywhere


@pytest.mark.slow
def test_the_heap_section_compares_both_settings_in_fresh_processes(smoke_run):
    """Each program (the floor, the renderer holding or dropping its frames) and size once with
    glibc's defaults and once with freed memory kept; kept leaves next to no page fault per frame,
    and the pixels are the same either way."""
    _, text, _, _ = smoke_run
    assert run.KEPT_NOTE in text
    rows = _body_rows(text)["The heap"]
    seen = {(row[0], row[1], row[2]): row for row in rows}
    assert {(k, s) for k, _, s in seen} == {(k, s) for k in heap.KINDS for s in ("default", "kept")}
    for (kind, size, setting), row in seen.items():
        assert float(row[3]) > 0, row
        if setting == "kept":
            assert float(row[4].replace(",", "")) < 20, row      # none but the odd Python object
    assert "The last frame's pixels were\nbyte-identical in every run" in text


def test_a_missing_output_directory_is_one_line_and_exit_2(tmp_path, capsys):
    assert run.main(["--smoke", "--output", str(tmp_path / "missing" / "b.md")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--output: directory does not exist" in err
    assert not (tmp_path / "missing").exists()


@pytest.mark.slow
def test_quick_run_as_a_script_leaves_the_checkout_clean(tmp_path, egl):
    before = _git_status()
    output = tmp_path / "benchmarks.md"
    subprocess.run([sys.executable, str(REPO / "benchmarks" / "run.py"), "--quick", "--output", str(output)],
                   cwd=REPO, check=True, stdout=subprocess.DEVNULL)
    assert _git_status() == before
    text = output.read_text()
    assert "**Quick run" in text
    for title, _ in run.SECTIONS:
        assert f"## {title}" in text


# --- the floor --------------------------------------------------------------------------------------

def _imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            names.add("." if node.level else node.module.split(".")[0])
    return names


@pytest.mark.parametrize("path", ["benchmarks/floor.py", "scripts/bare_cold_start.py"])
def test_the_floors_contain_no_project_code(path):
    assert _imported_modules(REPO / path) <= {"__future__", "math", "dataclasses", "sys", "moderngl", "numpy",
                                              "PIL"}


@pytest.mark.parametrize("samples", [1, 4])
def test_the_floor_draws_the_renderers_image(egl, tmp_path, samples):
    from renderer.pipeline import Renderer
    from renderer.prepare import prepare_frame

    path, _ = icosphere_file(tmp_path, 3)
    width, height = 64, 48
    for scene in (teapot_scene(), mesh_scene(path)):
        with Renderer(width, height, backend="egl", samples=samples) as r:
            prepared = prepare_frame(scene, width, height, cache=r.mesh_cache)
            floor = Floor(floor_spec(scene, prepared), width, height, samples)
            try:
                eyes = orbit_eyes(scene, 40, 1.0)
                for eye in (None, eyes[-1]):
                    ours = r.render(scene if eye is None else with_eye(scene, eye)).color
                    theirs = floor.frame(eye)
                    background = np.all(ours == ours[0, 0], axis=-1)
                    assert background.any() and not background.all()
                    # The same coverage, the same colours up to one level on a few pixels (the floor
                    # normalizes with GLSL's normalize, the renderer with an overflow-safe one).
                    np.testing.assert_array_equal(background, np.all(theirs[::-1] == ours[0, 0], axis=-1))
                    largest, differing = image_difference(ours, theirs)
                    assert largest <= 1 and differing <= 0.01 * width * height
            finally:
                floor.close()


def test_the_floor_refuses_scenes_it_cannot_draw():
    from renderer.prepare import prepare_frame

    scene = teapot_scene()
    two_lights = dataclasses.replace(scene, lights=scene.lights * 2)
    with pytest.raises(ValueError, match="one light"):
        floor_spec(two_lights, prepare_frame(two_lights, 8, 8))
    blinn = dataclasses.replace(scene, lighting="blinn")
    assert floor_spec(blinn, prepare_frame(blinn, 8, 8)).blinn


def test_builtin_normalize_puts_normalize_in_the_three_places(egl, tmp_path):
    """The unit-vector measurement's shader: the renderer's own with GLSL's normalize() for its
    normal, view and light vector, drawing the same coverage up to one level; a shader without
    one of those texts is an error, not an unchanged measurement."""
    from renderer.prepare import prepare_frame
    from renderer.shaders import expand

    path, _ = icosphere_file(tmp_path, 3)
    prepared = prepare_frame(mesh_scene(path), 64, 48)
    source = expand("mesh.frag", prepared.defines(prepared.draws[0]))[0]
    edited = builtin_normalize(source)
    assert edited.count("normalize(") == source.count("normalize(") + 3
    exact = ShaderHarness(prepared, "egl")
    builtin = ShaderHarness(prepared, "egl", edit_fragment=builtin_normalize)
    try:
        ours, theirs = exact.frame(), builtin.frame()
        background = np.all(ours == ours[0, 0], axis=-1)
        assert background.any() and not background.all()
        np.testing.assert_array_equal(background, np.all(theirs == ours[0, 0], axis=-1))
        assert image_difference(ours[::-1], theirs)[0] <= 1
    finally:
        exact.close(), builtin.close()
    with pytest.raises(ValueError, match="has no 'len > MIN_LENGTH"):
        builtin_normalize(source.replace("v / len", "v * (1.0 / len)"))


# --- culling as an option ---------------------------------------------------------------------------

def test_cull_false_draws_everything_and_the_same_image(renderer_for):
    from renderer.prepare import prepare_frame

    r = renderer_for(80, 60)
    scene = Scene.from_dict({
        "camera": {"eye": [0, 0, 6], "target": [0, 0, 0], "up": [0, 1, 0]},
        "lights": [{"type": "directional", "direction": [0, 0, -1]}],
        "objects": [{"mesh": "sphere"}, {"mesh": "sphere", "translate": [40, 0, 0]},
                    {"bezier": "teapot", "subdivisions": 4, "scale": [0.3, 0.3, 0.3], "translate": [3.0, -0.5, 0]}],
    })
    culled = prepare_frame(scene, 80, 60)
    unculled = prepare_frame(scene, 80, 60, cull=False)
    assert len(culled.draws) == 2 and len(unculled.draws) == 3
    teapot = lambda p: p.draws[-1].mesh.triangle_count            # noqa: E731
    whole = tessellate(TEAPOT, subdivisions=4)
    assert teapot(unculled) == whole.triangle_count > teapot(culled)
    np.testing.assert_array_equal(r.render_prepared(culled).color, r.render_prepared(unculled).color)


# --- tessellation helpers ---------------------------------------------------------------------------

def test_screen_error_is_zero_for_a_flat_patch_and_matches_a_hand_projection():
    # A bilinear (flat) patch is reproduced exactly by any grid: no screen error at all.
    corners = np.array([[[0, 0, 0], [1, 0, 0]], [[0, 1, 0], [1, 1, 0]]], float)
    t = np.linspace(0, 1, 4)
    flat = np.array([[corners[0, 0] * (1 - a) * (1 - b) + corners[1, 0] * a * (1 - b)
                      + corners[0, 1] * (1 - a) * b + corners[1, 1] * a * b for b in t] for a in t])[None]
    mesh = tessellate(flat, subdivisions=2)
    mvp = np.eye(4)
    mvp[3] = [0, 0, -1, 3]                                      # w = 3 - z: a plain perspective divide
    assert screen_error(mesh, flat, mvp, 100, 100) < 1e-9
    # Lift the middle control points: the 1 x 1 grid misses the bulge by a known amount.
    bulged = flat.copy()
    bulged[0, 1:3, 1:3, 2] = 0.3
    coarse = tessellate(bulged, subdivisions=1)
    # Surface height at the centre: sum of b_i(1/2) b_j(1/2) z_ij = (6/8)^2 * 0.3 (inner weights 3/8 each).
    z = 0.3 * (6 / 8) ** 2
    centre = np.array([0.5, 0.5, z])
    # At the patch centre the flat mesh point is (0.5, 0.5, 0); project both by hand.
    project = lambda p: (p[:2] / (3.0 - p[2]) + 1.0) * 50.0     # noqa: E731
    expected = np.linalg.norm(project(centre) - project(np.array([0.5, 0.5, 0.0])))
    measured = screen_error(coarse, bulged, mvp, 100, 100, samples=2)
    assert measured >= expected - 1e-9                          # the centre is one of the samples
    assert measured < 2.0 * expected                            # and nothing is far worse than it


def test_recursive_de_casteljau_gives_the_same_grid():
    depth = 3
    tris, corners = tessellate_recursive(TEAPOT, depth)
    side = 2**depth
    assert tris.shape == (32 * 2 * side * side, 3, 3)
    s = np.linspace(0, 1, side + 1)
    np.testing.assert_allclose(corners, patch_points(TEAPOT, s, s).p, atol=1e-12)
    # The uniform mesh's triangles, written with the recursion's corner points, are among
    # the recursive triangles (identical floats: neighbouring leaves share their corners).
    per_patch = 2 * side * side
    rec = {(t // per_patch, tri.tobytes()) for t, tri in enumerate(tris)}
    m = tessellate(TEAPOT, subdivisions=side)
    g = m.triangle_grid
    p = m.triangle_patch.astype(np.int64)
    local = g - m.grid_offset[p][:, None]
    mine = corners[p[:, None], local // (side + 1), local % (side + 1)]
    assert all((int(pp), tri.tobytes()) in rec for pp, tri in zip(p, mine))
    assert len(rec) - m.triangle_count == 8 * side  # the pole triangles the mesh drops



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
    frame = r.render(scene, outputs=DEPTH)
    covered = frame.color[..., 2] < 255                         # the spheres have no blue at all
    np.testing.assert_array_equal(covered, frame.depth < 1.0)
    top, bottom = covered[:30].sum(), covered[30:].sum()
    assert top > bottom          # looking below the spheres: they sit in the upper half

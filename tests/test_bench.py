"""The documentation benchmark (benchmarks/), run as the command it is: a smoke run writes every
section with measured numbers and only where it is told, its frame tables are consistent (ratios,
overheads and GL calls as printed; the floor drew the same image), and the floors contain no
project code. No test here asserts a time, and none imports benchmark code. The smoke run's
checks are marked slow (deselected by default, run by .ci/run).
"""
from __future__ import annotations

import ast
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gl_helpers import require_backend
from renderer.bezier import teapot_patches
from renderer.scene import Scene
from renderer.tessellate import tessellate

REPO = Path(__file__).resolve().parent.parent
TEAPOT = teapot_patches()
# The sections of benchmarks/run.py, in order.
SECTIONS = ("Machine", "The floor", "Small viewports against the floor", "Warm frames against the floor",
            "Cold start", "First image of a mesh file", "Tessellation", "Shading: Gouraud vs Phong",
            "Skip what a scene doesn't need", "Shadows: run time against error",
            "Materials: PBR vs Phong")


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


def _git_status() -> str | None:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        return None
    return subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=REPO,
                          capture_output=True, text=True, check=True).stdout


@pytest.fixture(scope="module")
def egl():
    require_backend("egl")                       # the floor and the bare script use EGL


def run_benchmark(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "benchmarks" / "run.py"), *argv], cwd=REPO,
                          capture_output=True, text=True)


# The smoke run takes about 15 s (fresh processes for several sections): the tests that read it are
# marked slow, so that the default run stays within its budget.
@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, egl):
    directory = tmp_path_factory.mktemp("bench")
    before = _git_status()
    result = run_benchmark("--smoke", "--output", str(directory / "benchmarks.md"), "--plot", str(directory))
    assert result.returncode == 0, result.stderr
    return directory, (directory / "benchmarks.md").read_text(), before, _git_status()


@pytest.mark.slow
def test_a_run_writes_only_where_it_is_told(smoke_run):
    directory, text, before, after = smoke_run
    assert before == after                                       # nothing in the checkout changed
    written = sorted(p.name for p in directory.iterdir())
    try:
        import matplotlib  # noqa: F401
        assert written == ["benchmarks.md", "frames.png", "shading.png", "shadows.png", "tessellation.png"]
        assert "![frames](frames.png)" in text
    except ImportError:
        assert written == ["benchmarks.md"]


@pytest.mark.slow
def test_every_section_appears_with_numbers(smoke_run):
    _, text, _, _ = smoke_run
    assert "`python benchmarks/run.py --smoke --output " in text   # the command that produced it
    assert re.findall(r"^## (.+)$", text, re.M)[:len(SECTIONS)] == list(SECTIONS)
    tables = _body_rows(text)
    for title in SECTIONS[2:]:
        rows = tables[title]
        assert rows, title
        for row in rows:                                          # every table row holds a measured number
            assert any(re.match(r"\**-?\d[\d,]*(\.\d+)?", cell) for cell in row), (title, row)


@pytest.mark.slow
def test_the_machine_is_described_from_what_was_detected(smoke_run):
    from renderer.context import create_context

    _, text, _, _ = smoke_run
    with create_context() as gl:
        info = gl.info
    assert f"| GL_RENDERER | {info.renderer} |" in text and f"| GL_VERSION | {info.version} |" in text
    assert f"| logical CPUs (usable) | {os.cpu_count()} (" in text and "| GL context | egl |" in text
    assert ("| rasterizer | software: " in text) == info.software
    for stale in ("2-core", "no GPU", "not available to this task", "1.14 -> 1.03", "0.85 ms"):
        assert stale not in text


@pytest.mark.slow
def test_frame_tables_hold_consistent_figures(smoke_run):
    """Overheads are the printed times' difference (to their rounding), a ratio (the median of its
    groups': sets, processes) lies in their printed range and, for a row of one group, is the times'
    ratio; GL calls are counts, the floor drew the same image (a level apart on a few pixels), and
    render_views' figures agree."""
    _, text, _, _ = smoke_run
    tables = _tables(text)
    small, warm = tables["Small viewports against the floor"], tables["Warm frames against the floor"]
    assert [row[0] for row in small[1:]] == [
        "icosphere, 5,120 triangles: same Scene every frame", "icosphere, 5,120 triangles: new camera every frame",
        "default teapot: same Scene every frame", "default teapot: new camera every frame",
        "icosphere, 5,120 triangles: render_views, per view"]
    assert all(row[1] == "64x64" for row in small[1:]) and {row[2] for row in warm[1:]} == {"1", "4"}
    for rows in (small, warm):
        header, body = rows[0], rows[1:]
        cell = lambda row, name: row[next(i for i, h in enumerate(header) if h.startswith(name))]   # noqa: E731
        for row in body:
            (ours, d_ours), (floor, d_floor) = _rounded(cell(row, "renderer ms")), _rounded(cell(row, "floor ms"))
            assert ours > 0 and floor > d_floor
            ratio, d_ratio = _rounded(cell(row, "renderer / floor"))
            low, high = (float(x) for x in cell(row, "renderer / floor over").split(" - "))
            assert 0 < low <= high and low - d_ratio <= ratio <= high + d_ratio
            if low == high:                      # one group (or groups of one ratio): the times' ratio
                assert ((ours - d_ours) / (floor + d_floor) - d_ratio <= ratio
                        <= (ours + d_ours) / (floor - d_floor) + d_ratio)
            assert abs(_number(cell(row, "overhead us")) - 1e3 * (ours - floor)) <= 1e3 * (d_ours + d_floor) + 0.5
            assert int(cell(row, "renderer GL calls")) > 0 and int(cell(row, "floor GL calls")) > 0
            assert _number(cell(row, "max diff / pixels differing")) <= 1
    views = re.search(r"\*\*(\d+) views / s against the floor's\s+(\d+), (\d+\.\d+) times its throughput\*\*", text)
    ours, floor, speed = int(views[1]), int(views[2]), float(views[3])
    assert abs(speed - ours / floor) <= 0.005 + ours / floor * 1e-2     # throughputs' ratio, to rounding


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
def test_cold_start_table(smoke_run):
    _, text, _, _ = smoke_run
    cold = {r[0]: r[1] for r in _tables(text)["Cold start"] if len(r) == 2}
    ours_rows = [label for label in cold if label.endswith("render -o out.png` (default scene, 640x480)")]
    assert len(ours_rows) == 1 and ours_rows[0] in ("`renderer render -o out.png` (default scene, 640x480)",
                                                    "`python -m renderer render -o out.png` (default scene, 640x480)")
    ours = _number(cold[ours_rows[0]])
    bare = _number(cold["`python scripts/bare_cold_start.py out.png` (640x480)"])
    assert _number(cold["ratio"]) == pytest.approx(ours / bare, abs=0.01)


def test_a_missing_output_directory_is_one_line_and_exit_2(tmp_path):
    result = run_benchmark("--smoke", "--output", str(tmp_path / "missing" / "b.md"))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "--output: directory does not exist" in result.stderr
    assert not (tmp_path / "missing").exists()


def test_benchmarks_import_no_cycle():
    """Each module of benchmarks/ imports only modules before it in one order (no cycle)."""
    graph = {}
    for path in (REPO / "benchmarks").glob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("benchmarks"):
                names |= {node.module.split(".")[1]} if "." in node.module else {a.name for a in node.names}
        graph[path.stem] = names - {path.stem}
    done: set = set()
    while len(done) < len(graph):
        ready = {m for m in graph if m not in done and graph[m] <= done}
        assert ready, f"an import cycle among {sorted(set(graph) - done)}"
        done |= ready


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


@pytest.mark.slow
def test_one_section_runs_alone_and_the_shadow_table_is_consistent(tmp_path, egl):
    """--section runs the machine and the section named; the shadow table's ratios are its own
    times' (to rounding), and each light has its row without shadows."""
    result = run_benchmark("--smoke", "--section", "Shadows: run time against error", "--output",
                           str(tmp_path / "b.md"), "--plot", str(tmp_path))
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "b.md").read_text()
    plots = importlib.util.find_spec("matplotlib") is not None          # the bench extra's
    assert re.findall(r"^## (.+)$", text, re.M) == ["Machine", "Shadows: run time against error"] + ["Plots"] * plots
    assert (tmp_path / "shadows.png").exists() == plots
    rows = _body_rows(text)["Shadows: run time against error"]
    sweep = [row for row in rows if len(row) == 10 and row[1] in ("hard", "pcf")]
    assert {row[0] for row in sweep} == {"directional", "spot", "point"}
    for row in sweep:
        (off, e_off), (kept, e_kept), (ratio, e_ratio) = (_rounded(row[k]) for k in (3, 4, 5))
        assert abs(kept / off - ratio) <= e_ratio + (e_kept + kept * e_off / off) / off + 1e-9, row
        assert 0.0 <= _number(row[8]) <= 100.0
    assert sum(row[1] == "none" for row in rows) == 3

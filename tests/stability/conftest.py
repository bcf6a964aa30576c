"""The stress suite's bookkeeping: every case states its expectation and records its outcome.

`stability_case(name, expectation)` registers a case; the test may add what it observed
(`case.observed = "..."`). After the run the table of cases is printed in the terminal
summary and, only when RENDERER_WRITE_STABILITY_DOC=1 (never in CI), written together with
the figures the tests record (`stability_figure(key, text)`) to docs/stability.md.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from gl_helpers import require_backend

DEPTH = ("color", "depth")   # the outputs of a frame with depth

DOC_PATH = Path(__file__).resolve().parents[2] / "docs" / "stability.md"
WRITE_ENV = "RENDERER_WRITE_STABILITY_DOC"
# One process (-n 0): the figures and cases are collected in this process's STORE.
SUITE_COMMAND = "RENDERER_WRITE_STABILITY_DOC=1 python -m pytest tests/stability -q -n 0"
WIDTH, HEIGHT = 64, 48            # the default canvas of the suite (small: 2 shared cores)

# Figures (Markdown) the docs need; the doc is only written when every one was recorded.
REQUIRED_FIGURES = ("depth_table", "displacement")


@dataclass
class Case:
    name: str
    expectation: str
    nodeid: str
    observed: str = ""
    outcome: str = "not run"


@dataclass
class _Store:
    cases: list[Case] = field(default_factory=list)
    figures: dict[str, str] = field(default_factory=dict)
    renderer_name: str = ""


STORE = _Store()


@pytest.fixture
def stability_case(request):
    """stability_case(name, expectation) -> Case; set .observed to say what was measured."""
    made = []

    def make(name: str, expectation: str) -> Case:
        case = Case(name=name, expectation=expectation, nodeid=request.node.nodeid)
        STORE.cases.append(case)
        made.append(case)
        return case

    request.node.stability_cases = made
    return make


@pytest.fixture
def stability_figure():
    """stability_figure(key, markdown) records a figure for docs/stability.md."""
    def record(key: str, markdown: str) -> None:
        STORE.figures[key] = markdown
    return record


@pytest.fixture(params=[os.environ.get("RENDERER_GL_BACKEND") or "egl"])
def backend(request):
    """One backend for the stress suite (the core tests run both): keeps it within a minute."""
    require_backend(request.param)
    return request.param


class Stress:
    """GPU and reference renders of one scene with the suite's always-on checks."""

    def __init__(self, renderer):
        self.renderer = renderer
        self.width, self.height = renderer.width, renderer.height

    def gpu(self, scene):
        """The GPU frame with depth; fails unless depth is finite and within [0, 1]."""
        frame = self.renderer.render(scene, outputs=DEPTH)
        STORE.renderer_name = frame.gl_renderer
        assert_depth_valid(frame.depth)
        return frame

    def reference(self, scene):
        import renderer
        frame = renderer.render(scene, self.width, self.height, backend="reference", outputs=DEPTH)
        assert_depth_valid(frame.depth)
        return frame

    def against_reference(self, scene, **tolerances):
        """(gpu frame, reference frame, Report) with the usual tolerance and the edge mask."""
        from renderer.compare import compare
        gpu = self.gpu(scene)
        ref = self.reference(scene)
        report = compare(gpu.color, ref.color, exclude=ref.edge_mask, **tolerances)
        return gpu, ref, report


def assert_depth_valid(depth: np.ndarray) -> None:
    assert depth is not None
    bad = ~np.isfinite(depth)
    assert not bad.any(), f"{int(bad.sum())} non-finite depth values"
    assert depth.min() >= 0.0 and depth.max() <= 1.0, f"depth outside [0, 1]: {depth.min()}..{depth.max()}"


@pytest.fixture
def stress(renderer_for):
    """A Stress helper on a WIDTH x HEIGHT renderer of this suite's backend."""
    return Stress(renderer_for(WIDTH, HEIGHT))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    cases = getattr(item, "stability_cases", ())
    if not cases:
        return
    if report.when == "call" or (report.when == "setup" and not report.passed):
        if hasattr(report, "wasxfail"):
            result = "xfail (known bug)" if report.skipped else "XPASS"
        elif report.passed:
            result = "pass"
        elif report.skipped:
            result = "skipped"
        else:
            result = "FAIL"
        for case in cases:
            case.outcome = result


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def case_table(cases) -> str:
    lines = ["| # | case | expected | observed | outcome |", "|---:|---|---|---|---|"]
    for i, case in enumerate(cases, 1):
        lines.append(f"| {i} | {_cell(case.name)} | {_cell(case.expectation)} | "
                     f"{_cell(case.observed)} | {case.outcome} |")
    return "\n".join(lines)


def _write_doc(cases) -> None:
    counts = {}
    for case in cases:
        counts[case.outcome] = counts.get(case.outcome, 0) + 1
    summary = ", ".join(f"{n} {k}" for k, n in sorted(counts.items()))
    text = DOC_TEMPLATE.format(
        command=SUITE_COMMAND, renderer=STORE.renderer_name or "unknown",
        python=sys.version.split()[0], numpy=np.__version__,
        depth_table=STORE.figures["depth_table"], displacement=STORE.figures["displacement"],
        cases=case_table(cases), summary=summary, n=len(cases))
    DOC_PATH.write_text(text, encoding="utf-8")


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    cases = list(STORE.cases)
    if not cases:
        if os.environ.get(WRITE_ENV) == "1" and getattr(config.option, "numprocesses", None):
            terminalreporter.write_line(f"{WRITE_ENV}=1 but docs/stability.md NOT written: the cases ran in "
                                        f"worker processes; run the suite in one (-n 0)")
        return
    tr = terminalreporter
    tr.section("stability cases")
    width = max(len(c.name) for c in cases)
    for i, case in enumerate(cases, 1):
        tr.write_line(f"{i:3d} {case.outcome:<18} {case.name:<{width}}  expected: {case.expectation}")
        if case.observed:
            tr.write_line(f"{'':22}{'':<{width}}  observed: {case.observed}")
    for key in REQUIRED_FIGURES:
        if key in STORE.figures:
            tr.section(f"stability figure: {key}")
            for line in STORE.figures[key].splitlines():
                tr.write_line(line)
    if os.environ.get(WRITE_ENV) == "1":
        missing = [k for k in REQUIRED_FIGURES if k not in STORE.figures]
        not_run = [c.name for c in cases if c.outcome == "not run"]
        if missing or not_run:
            tr.write_line(f"{WRITE_ENV}=1 but docs/stability.md NOT written: missing figures "
                          f"{missing}, cases not run {not_run[:5]} (run the whole suite)")
        else:
            _write_doc(cases)
            tr.write_line(f"wrote {DOC_PATH}")


DOC_TEMPLATE = """\
# Numerical stability

What the renderer does at the edges of every parameter, measured by the stress suite in
`tests/stability/`. This file is generated: the tables below are written by, in a checkout,

<!-- snippet: checkout -->
```sh
{command}
```

(the variable is never set in CI, so CI never rewrites this file). Made with GL_RENDERER
`{renderer}`, Python {python}, NumPy {numpy}.

## How the renderer stays finite

- **Projection.** `perspective`/`frustum` accept `far = inf` (the closed-form limit matrix:
  row 2 = [0, 0, -1, -2n]; the finite formula would give inf/inf = NaN) and `reverse_z = true`
  (depth d = n/z for an infinite far plane, glClipControl(LOWER_LEFT, ZERO_TO_ONE), a 32-bit
  float depth buffer cleared to 0, test GREATER). Invalid values (near <= 0, far <= near,
  fovy outside (0, 180), aspect <= 0, up parallel to the view direction, non-finite numbers,
  `far = inf` with ortho) are `SceneError`s naming the field.
- **Large coordinates.** `prepare_frame` builds V @ M in float64, so the eye position is
  subtracted before anything is cast to float32: the vertex shader only ever sees
  object-space vertices and a camera-relative model-view.
- **Lighting.** The GLSL and its NumPy twin share the guards `safe_normalize` (zero vector
  in, zero vector out) and `safe_pow` (x <= 0: 1 if e = 0 else 0); attenuation must satisfy
  a > 0, b, c >= 0 (validated), so 1 / (a + b d + c d^2) never divides by zero, d = 0
  (a light on the surface) included; colours are clamped to [0, 1] after the sum.

## Depth precision: two planes a small distance apart

Two camera-facing squares at eye distances d and d + gap (near = 0.01), each covering the
whole 32 x 32 view, the farther drawn first so the nearer one must win a strict depth test.
Each cell is the smallest relative gap (gap / d, ladder 10^0, 10^-0.5, ..., 10^-8) from which on
the nearer plane wins on every pixel at all five distances d * (1, 8/7, 9/7, 10/7, 11/7);
"not separated" means it loses even at gap = d. Rendered by `depth_separation_table` (tests/stability/precision.py)
on the GPU path (not a model):

{depth_table}

Standard depth is d_w = f (z - n) / ((f - n) z) ~ 1 - n/z, stored in 24-bit UNORM: the
resolvable gap grows like z^2 / (n 2^24), i.e. the relative gap grows linearly with the
distance, and beyond z ~ n 2^24 (1.7e5 here) 1 - n/z rounds to 1 and both planes fail the
LESS test against the cleared 1.0. Reverse-Z stores n/z in float32, whose relative spacing is
the same at every magnitude: the relative gap stays at the float32 rounding of the model-view
translation (~1e-7) over the whole range.

## Large coordinates: naive float32 against camera-relative

A unit sphere (32 segments) and the camera both moved by an offset (the camera 5 units in
front, fovy 45, 1024 x 1024 image); the largest vertex displacement on screen against the
exact float64 position of the same float32 object vertices (`vertex_displacement` in tests/stability/precision.py):

{displacement}

"naive": world-space vertices stored as float32 and V, P uploaded as float32 (what a plain
renderer does; building the MVP in float64 does not help while the vertices stay large).
"ours": the float64 V @ M (camera-relative) cast once to float32. The suite also renders the
sphere at offsets 1e6 and 1e7 and checks the image equals the one at the origin.

## What the suite found, and the limits that remain

Fixed while writing the suite (each has a case below that fails without the fix):

- A point light more than ~1.8e19 from a surface rendered black on the GPU: `dot(v, v)`
  overflows float32, so `normalize` gave 0 and the attenuation inf * 0 = NaN. `safe_length`
  (scaled by the largest component) now gives |v| without overflow, in GLSL and the twin.
- A light exactly on a vertex: the float32 eye-space positions of light and vertex differ by
  ~1e-7 (the reference's by ~1e-16), so the "light at the surface point" guard never fired on
  the GPU and Gouraud spread a random l over the vertex's triangles (155/255 off). The guard
  is now relative: l = 0 where |L - p| <= 1e-6 max(|L|, |p|) (`POSITION_REL_EPS`).
- Finite float64 scenes whose matrices or lights do not fit float32 (fovy or aspect 1e-40,
  scale 1e-40, a light at 1e39) failed in the uniform upload with a bare ValueError (or would
  upload inf); `prepare_frame` now raises a SceneError naming `camera`, `objects[i]` or
  `lights[i]`.

Fixed after the suite found it: `tessellate.grid_for_tolerance` raised for a ruled, twisted
patch (p_vv = 0, p_uv != 0): its balanced closed form asked for ~1e5 segments. It now tries
every n_u and takes the cancellation-free largest h_v, keeping the grid with the fewest cells.

Known and left as they are (the cases marked "documented limit"):

- Standard depth loses objects beyond ~n 2^24 (1 - n/z rounds to 1 in D24): use reverse-Z.
  The NumPy reference stores depth in the GPU's formats (llvmpipe's D24 rounding of the
  float32 depth, float32 for reverse-Z), so it loses them too, and it resolves
  near-coplanar surfaces (D24 ties, first drawn wins) as the GPU does.
- Vertices stored at large coordinates in a mesh file keep their float32 rounding (1/16 at
  1e6); camera-relative rendering only helps positions that come through the model matrix.
- A light lying in the plane of a surface with ks > 0: the specular gate l.n > 0 is decided
  by rounding there, so GPU and reference may disagree on such pixels (the cases use ks = 0).
- safe_normalize treats |v| <= 1e-12 as zero, so a whole scene scaled below ~1e-12 world
  units loses its lighting (1e-6 is tested and exact).

## Cases

{n} cases: {summary}. "expected" is what the case must show: an image equal to the NumPy
reference (within 2/255 per channel off the reference's silhouette mask, no coverage
difference off edges), a closed form, or a named error.

{cases}
"""

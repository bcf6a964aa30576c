"""Tests for the pytest plugin renderer.testing: inner pytest runs (pytester) that use the
image_baseline and image_reference fixtures with synthetic images and small scenes: baselines per
environment, the update modes, bad baseline files, the report page and summary.json, pytest-xdist,
and loading the plugin through `-p`, the entry point, or both. The report page in a real browser
is the slow test at the end."""
from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import textwrap
import zlib
from pathlib import Path

import numpy as np
import pytest

from renderer.files import load_png, save_png
from renderer.testing import PNG_ENVIRONMENT_KEY, environment, environment_of, read_baseline

pytest_plugins = ["pytester"]

ROOT = Path(__file__).resolve().parents[1]

# The image the inner tests render: a 16 x 24 canvas with a 6 x 10 rectangle.
IMAGE_SOURCE = """
import numpy as np

def make_image(delta=0, channel=0):
    image = np.zeros((16, 24, 4), np.uint8)
    image[..., 3] = 255
    image[5:11, 7:17] = (200, 100, 50, 255)
    image[8, 12, channel] += delta
    return image
"""


def make_image(delta=0, channel=0) -> np.ndarray:
    namespace: dict = {}
    exec(IMAGE_SOURCE, namespace)
    return namespace["make_image"](delta, channel)


@pytest.fixture
def inner(pytester):
    """pytester with the shared image helper importable as `images` by inner tests."""
    pytester.makepyfile(images=IMAGE_SOURCE)
    pytester.syspathinsert()
    return pytester


def run(pytester, *args):
    return pytester.runpytest("-p", "renderer.testing", "-p", "no:cacheprovider", *args)


def write_baseline(pytester, name, image) -> Path:
    path = pytester.path / "baselines" / f"{name}.png"
    path.parent.mkdir(exist_ok=True)
    save_png(image, path)
    return path


def snapshot(folder: Path) -> dict:
    """Every file under `folder` with its bytes (to show that nothing was written there)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_passing_compare_writes_nothing(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_same(image_baseline):
            report = image_baseline(make_image(delta=2))     # within max_abs=2
            assert report.passed and report.max_abs_error[0] == 2
    """)
    before = snapshot(write_baseline(inner, "test_same", make_image()).parent)
    result = run(inner)
    result.assert_outcomes(passed=1)
    assert not (inner.path / "renderer-results").exists()
    assert snapshot(inner.path / "baselines") == before


def test_failing_compare_writes_three_images_and_fails(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_changed(image_baseline):
            image_baseline(make_image(delta=30, channel=1))
    """)
    write_baseline(inner, "test_changed", make_image())
    result = run(inner)
    result.assert_outcomes(failed=1)
    results = inner.path / "renderer-results" / "test_inner.py_test_changed"
    result.stdout.fnmatch_lines([
        "image_baseline: image differs from the generic baseline baselines/test_changed.png",
        "*max abs error*0*30*0*0*<= 2*FAIL",
        "*SSIM*",
        "*result: FAIL",
        f"*actual:   {results / 'actual.png'}",
        f"*expected: {results / 'expected.png'}",
        f"*diff:     {results / 'diff.png'}",
    ])
    assert np.array_equal(load_png(results / "actual.png"), make_image(delta=30, channel=1))
    assert np.array_equal(load_png(results / "expected.png"), make_image())
    diff = load_png(results / "diff.png")
    assert tuple(diff[8, 12]) == (255, 255, 0, 255)        # 30 levels: far over the scale
    assert tuple(diff[0, 0]) == (0, 0, 0, 255)


def test_stale_results_are_removed_when_the_check_passes(inner, monkeypatch):
    inner.makepyfile(test_inner="""
        import os
        from images import make_image

        def test_flaky(image_baseline):
            image_baseline(make_image(delta=int(os.environ["DELTA"])))
    """)
    write_baseline(inner, "test_flaky", make_image())
    results = inner.path / "renderer-results" / "test_inner.py_test_flaky"
    monkeypatch.setenv("DELTA", "40")
    run(inner).assert_outcomes(failed=1)
    assert (results / "diff.png").exists()
    monkeypatch.setenv("DELTA", "0")
    run(inner).assert_outcomes(passed=1)
    assert not results.exists()


def test_missing_baseline_fails_with_instruction_and_writes_no_baseline(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_new(image_baseline):
            image_baseline(make_image())
    """)
    result = run(inner)
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines([
        "image_baseline: no baseline baselines/test_new.png",
        "create it with: pytest --renderer-update-baselines=missing test_inner.py::test_new",
    ])
    assert not (inner.path / "baselines").exists()        # nothing under baselines/ without an update option
    assert (inner.path / "renderer-results" / "test_inner.py_test_new" / "actual.png").exists()


def test_bare_update_flag_rewrites_every_baseline(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_new(image_baseline):
            image_baseline(make_image(delta=7))
    """)
    result = run(inner, "--renderer-update-baselines")
    result.assert_outcomes(passed=1, warnings=1)
    result.stdout.fnmatch_lines(["*BaselineWrittenWarning: image_baseline: wrote baseline baselines/test_new.png"])
    baseline = inner.path / "baselines" / "test_new.png"
    assert np.array_equal(load_png(baseline), make_image(delta=7))
    assert not list(baseline.parent.glob(".*.tmp*"))       # written through a temporary
    run(inner).assert_outcomes(passed=1)
    # The bare flag (all) rewrites an existing, passing or failing baseline too.
    write_baseline(inner, "test_new", make_image())
    run(inner, "--renderer-update-baselines").assert_outcomes(passed=1, warnings=1)
    assert np.array_equal(load_png(baseline), make_image(delta=7))
    run(inner, "--renderer-update-baselines=all").assert_outcomes(passed=1, warnings=1)


def test_update_missing_writes_only_absent_baselines(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_new(image_baseline):
            image_baseline(make_image())

        def test_changed(image_baseline):
            image_baseline(make_image(delta=30))
    """)
    changed = write_baseline(inner, "test_changed", make_image())
    before = changed.read_bytes()
    result = run(inner, "--renderer-update-baselines=missing")
    result.assert_outcomes(passed=1, failed=1, warnings=1)
    assert (inner.path / "baselines" / "test_new.png").is_file()
    assert changed.read_bytes() == before and sorted(p.name for p in changed.parent.iterdir()) == \
        ["test_changed.png", "test_new.png"]


def test_update_option_refuses_a_value_it_does_not_know(inner):
    inner.makepyfile(test_inner="def test_x(): pass")
    result = run(inner, "--renderer-update-baselines", "test_inner.py")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*expected missing, failed or all, got 'test_inner.py' (write the bare flag "
                                 "after the test paths, or --renderer-update-baselines=all)*"])


def test_tolerance_override_and_names(inner):
    inner.makepyfile(test_inner="""
        import pytest
        from images import make_image
        from renderer.frame import Frame

        def test_default(image_baseline):
            image_baseline(make_image(delta=5), "off_by_5")

        def test_override(image_baseline):
            # 5 levels on one pixel: allowed here on purpose, to test the overrides.
            image_baseline(Frame(color=make_image(delta=5)), "off_by_5", max_abs=5)

        def test_two_images(image_baseline):
            image_baseline(make_image(), "plain")
            image_baseline(make_image(delta=5), "off_by_5.png", max_abs=(5, 0, 0, 0))
            with pytest.raises(ValueError, match="already used"):
                image_baseline(make_image(), "plain")
            with pytest.raises(ValueError, match="name: use letters"):
                image_baseline(make_image(), "../escape")
            with pytest.raises(ValueError, match="no '.env-'"):
                image_baseline(make_image(), "x.env-1234")

        def test_outliers_and_ssim(image_baseline):
            image_baseline(make_image(delta=5), "off_by_5", max_outlier_fraction=1 / 60, min_ssim=0.99)

        def test_ssim_too_low(image_baseline):
            image_baseline(make_image(), "plain", min_ssim=1.01)
    """)
    write_baseline(inner, "off_by_5", make_image())
    write_baseline(inner, "plain", make_image())
    result = run(inner)
    result.assert_outcomes(passed=3, failed=2)
    result.stdout.fnmatch_lines(["FAILED test_inner.py::test_default*", "FAILED test_inner.py::test_ssim_too_low*"])
    result.stdout.fnmatch_lines(["*min_ssim: must be in [[]-1, 1[]]*"])      # a bad tolerance is the caller's error
    named = inner.path / "renderer-results" / "test_inner.py_test_default" / "off_by_5"
    assert (named / "diff.png").exists()


def test_parametrized_ids_make_safe_file_names(inner):
    inner.makepyfile(test_inner="""
        import pytest
        from images import make_image

        @pytest.mark.parametrize("case", ["a/b", "c d"])
        def test_case(image_baseline, case):
            image_baseline(make_image())
    """)
    result = run(inner, "--renderer-update-baselines")
    result.assert_outcomes(passed=2, warnings=2)
    names = sorted(p.name for p in (inner.path / "baselines").iterdir())
    assert names == ["test_case[a_b].png", "test_case[c_d].png"]


def test_rgb_images_keep_rgb_baselines(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_rgb(image_baseline):
            image_baseline(make_image()[..., :3].copy())
    """)
    run(inner, "--renderer-update-baselines=missing").assert_outcomes(passed=1, warnings=1)
    image, env = read_baseline(inner.path / "baselines" / "test_rgb.png")
    assert image.shape == (16, 24, 3) and env is None          # a bare array has no environment
    run(inner).assert_outcomes(passed=1)


# --- baselines per environment ----------------------------------------------------------------

ENV_TESTS = """
    import os
    from images import make_image

    def test_scene(image_baseline):
        image_baseline(make_image(delta=int(os.environ["DELTA"])), environment=os.environ["ENV"])
"""


def entries(folder: Path) -> list[dict]:
    return json.loads((folder / "summary.json").read_text())["tests"]


def test_an_environment_uses_its_own_baseline_else_the_generic_one(inner, monkeypatch):
    inner.makepyfile(test_inner=ENV_TESTS)
    generic = write_baseline(inner, "test_scene", make_image())
    generic_bytes = generic.read_bytes()
    own = generic.with_name("test_scene.env-mesa-a.png")
    monkeypatch.setenv("ENV", "mesa-a")
    monkeypatch.setenv("DELTA", "30")
    result = run(inner)
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["image_baseline: image differs from the generic baseline "
                                 "baselines/test_scene.png (environment mesa-a)"])
    # failed: this environment's own baseline beside the generic one, which stays as it was.
    result = run(inner, "--renderer-update-baselines=failed")
    result.assert_outcomes(passed=1, warnings=1)
    result.stdout.fnmatch_lines(["*wrote baseline baselines/test_scene.env-mesa-a.png"])
    assert generic.read_bytes() == generic_bytes
    image, env = read_baseline(own)
    assert np.array_equal(image, make_image(delta=30)) and env == environment(tag="mesa-a")
    from PIL import Image

    with Image.open(own) as png:                    # the environment, in the PNG's own text chunk
        assert json.loads(png.text[PNG_ENVIRONMENT_KEY]) == env
    result = run(inner, "--renderer-report", "report")
    result.assert_outcomes(passed=1)
    (entry,) = entries(inner.path / "report")
    assert entry["compared_with"] == "this environment's own baseline"
    assert entry["baseline"] == "baselines/test_scene.env-mesa-a.png" and entry["environment"]["fingerprint"] == "mesa-a"
    # Another environment still compares with the generic baseline.
    monkeypatch.setenv("ENV", "mesa-b")
    run(inner).assert_outcomes(failed=1)
    monkeypatch.setenv("DELTA", "0")
    run(inner, "--renderer-report", "report").assert_outcomes(passed=1)
    assert entries(inner.path / "report")[0]["compared_with"] == "the generic baseline"
    # all: the generic baseline, and this environment's own where it has one.
    monkeypatch.setenv("ENV", "mesa-a")
    monkeypatch.setenv("DELTA", "9")
    run(inner, "--renderer-update-baselines").assert_outcomes(passed=1, warnings=1)
    for path in (generic, own):
        assert np.array_equal(read_baseline(path)[0], make_image(delta=9))
    assert sorted(p.name for p in generic.parent.iterdir()) == ["test_scene.env-mesa-a.png", "test_scene.png"]


def test_fingerprints_hash_what_draws():
    base = {"gl_renderer": "llvmpipe (LLVM 15.0.6, 256 bits)", "gl_version": "4.5 (Core Profile) Mesa 22.3.6",
            "backend": "egl", "samples": 1}
    first = environment_of(base)
    assert first == {**base, "fingerprint": first["fingerprint"]} and len(first["fingerprint"]) == 8
    assert environment_of(dict(base)) == first
    for key, other in (("gl_version", "4.5 (Core Profile) Mesa 23.2.1"), ("samples", 4), ("backend", "osmesa"),
                       ("gl_renderer", "NVIDIA H100/PCIe/SSE2")):
        assert environment_of({**base, key: other})["fingerprint"] != first["fingerprint"]
    assert environment_of(None, np.zeros((2, 2, 4), np.uint8)) is None
    with pytest.raises(ValueError, match="environment: unknown keys"):
        environment_of({"vendor": "x"})
    with pytest.raises(ValueError, match="environment: a tag"):
        environment_of("no spaces")
    with pytest.raises(TypeError, match="environment: expected"):
        environment_of(3)


def test_a_renderers_environment_and_a_frames(gl_factory, default_backend):
    from renderer.frame import Frame

    renderer = gl_factory.renderer(None, 8, 8)
    info = renderer.info
    env = environment_of(renderer)
    assert env == environment(info.renderer, info.version, info.backend, 1)
    # A Frame records GL_RENDERER only; GL_VERSION comes from a context reporting the same GL_RENDERER.
    frame_env = environment_of(None, Frame(color=np.zeros((2, 2, 4), np.uint8), gl_renderer=info.renderer))
    assert frame_env == environment(info.renderer, info.version, None, None)
    odd = environment_of(None, Frame(color=np.zeros((2, 2, 4), np.uint8), gl_renderer="a GPU not here"))
    assert odd == environment("a GPU not here", None, None, None)


# --- bad baseline files -----------------------------------------------------------------------

def png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_16_bit(width=24, height=16) -> bytes:
    """An RGBA PNG with 16 bits a channel, written by hand (the header's bit depth 16)."""
    rows = b"".join(b"\x00" + b"\x12\x34" * 4 * width for _ in range(height))
    return (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 16, 6, 0, 0, 0))
            + png_chunk(b"IDAT", zlib.compress(rows)) + png_chunk(b"IEND", b""))


def baseline_bytes(case: str) -> bytes:
    import io

    from PIL import Image

    def encoded(image) -> bytes:
        buffer = io.BytesIO()
        Image.fromarray(image).save(buffer, format="PNG")
        return buffer.getvalue()

    good = encoded(make_image())
    return {"corrupt": b"this is no PNG at all",
            "truncated": good[: len(good) // 2],
            "16-bit": png_16_bit(),
            "RGB": encoded(make_image()[..., :3].copy()),
            "size": encoded(make_image()[:8].copy()),
            "greyscale": encoded(np.zeros((16, 24), np.uint8))}[case]


BAD_BASELINES = {
    "corrupt": "is not a PNG file (no PNG signature and header)",
    "truncated": "is truncated or corrupt (*)",
    "16-bit": "is a 16-bit RGBA PNG; baselines are 8-bit RGB or RGBA",
    "greyscale": "is an 8-bit greyscale PNG; baselines are 8-bit RGB or RGBA",
    "RGB": "is RGB but the image is RGBA",
    "size": "is 24x8 but the image is 24x16",
}


def test_a_bad_baseline_is_one_line_naming_the_file_and_what_to_do(inner):
    inner.makepyfile(test_inner="""
        import pytest
        from images import make_image

        @pytest.mark.parametrize("case", ["corrupt", "truncated", "16-bit", "greyscale", "RGB", "size"])
        def test_bad(image_baseline, case):
            image_baseline(make_image(), case)
    """)
    folder = inner.path / "baselines"
    folder.mkdir()
    for case in BAD_BASELINES:
        (folder / f"{case}.png").write_bytes(baseline_bytes(case))
    before = snapshot(folder)
    result = run(inner)
    result.assert_outcomes(failed=len(BAD_BASELINES))
    for case, says in BAD_BASELINES.items():
        result.stdout.fnmatch_lines([f"image_baseline: baseline baselines/{case}.png {says}: rewrite it with "
                                     f"pytest --renderer-update-baselines=failed test_inner.py::test_bad[[]{case}[]]"])
        body = failure_lines(result, f"test_bad[{case}]")
        assert len(body) == 1 and len(body[0]) <= 300, body          # one line, no traceback
    assert snapshot(folder) == before
    # failed rewrites the file itself (a bad file is no environment's difference).
    run(inner, "--renderer-update-baselines=failed").assert_outcomes(passed=len(BAD_BASELINES),
                                                                     warnings=len(BAD_BASELINES))
    assert sorted(snapshot(folder)) == sorted(f"{case}.png" for case in BAD_BASELINES)
    for case in BAD_BASELINES:
        assert np.array_equal(read_baseline(folder / f"{case}.png")[0], make_image())


def failure_lines(result, test: str) -> list[str]:
    """The lines pytest printed for `test`'s failure, between its header and the next section."""
    import re

    lines = result.stdout.lines
    start = next(i for i, text in enumerate(lines) if re.fullmatch(rf"_+ {re.escape(test)} _+", text))
    end = next(i for i in range(start + 1, len(lines)) if lines[i].startswith(("=", "_")))
    return [text for text in lines[start + 1:end] if text.strip()]


def test_a_baseline_folder_that_is_a_file(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_x(image_baseline):
            image_baseline(make_image())
    """)
    (inner.path / "baselines").write_text("not a folder")
    for args in ((), ("--renderer-update-baselines",)):
        result = run(inner, *args)
        result.assert_outcomes(failed=1)
        result.stdout.fnmatch_lines(["image_baseline: the baseline folder baselines is a file, not a folder: "
                                     "move it away (or set renderer_baseline_dir in the ini file)"])
        assert len(failure_lines(result, "test_x")) == 1
        assert (inner.path / "baselines").read_text() == "not a folder"


def test_baseline_folder_ini_option(inner, tmp_path_factory):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_x(image_baseline):
            image_baseline(make_image())
    """)
    inner.makeini("[pytest]\nrenderer_baseline_dir = images/expected\n")
    run(inner, "--renderer-update-baselines=missing").assert_outcomes(passed=1, warnings=1)
    assert (inner.path / "images" / "expected" / "test_x.png").is_file()
    shared = tmp_path_factory.mktemp("shared")
    inner.makeini(f"[pytest]\nrenderer_baseline_dir = {shared}\n")
    run(inner, "--renderer-update-baselines=missing").assert_outcomes(passed=1, warnings=1)
    assert (shared / "test_x.png").is_file()


def test_fail_unused_lists_baselines_no_check_used(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_used(image_baseline):
            image_baseline(make_image(), environment="mesa-a")
    """)
    for name in ("test_used", "test_used.env-mesa-b", "test_gone", "test_gone.env-mesa-a"):
        write_baseline(inner, name, make_image())
    result = run(inner)
    assert result.ret == 0 and "no check of this run used" not in result.stdout.str()
    result = run(inner, "--renderer-fail-unused")
    result.assert_outcomes(passed=1)
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    result.stdout.fnmatch_lines(["2 baseline(s) no check of this run used (--renderer-fail-unused):",
                                 "  baselines/test_gone.env-mesa-a.png", "  baselines/test_gone.png"])
    assert "test_used.env-mesa-b" not in result.stdout.str()   # another environment's baseline of a used check


def test_two_tests_never_write_one_baseline(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_first(image_baseline):
            image_baseline(make_image(), "shared")

        def test_second(image_baseline):
            image_baseline(make_image(delta=9), "shared")
    """)
    result = run(inner, "--renderer-update-baselines")
    result.assert_outcomes(passed=1, failed=1, warnings=1)
    result.stdout.fnmatch_lines(["image_baseline: baseline baselines/shared.png is also written by "
                                 "test_inner.py::test_first in this run: give each check its own name"])
    assert np.array_equal(load_png(inner.path / "baselines" / "shared.png"), make_image())


# --- the report -----------------------------------------------------------------------------

REPORT_TESTS = """
    from images import make_image

    def test_passes(image_baseline):
        image_baseline(make_image())

    def test_fails(image_baseline):
        image_baseline(make_image(delta=60, channel=2))

    def test_has_none(image_baseline):
        image_baseline(make_image(), "never_made")

    def test_two(image_baseline):
        image_baseline(make_image(), "first")
        image_baseline(make_image(delta=1), "second")
"""


def check_report(folder: Path) -> dict:
    """The report folder holds index.html, summary.json and images/ only, and every path the page
    and the summary name is a file inside it."""
    import re

    summary = json.loads((folder / "summary.json").read_text())
    assert summary["schema"] == "renderer-image-report/1"
    page = (folder / "index.html").read_text()
    sources = re.findall(r'src="([^"]+)"', page)
    assert sources and all((folder / s).is_file() and not os.path.isabs(s) and ".." not in s for s in sources)
    for entry in summary["tests"]:
        for path in entry["paths"].values():
            assert path is None or ((folder / path).is_file() and path in sources)
    assert not re.search(r"(https?:|file:|//)[^ ]", page.replace("http-equiv", ""))
    assert {p.name for p in folder.iterdir()} == {"index.html", "summary.json", "images"}
    return summary


def test_report_page_and_summary_of_every_check(inner):
    inner.makepyfile(test_inner=REPORT_TESTS)
    write_baseline(inner, "test_passes", make_image())
    write_baseline(inner, "test_fails", make_image())
    write_baseline(inner, "first", make_image())
    write_baseline(inner, "second", make_image())
    result = run(inner, "--renderer-report", "report")
    result.assert_outcomes(passed=2, failed=2)
    result.stdout.fnmatch_lines(["*renderer image checks*", "1 failed, 1 missing, 3 passed", "report: report/index.html"])
    summary = check_report(inner.path / "report")
    assert summary["counts"] == {"failed": 1, "error": 0, "missing": 1, "written": 0, "passed": 3}
    tests = summary["tests"]
    assert [(e["status"], e["nodeid"], e["name"]) for e in tests] == [
        ("failed", "test_inner.py::test_fails", "test_fails"),
        ("missing", "test_inner.py::test_has_none", "never_made"),
        ("passed", "test_inner.py::test_passes", "test_passes"),
        ("passed", "test_inner.py::test_two", "first"),
        ("passed", "test_inner.py::test_two", "second")]
    failed = tests[0]
    assert failed["metrics"]["max_abs"] == 60 and set(failed["metrics"]) >= {"max_abs", "coverage", "psnr", "ssim"}
    assert failed["checks"]["max_abs"] is False and failed["failures"] == ["max abs error over tolerance: B 60 > 2"]
    assert failed["kind"] == "baseline" and failed["compared_with"] == "the generic baseline"
    assert all(failed["paths"][role] for role in ("actual", "expected", "diff"))
    assert np.array_equal(load_png(inner.path / "report" / failed["paths"]["actual"]), make_image(delta=60, channel=2))
    assert tests[1]["paths"] == {"expected": None, "actual": tests[1]["paths"]["actual"], "diff": None}
    assert tests[4]["metrics"]["max_abs"] == 1 and tests[4]["paths"]["diff"]     # passed ones have images too
    page = (inner.path / "report" / "index.html").read_text()
    assert page.index("test_inner.py::test_fails") < page.index("test_inner.py::test_passes")   # failures first
    assert "coverage: the fraction of pixels that show the background colour" in page
    # A second run replaces the report, images included.
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_passes(image_baseline):
            image_baseline(make_image())
    """)
    run(inner, "--renderer-report", "report").assert_outcomes(passed=1)
    summary = check_report(inner.path / "report")
    assert len(summary["tests"]) == 1 and len(list((inner.path / "report" / "images").iterdir())) == 1


def test_report_folder_must_be_empty_or_a_report(inner):
    inner.makepyfile(test_inner="def test_x(): pass")
    (inner.path / "taken").mkdir()
    (inner.path / "taken" / "notes.txt").write_text("mine")
    result = run(inner, "--renderer-report", "taken")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*--renderer-report: */taken holds files but no earlier report (summary.json): "
                                 "give an empty or new folder"])
    (inner.path / "file").write_text("x")
    result = run(inner, "--renderer-report", "file")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    assert (inner.path / "taken" / "notes.txt").read_text() == "mine"


@pytest.mark.slow
def test_under_xdist_each_file_is_written_once_and_one_report_comes_out(inner):
    pytest.importorskip("xdist")
    inner.makeini("[pytest]\npythonpath = .\n")              # the workers import `images` too
    inner.makepyfile(test_inner="""
        import pytest
        from images import make_image

        @pytest.mark.parametrize("delta", range(8))
        def test_many(image_baseline, delta):
            image_baseline(make_image(delta=delta))
    """)
    args = ("-p", "renderer.testing", "-p", "no:cacheprovider", "-n", "2", "--renderer-report", "report")
    result = inner.runpytest_subprocess(*args, "--renderer-update-baselines=missing")
    result.assert_outcomes(passed=8)
    assert len(list((inner.path / "baselines").glob("*.png"))) == 8
    summary = check_report(inner.path / "report")
    assert summary["counts"]["written"] == 8 and len(summary["tests"]) == 8
    result = inner.runpytest_subprocess(*args)
    result.assert_outcomes(passed=8)
    summary = check_report(inner.path / "report")
    assert summary["counts"]["passed"] == 8
    assert result.stdout.str().count("report: report/index.html") == 1


# --- image_reference ------------------------------------------------------------------------

SPHERE = """
    SCENE = {"camera": {"eye": [0, 0, 2.6]}, "lights": [{"type": "point", "position": [2, 3, 4]}],
             "materials": {"m": {"diffuse": [0.8, 0.3, 0.2]}}, "objects": [{"mesh": "sphere", "material": "m"}]}
"""


def test_image_reference_passes_where_the_gpu_is_right(inner, default_backend):
    inner.makepyfile(test_inner=SPHERE + """
    def test_sphere(image_reference):
        report = image_reference(SCENE, 32, 24)
        assert report.passed and report.n_compared > 100 and report.max_abs == (2, 2, 2, 2)
    """)
    result = run(inner, "--renderer-report", "report")
    result.assert_outcomes(passed=1)
    (entry,) = check_report(inner.path / "report")["tests"]
    assert entry["kind"] == "reference" and entry["compared_with"] == "the NumPy reference (float64)"
    assert entry["environment"]["gl_version"] and entry["environment"]["samples"] == 1
    assert not (inner.path / "baselines").exists() and not (inner.path / "renderer-results").exists()


def test_image_reference_fails_like_a_baseline(inner, default_backend):
    # The reference's frame is altered here, so that the GPU's image must fail against it.
    inner.makepyfile(test_inner=SPHERE + """
    import renderer.backends

    def test_sphere(image_reference, monkeypatch):
        real = renderer.backends.open_backend

        class Altered:
            def __init__(self, backend):
                self.backend = backend
            def __enter__(self):
                return self
            def __exit__(self, *exc):
                self.backend.close()
            def render_prepared(self, prepared):
                frame = self.backend.render_prepared(prepared)
                frame.color[10:14, 14:18, 1] = 255
                return frame

        monkeypatch.setattr(renderer.backends, "open_backend", lambda *a, **k: Altered(real(*a, **k)))
        image_reference(SCENE, 32, 24)
    """)
    result = run(inner)
    result.assert_outcomes(failed=1)
    results = inner.path / "renderer-results" / "test_inner.py_test_sphere"
    result.stdout.fnmatch_lines(["image_reference: the GPU image differs from the NumPy reference (environment *",
                                 "image compare 32x24*", "*max abs error*FAIL", "*result: FAIL",
                                 f"actual:   {results / 'actual.png'}", f"diff:     {results / 'diff.png'}"])
    assert (load_png(results / "expected.png")[10:14, 14:18, 1] == 255).all()


def test_image_reference_of_a_bad_scene_is_one_line(inner, default_backend):
    inner.makepyfile(test_inner="""
    def test_bad(image_reference):
        image_reference({"objects": [{"mesh": "sphere", "segments": 1}]})
    """)
    result = run(inner)
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["image_reference: objects[[]0[]].segments: *"])
    assert len(failure_lines(result, "test_bad")) == 1


def test_image_reference_takes_the_rule_of_the_draws(inner, default_backend):
    inner.makepyfile(test_inner="""
    import numpy as np
    import renderer

    def test_textured(image_reference):
        positions = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
        mesh = renderer.Mesh(positions, [[0, 1, 2], [0, 2, 3]], uvs=[[0, 0], [4, 0], [4, 4], [0, 4]])
        texture = np.random.default_rng(1).integers(0, 256, (32, 32, 3)).astype(np.uint8)
        scene = {"camera": {"eye": [0, 0, 3]}, "lights": [{"type": "directional", "direction": [0, 0, -1]}],
                 "materials": {"t": {"texture": texture}}, "objects": [{"mesh": mesh, "material": "t"}]}
        report = image_reference(scene, 24, 24)
        assert report.max_abs == (3, 3, 3, 3) and report.max_outlier_fraction == 0.001
        assert image_reference(scene, 24, 24, name="strict", max_abs=255).max_abs == (255,) * 4
    """)
    run(inner).assert_outcomes(passed=1)


# --- loading the plugin -----------------------------------------------------------

def fake_distribution(pytester) -> None:
    """Install-like metadata on sys.path declaring the pyproject entry point, so the
    inner run autoloads renderer.testing as an installed package would."""
    info = pytester.path / "renderer_fake-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: renderer-fake\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[pytest11]\nrenderer = renderer.testing\n")


PLUGIN_CHECK = """
    from images import make_image

    def test_loaded(image_baseline, pytestconfig):
        assert pytestconfig.getoption("renderer_update_baselines") is None
        image_baseline(make_image())
"""


@pytest.mark.parametrize("how", ["entry point", "entry point and -p", "entry point and pytest_plugins",
                                 "-p only"])
def test_plugin_loads_once_however_it_is_named(inner, how, monkeypatch):
    if how == "-p only":
        # An installed renderer would autoload the plugin too; this case is about -p alone.
        monkeypatch.setenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", "1")
    else:
        monkeypatch.delenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    inner.makepyfile(test_inner=PLUGIN_CHECK)
    write_baseline(inner, "test_loaded", make_image())
    args = ["-p", "no:cacheprovider"]
    if how != "-p only":
        fake_distribution(inner)
    if "-p" in how:
        args += ["-p", "renderer.testing"]
    if "pytest_plugins" in how:
        inner.makeconftest('pytest_plugins = ["renderer.testing"]')
    result = inner.runpytest(*args)
    result.assert_outcomes(passed=1)


def test_plugin_is_absent_without_entry_point_or_p(inner, monkeypatch):
    # Holds even where renderer is pip-installed: autoloading is what the entry point does.
    monkeypatch.setenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", "1")
    inner.makepyfile(test_inner=PLUGIN_CHECK)
    result = inner.runpytest("-p", "no:cacheprovider")
    result.assert_outcomes(errors=1)
    result.stdout.fnmatch_lines(["*fixture 'image_baseline' not found*"])


def test_plugin_module_imports_nothing_heavy():
    code = ("import sys; import renderer.testing; "
            "print(','.join(m for m in ('numpy', 'PIL', 'moderngl', 'renderer.compare') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env={"PYTHONPATH": str(ROOT), "PATH": ""}, check=True)
    assert out.stdout.strip() == ""


def test_plugin_help_lists_options(inner):
    result = run(inner, "--help")
    result.stdout.fnmatch_lines(["*--renderer-update-baselines*missing|failed|all*", "*--renderer-results=DIR*",
                                 "*--renderer-report=DIR*", "*--renderer-fail-unused*", "*renderer_baseline_dir*"])


def test_baselines_sit_next_to_a_test_file_in_a_subfolder(inner):
    sub = inner.mkpydir("pkg")
    (sub / "test_deep.py").write_text(textwrap.dedent("""
        from images import make_image

        def test_deep(image_baseline):
            image_baseline(make_image())
    """))
    run(inner, "--renderer-update-baselines").assert_outcomes(passed=1, warnings=1)
    assert (sub / "baselines" / "test_deep.png").exists()
    run(inner).assert_outcomes(passed=1)


# --- the page in a browser ----------------------------------------------------------------

def chromium_driver(tmp_path):
    """Selenium's Chrome driver on Debian's chromium and chromium-driver (.ci/run installs them)."""
    from gl_helpers import skip_or_fail

    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if browser is None or driver is None:
        skip_or_fail("the browser test needs Debian's chromium and chromium-driver (.ci/run installs them)")
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1400,1100",
                 f"--user-data-dir={tmp_path / 'chromium-profile'}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(driver), options=options)


def screenshot_of(element) -> np.ndarray:
    import io

    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(element.screenshot_as_png)).convert("RGB")).astype(int)


@pytest.mark.slow
def test_report_page_in_a_headless_browser(inner, tmp_path):
    inner.makepyfile(test_inner=REPORT_TESTS)
    for name in ("test_passes", "test_fails", "first", "second"):
        write_baseline(inner, name, make_image())
    run(inner, "--renderer-report", "report").assert_outcomes(passed=2, failed=2)
    page = inner.path / "report" / "index.html"
    driver = chromium_driver(tmp_path)
    try:
        driver.get(page.as_uri())
        images = driver.find_elements("css selector", "img")
        assert len(images) == 4 * 5 + 1      # 4 checks: a stack of 2 and 3 figures; the missing one: 1
        for image in images:
            assert driver.execute_script("return arguments[0].complete && arguments[0].naturalWidth", image) > 0
        entry = driver.find_element("css selector", "section.entry")      # failures first: test_fails
        assert "test_inner.py::test_fails" in entry.text
        stack = entry.find_element("css selector", ".stack")
        # The slider: all the way right shows the actual image, all the way left the expected one.
        split = entry.find_element("css selector", "input.split")
        shown = {}
        for value in (100, 0):
            driver.execute_script("arguments[0].value = arguments[1];"
                                  "arguments[0].dispatchEvent(new Event('input'))", split, value)
            shown[value] = screenshot_of(stack)
        assert np.abs(shown[100] - shown[0]).max() > 50
        # The flicker toggle: the whole expected image, then the whole actual one.
        button = entry.find_element("css selector", "button.flicker")
        button.click()
        assert np.array_equal(screenshot_of(stack), shown[0])
        assert "showing expected" in entry.text
        button.click()
        assert np.array_equal(screenshot_of(stack), shown[100])
        # Zoom by whole pixels, nearest neighbour: 24 x 16 at 16x is 384 x 256 of blocks.
        zoom = entry.find_element("css selector", "select.zoom")
        zoom.find_element("css selector", "option[value='16']").click()
        actual = entry.find_element("css selector", "img.zoomable.actual")
        assert (actual.size["width"], actual.size["height"]) == (384, 256)
        blocks = screenshot_of(actual)
        assert np.array_equal(blocks[8 * 16 + 1, 12 * 16 + 1], blocks[8 * 16 + 14, 12 * 16 + 14])
        shot = inner.path / "report" / "screenshot.png"
        driver.save_screenshot(str(shot))
        assert shot.stat().st_size > 10_000
        errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
        assert errors == []
        results = ROOT / "renderer-results"
        results.mkdir(exist_ok=True)
        shutil.copy(shot, results / "report-page-screenshot.png")        # for a person to look at
    finally:
        driver.quit()

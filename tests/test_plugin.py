"""Tests for the pytest plugin renderer.testing: inner pytest runs (pytester) that use
the image_baseline fixture with synthetic images, the options, and loading the plugin
through `-p`, the entry point, or both."""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from renderer.files import load_png, save_png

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


def test_passing_compare_writes_nothing(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_same(image_baseline):
            report = image_baseline(make_image(delta=2))     # within max_abs=2
            assert report.passed and report.max_abs_error[0] == 2
    """)
    write_baseline(inner, "test_same", make_image())
    result = run(inner)
    result.assert_outcomes(passed=1)
    assert not (inner.path / "renderer-results").exists()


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
        "*image_baseline: image differs from*test_changed.png",
        "*max abs error*0*30*0*0*<= 2*FAIL",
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


def test_missing_baseline_fails_with_instruction(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_new(image_baseline):
            image_baseline(make_image())
    """)
    result = run(inner)
    result.assert_outcomes(failed=1)
    baseline = inner.path / "baselines" / "test_new.png"
    result.stdout.fnmatch_lines([
        f"*image_baseline: no baseline {baseline}",
        "*create it with: pytest --renderer-update-baselines test_inner.py::test_new",
    ])
    assert not baseline.exists()
    assert (inner.path / "renderer-results" / "test_inner.py_test_new" / "actual.png").exists()


def test_update_flag_writes_baseline_then_it_passes(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_new(image_baseline):
            image_baseline(make_image(delta=7))
    """)
    result = run(inner, "--renderer-update-baselines")
    result.assert_outcomes(passed=1, warnings=1)
    result.stdout.fnmatch_lines(["*BaselineWrittenWarning: image_baseline: wrote baseline*test_new.png"])
    baseline = inner.path / "baselines" / "test_new.png"
    assert np.array_equal(load_png(baseline), make_image(delta=7))
    assert not list(baseline.parent.glob(".*.tmp*"))       # written through a temporary
    run(inner).assert_outcomes(passed=1)
    # The flag rewrites an existing baseline too.
    write_baseline(inner, "test_new", make_image())
    run(inner, "--renderer-update-baselines").assert_outcomes(passed=1, warnings=1)
    assert np.array_equal(load_png(baseline), make_image(delta=7))


def test_tolerance_override_and_names(inner):
    inner.makepyfile(test_inner="""
        import pytest
        from images import make_image
        from renderer.frame import Frame

        def test_default(image_baseline):
            image_baseline(make_image(delta=5), "off_by_5")

        def test_override(image_baseline):
            # 5 levels on one pixel: allowed here on purpose, to test the override.
            image_baseline(Frame(color=make_image(delta=5)), "off_by_5", max_abs=5)

        def test_two_images(image_baseline):
            image_baseline(make_image(), "plain")
            image_baseline(make_image(delta=5), "off_by_5.png", max_abs=(5, 0, 0, 0))
            with pytest.raises(ValueError, match="already used"):
                image_baseline(make_image(), "plain")
            with pytest.raises(ValueError, match="name: use letters"):
                image_baseline(make_image(), "../escape")
    """)
    write_baseline(inner, "off_by_5", make_image())
    write_baseline(inner, "plain", make_image())
    result = run(inner)
    result.assert_outcomes(passed=2, failed=1)
    result.stdout.fnmatch_lines(["FAILED test_inner.py::test_default*"])
    named = inner.path / "renderer-results" / "test_inner.py_test_default" / "off_by_5"
    assert (named / "diff.png").exists()


def test_results_option_and_size_mismatch(inner):
    inner.makepyfile(test_inner="""
        from images import make_image

        def test_small(image_baseline):
            image_baseline(make_image()[:8])
    """)
    write_baseline(inner, "test_small", make_image())
    result = run(inner, "--renderer-results", "artifacts/images")
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*image is 24x8 but baseline*test_small.png is 24x16"])
    results = inner.path / "artifacts" / "images" / "test_inner.py_test_small"
    assert (results / "actual.png").exists() and (results / "expected.png").exists()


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
        assert pytestconfig.getoption("renderer_update_baselines") is False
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
    result.stdout.fnmatch_lines(["*--renderer-update-baselines*", "*--renderer-results=DIR*"])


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

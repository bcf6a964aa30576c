"""pytest plugin: compare rendered images with baseline PNGs stored next to the tests.

Registered through the `pytest11` entry point, so pytest loads it in every run where
the package is installed: it imports only the standard library at module level and
pulls in NumPy, Pillow and `renderer.compare` when the fixture is first used.
Provides the `image_baseline` fixture and the options `--renderer-update-baselines`
and `--renderer-results DIR`.
"""
from __future__ import annotations

import re
import sys
import warnings
from pathlib import Path

import pytest

ENTRY_POINT_NAME = "renderer"      # [project.entry-points.pytest11] renderer = ...
MODULE_NAME = __name__             # "renderer.testing", as `-p renderer.testing` names it
DEFAULT_RESULTS_DIR = "renderer-results"
BASELINE_DIR = "baselines"
UPDATE_OPTION = "--renderer-update-baselines"


class BaselineWrittenWarning(UserWarning):
    """Emitted when `--renderer-update-baselines` (re)writes a baseline PNG."""


class _NameTaken:
    """Holds the plugin's other registration name (see pytest_plugin_registered)."""

    def __repr__(self) -> str:
        return "<renderer.testing registered under its other name>"


@pytest.hookimpl
def pytest_plugin_registered(plugin, plugin_name, manager) -> None:
    # This module can reach pytest under two names: the entry point ("renderer") and
    # `-p renderer.testing` / `pytest_plugins = ["renderer.testing"]`. pluggy refuses
    # to register one module twice, so once it is in under one name, the other name
    # is taken by an empty placeholder and pytest skips the second load.
    if plugin is not sys.modules.get(MODULE_NAME):
        return
    for other in (ENTRY_POINT_NAME, MODULE_NAME):
        if other != plugin_name and not manager.has_plugin(other) and not manager.is_blocked(other):
            manager.register(_NameTaken(), other)


def pytest_addoption(parser) -> None:
    group = parser.getgroup("renderer", "renderer image baselines")
    group.addoption(UPDATE_OPTION, action="store_true", default=False,
                    dest="renderer_update_baselines",
                    help="write the image_baseline PNGs from this run instead of comparing")
    group.addoption("--renderer-results", default=None, metavar="DIR",
                    dest="renderer_results",
                    help="where failing image_baseline checks write actual, expected and diff "
                         f"PNGs (default: <rootdir>/{DEFAULT_RESULTS_DIR})")


def _safe_name(text: str) -> str:
    """A file-name-safe form of a test id or name (keeps letters, digits, . _ - [ ])."""
    return re.sub(r"[^\w.\-\[\]]+", "_", text).strip("._") or "image"


def _results_root(config) -> Path:
    option = config.getoption("renderer_results")
    if option is None:
        return Path(config.rootpath) / DEFAULT_RESULTS_DIR
    path = Path(option)
    return path if path.is_absolute() else Path(config.invocation_params.dir) / path


class ImageBaseline:
    """The callable behind the `image_baseline` fixture, bound to one test."""

    def __init__(self, request) -> None:
        self._node = request.node
        self._config = request.config
        self._test_dir = Path(request.node.path).parent
        self._used: set[str] = set()

    def baseline_path(self, name: str | None = None) -> Path:
        """`<test file dir>/baselines/<name or test name>.png`."""
        return self._test_dir / BASELINE_DIR / f"{self._stem(name)}.png"

    def _stem(self, name: str | None) -> str:
        if name is None:
            return _safe_name(self._node.name)
        if not isinstance(name, str):
            raise TypeError(f"name: expected a str, got {type(name).__name__}")
        stem = name[:-4] if name.endswith(".png") else name
        if not stem or stem.startswith(".") or re.search(r"[^\w.\-\[\]]", stem):
            raise ValueError(f"name: use letters, digits and . _ - [ ] only, got {name!r}")
        return stem

    def _results_dir(self, name: str | None) -> Path:
        directory = _results_root(self._config) / _safe_name(self._node.nodeid)
        return directory if name is None else directory / self._stem(name)

    def __call__(self, image, name: str | None = None, *, max_abs=None, max_coverage_fraction=None,
                 flip=None, exclude=None):
        """Compare `image` ((H, W, 4) uint8 array or Frame) with its baseline PNG.

        Tolerances are those of `renderer.compare.compare`. Returns the Report when the
        check passes (None when the baseline was just written); fails the test with the
        Report and the paths of actual.png, expected.png and diff.png otherwise.
        """
        __tracebackhide__ = True
        from renderer.compare import as_rgba, compare, diff_image
        from renderer.files import load_png, save_png

        stem = self._stem(name)
        if stem in self._used:
            raise ValueError(f"name: {stem!r} is already used in this test; give each "
                             "image_baseline call its own name")
        self._used.add(stem)
        actual = as_rgba(image, "image")
        baseline = self.baseline_path(name)
        results = self._results_dir(name)

        if self._config.getoption("renderer_update_baselines"):
            baseline.parent.mkdir(parents=True, exist_ok=True)
            save_png(actual, baseline)
            warnings.warn(BaselineWrittenWarning(f"image_baseline: wrote baseline {baseline}"),
                          stacklevel=2)
            return None

        if not baseline.exists():
            results.mkdir(parents=True, exist_ok=True)
            save_png(actual, results / "actual.png")
            pytest.fail(
                f"image_baseline: no baseline {baseline}\n"
                f"create it with: pytest {UPDATE_OPTION} {self._node.nodeid}\n"
                f"(this run's image: {results / 'actual.png'}); review it, then commit the baseline",
                pytrace=False)

        expected = load_png(baseline)
        if expected.shape != actual.shape:
            self._write_artifacts(results, actual, expected, diff=None)
            pytest.fail(
                f"image_baseline: image is {actual.shape[1]}x{actual.shape[0]} but baseline "
                f"{baseline} is {expected.shape[1]}x{expected.shape[0]}\n"
                f"actual:   {results / 'actual.png'}\nexpected: {results / 'expected.png'}\n"
                f"rewrite it with: pytest {UPDATE_OPTION} {self._node.nodeid}",
                pytrace=False)

        # None: compare's defaults (DEFAULT_MAX_ABS, DEFAULT_MAX_COVERAGE_FRACTION), the one source
        tolerances = {k: v for k, v in (("max_abs", max_abs), ("max_coverage_fraction", max_coverage_fraction))
                      if v is not None}
        report = compare(actual, expected, **tolerances, flip=flip, exclude=exclude)
        if report.passed:
            self._remove_stale(results)
            return report
        self._write_artifacts(results, actual, expected, diff_image(actual, expected, report))
        pytest.fail(
            f"image_baseline: image differs from {baseline}\n{report}\n"
            f"actual:   {results / 'actual.png'}\n"
            f"expected: {results / 'expected.png'}\n"
            f"diff:     {results / 'diff.png'}",
            pytrace=False)

    @staticmethod
    def _write_artifacts(results: Path, actual, expected, diff) -> None:
        from renderer.files import save_png

        results.mkdir(parents=True, exist_ok=True)
        save_png(actual, results / "actual.png")
        save_png(expected, results / "expected.png")
        if diff is not None:
            save_png(diff, results / "diff.png")

    @staticmethod
    def _remove_stale(results: Path) -> None:
        # Artifacts of an earlier failing run would otherwise be uploaded by CI as if
        # this run had failed.
        for file_name in ("actual.png", "expected.png", "diff.png"):
            (results / file_name).unlink(missing_ok=True)
        if results.is_dir() and not any(results.iterdir()):
            results.rmdir()


@pytest.fixture
def image_baseline(request) -> ImageBaseline:
    """Compare a Frame or (H, W, 4) uint8 image with `<test dir>/baselines/<name>.png`.

    Call it as `image_baseline(frame_or_array, name=None, *, max_abs=None, max_coverage_fraction=None,
    flip=None, exclude=None)`, None meaning compare.DEFAULT_MAX_ABS (2) and
    DEFAULT_MAX_COVERAGE_FRACTION (0.001); `name` defaults to the
    test's name. `pytest --renderer-update-baselines` writes the baselines instead.
    """
    return ImageBaseline(request)

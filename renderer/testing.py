"""pytest plugin: image checks against baseline PNGs (per environment) or against the NumPy reference.

Registered through the `pytest11` entry point, so pytest loads it in every run where the package
is installed: it imports only the standard library and pytest at module level; NumPy, Pillow and
the renderer load when a fixture is first used. Fixtures `image_baseline` and `image_reference`;
options `--renderer-update-baselines[=missing|failed|all]`, `--renderer-results DIR`,
`--renderer-report DIR`, `--renderer-fail-unused`; ini `renderer_baseline_dir`. Under
pytest-xdist each worker writes only its own tests' files and the controller writes the report.
docs/ci.md is the guide.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

import pytest

ENTRY_POINT_NAME = "renderer"      # [project.entry-points.pytest11] renderer = ...
MODULE_NAME = __name__             # "renderer.testing", as `-p renderer.testing` names it
PLUGIN_NAME = "renderer-images"    # the per-run state object, registered in pytest_configure
DEFAULT_RESULTS_DIR = "renderer-results"
BASELINE_DIR = "baselines"
BASELINE_DIR_INI = "renderer_baseline_dir"
UPDATE_OPTION = "--renderer-update-baselines"
UPDATE_MODES = ("missing", "failed", "all")
# An environment's own baseline is <stem>.env-<fingerprint>.png beside the generic <stem>.png.
ENV_TAG = ".env-"
FINGERPRINT_DIGITS = 8
ENVIRONMENT_KEYS = ("gl_renderer", "gl_version", "backend", "samples")   # what the fingerprint hashes
PNG_ENVIRONMENT_KEY = "renderer-environment"     # tEXt chunk of a baseline: the environment as JSON
MESSAGE_LIMIT = 300                # a bad-input failure is one line of at most this many characters

_STASH_ENTRIES = pytest.StashKey[list]()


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


def _update_mode(text: str) -> str:
    import argparse

    if text not in UPDATE_MODES:
        raise argparse.ArgumentTypeError(
            f"expected missing, failed or all, got {text!r} (write the bare flag after the test paths, "
            f"or {UPDATE_OPTION}=all)")
    return text


def pytest_addoption(parser) -> None:
    group = parser.getgroup("renderer", "renderer image checks")
    group.addoption(UPDATE_OPTION, nargs="?", const="all", default=None, type=_update_mode,
                    metavar="missing|failed|all", dest="renderer_update_baselines",
                    help="write image_baseline PNGs: missing (checks with no baseline: the generic one), "
                         "failed (those, and this environment's own baseline beside the generic one where "
                         "a check fails), all (the bare flag: rewrite every check's baseline)")
    group.addoption("--renderer-results", default=None, metavar="DIR", dest="renderer_results",
                    help="where failing image checks write actual, expected and diff PNGs "
                         f"(default: <rootdir>/{DEFAULT_RESULTS_DIR})")
    group.addoption("--renderer-report", default=None, metavar="DIR", dest="renderer_report",
                    help="write DIR/index.html and DIR/summary.json for every image check of the run")
    group.addoption("--renderer-fail-unused", action="store_true", default=False, dest="renderer_fail_unused",
                    help="list the baseline PNGs no check of this run used, and fail the run if there are any")
    parser.addini(BASELINE_DIR_INI, default=BASELINE_DIR,
                  help="image_baseline's folder, relative to each test file's folder (absolute: one folder "
                       f"for every test file); default {BASELINE_DIR!r}")


def pytest_configure(config) -> None:
    config.pluginmanager.register(_RunState(config), PLUGIN_NAME)


# --- names and paths ---------------------------------------------------------------------------

def _safe_name(text: str) -> str:
    """A file-name-safe form of a test id or name (keeps letters, digits, . _ - [ ])."""
    return re.sub(r"[^\w.\-\[\]]+", "_", text).strip("._") or "image"


def _short_hash(*parts: str) -> str:
    return hashlib.sha256("\0".join(parts).encode("utf-8", "surrogateescape")).hexdigest()[:FINGERPRINT_DIGITS]


def _shown(path: Path, config) -> str:
    """A path for a message: relative to the directory pytest was started in, when inside it."""
    try:
        return os.fspath(Path(path).relative_to(config.invocation_params.dir))
    except ValueError:
        return os.fspath(path)


def _one_line(text: str) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= MESSAGE_LIMIT else text[: MESSAGE_LIMIT - 3] + "..."


def _resolve(config, option: str | None, default: Path) -> Path:
    if option is None:
        return default
    path = Path(option)
    return path if path.is_absolute() else Path(config.invocation_params.dir) / path


def _results_root(config) -> Path:
    return _resolve(config, config.getoption("renderer_results"), Path(config.rootpath) / DEFAULT_RESULTS_DIR)


def _generic_stem(file_name: str) -> str:
    """The check's name of a baseline file: `x.png` and `x.env-1a2b3c4d.png` both give `x`."""
    stem = file_name[:-4] if file_name.endswith(".png") else file_name
    match = re.fullmatch(rf"(.+){re.escape(ENV_TAG)}[0-9A-Za-z_\-]+", stem)
    return match.group(1) if match else stem


# --- environments ------------------------------------------------------------------------------

_probed: dict[str, object] = {}    # RENDERER_GL_BACKEND value -> ContextInfo or None (per process)


def _probe_info():
    """The ContextInfo of a context on the default backend (made once per process), or None."""
    key = os.environ.get("RENDERER_GL_BACKEND", "")
    if key not in _probed:
        from .context import create_context
        from .errors import RendererError

        try:
            with create_context(None) as gl:
                _probed[key] = gl.info
        except (RendererError, ValueError):
            _probed[key] = None
    return _probed[key]


def environment(gl_renderer=None, gl_version=None, backend=None, samples=None, tag=None) -> dict:
    """An environment: what drew an image and its short fingerprint (file-name safe).

    The fingerprint hashes GL_RENDERER, GL_VERSION (the driver and Mesa version), the backend and
    the MSAA samples; a `tag` (letters, digits, _ and -) is used as the fingerprint instead.
    """
    values = {"gl_renderer": gl_renderer, "gl_version": gl_version, "backend": backend, "samples": samples}
    if tag is None:
        tag = _short_hash(json.dumps([values[k] for k in ENVIRONMENT_KEYS]))
    return {"fingerprint": tag, **values}


def environment_of(source, image=None) -> dict | None:
    """The environment of a check, from `source` (image_baseline's `environment=`) or the image.

    source: a Renderer (its context and samples), a ContextInfo, a mapping of ENVIRONMENT_KEYS, a
    tag string, or None: then a Frame's GL_RENDERER, with GL_VERSION from a context on the default
    backend when that context reports the same GL_RENDERER (a Frame records neither its GL_VERSION
    nor its backend and samples, which stay None), and a bare array has no environment (only a
    generic baseline).
    Raises TypeError/ValueError naming `environment`.
    """
    if source is None:
        gl_renderer = getattr(image, "gl_renderer", None)
        if not gl_renderer:
            return None
        from .reference import GL_RENDERER as REFERENCE_RENDERER

        info = None if gl_renderer == REFERENCE_RENDERER else _probe_info()
        version = info.version if info is not None and info.renderer == gl_renderer else None
        return environment(gl_renderer, version, "reference" if gl_renderer == REFERENCE_RENDERER else None)
    if isinstance(source, str):
        if not re.fullmatch(r"[0-9A-Za-z_\-]{1,32}", source):
            raise ValueError(f"environment: a tag is 1 to 32 letters, digits, _ or -, got {source[:40]!r}")
        return environment(tag=source)
    if hasattr(source, "backend") and hasattr(source, "samples") and hasattr(source, "info"):   # a Renderer
        info = source.info
        if info is None:
            return environment(source.backend.renderer_name, None, source.backend.name, source.samples)
        return environment(info.renderer, info.version, info.backend, source.samples)
    if all(hasattr(source, name) for name in ("renderer", "version", "backend")):             # a ContextInfo
        return environment(source.renderer, source.version, source.backend)
    if isinstance(source, dict):
        unknown = set(source) - set(ENVIRONMENT_KEYS)
        if unknown:
            raise ValueError(f"environment: unknown keys {sorted(unknown)} (known: {', '.join(ENVIRONMENT_KEYS)})")
        return environment(**{k: source.get(k) for k in ENVIRONMENT_KEYS})
    raise TypeError(f"environment: expected a Renderer, a ContextInfo, a dict, a tag str or None, "
                    f"got {type(source).__name__}")


def _describe(env: dict | None) -> str:
    if env is None:
        return "no environment"
    parts = [str(env[k]) for k in ENVIRONMENT_KEYS if env.get(k) not in (None, "")]
    return f"environment {env['fingerprint']}" + (f" ({', '.join(parts)})" if parts else "")


# --- baseline files ------------------------------------------------------------------------------

class _BadBaseline(Exception):
    """A baseline file that cannot be compared with: the message says which file and why."""


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOUR_TYPES = {0: "greyscale", 2: "RGB", 3: "palette", 4: "greyscale with alpha", 6: "RGBA"}


def read_baseline(path: Path):
    """(image (H, W, 3|4) uint8, environment dict or None) of an 8-bit RGB or RGBA PNG.

    Raises _BadBaseline for anything else: not a regular file, not a PNG, truncated or corrupt,
    another bit depth or colour type, more pixels than limits.MAX_IMAGE_SAMPLES.
    """
    import io
    import struct

    import numpy as np
    from PIL import Image

    from .limits import MAX_IMAGE_SAMPLES

    try:
        if not path.is_file():
            raise _BadBaseline("is not a regular file")
        data = path.read_bytes()
    except OSError as error:
        raise _BadBaseline(f"cannot be read ({error.strerror or error})") from None
    if data[:8] != _PNG_SIGNATURE or data[12:16] != b"IHDR" or len(data) < 33:
        raise _BadBaseline("is not a PNG file (no PNG signature and header)")
    width, height, depth, colour = struct.unpack(">IIBB", data[16:26])
    if depth != 8 or colour not in (2, 6):
        kind = _COLOUR_TYPES.get(colour, f"colour type {colour}")
        raise _BadBaseline(f"is {'an' if depth == 8 else 'a'} {depth}-bit {kind} PNG; baselines are 8-bit RGB or RGBA")
    if width * height > MAX_IMAGE_SAMPLES:
        raise _BadBaseline(f"is {width}x{height}, more than {MAX_IMAGE_SAMPLES} pixels")
    try:
        with Image.open(io.BytesIO(data)) as img:
            img.load()                                  # decodes every row: truncation shows here
            array = np.asarray(img).copy()
            text = dict(getattr(img, "text", {}))
    except (OSError, ValueError, SyntaxError, struct.error) as error:
        reason = " ".join(str(error).split())[:80] or type(error).__name__
        raise _BadBaseline(f"is truncated or corrupt ({reason})") from None
    env = None
    if PNG_ENVIRONMENT_KEY in text:
        try:
            env = json.loads(text[PNG_ENVIRONMENT_KEY])
        except ValueError:
            env = None
    return array, env if isinstance(env, dict) else None


def write_baseline(path: Path, image, env: dict | None) -> None:
    """Write `image` ((H, W, 3|4) uint8) as an 8-bit PNG with `env` in its metadata, atomically."""
    from PIL import Image, PngImagePlugin

    from .files import atomic_write

    info = PngImagePlugin.PngInfo()
    if env is not None:
        info.add_text(PNG_ENVIRONMENT_KEY, json.dumps(env, sort_keys=True))
    picture = Image.fromarray(image, "RGBA" if image.shape[2] == 4 else "RGB")
    atomic_write(path, lambda handle: picture.save(handle, format="PNG", pnginfo=info), "baseline")


# --- the run's state -----------------------------------------------------------------------------

class _RunState:
    """Per run: the report folder, the baselines written (so that no two tests write one file),
    the entries of every check (controller), the baseline files used."""

    def __init__(self, config):
        self.config = config
        workerinput = getattr(config, "workerinput", None)     # set in a pytest-xdist worker
        self.is_worker = workerinput is not None
        self.entries: list[dict] = []
        self.used: dict[str, set[str]] = {}                    # baseline folder -> stems checked
        self.unused: list[Path] = []
        if self.is_worker:
            report = workerinput.get("renderer_report")
            self.report_dir = None if report is None else Path(report)
            claims = workerinput.get("renderer_claims")      # None: a controller without this plugin's hook
            self._claims = None if claims is None else Path(claims)
            self._own_claims = claims is None
        else:
            report = config.getoption("renderer_report")
            self.report_dir = None if report is None else _resolve(config, report, Path())
            if self.report_dir is not None:
                _prepare_report_dir(self.report_dir)
            self._claims = None                                # made when first needed
            self._own_claims = True

    # pytest-xdist: the controller hands the report folder and the claims folder to each worker.
    @pytest.hookimpl(optionalhook=True)
    def pytest_configure_node(self, node) -> None:
        node.workerinput["renderer_report"] = None if self.report_dir is None else os.fspath(self.report_dir)
        node.workerinput["renderer_claims"] = os.fspath(self.claims())

    def claims(self) -> Path:
        """The run's folder of claims: one file per baseline written, holding the writer's node id."""
        if self._claims is None:
            self._claims = Path(tempfile.mkdtemp(prefix="renderer-claims-"))
        return self._claims

    def claim(self, path: Path, nodeid: str) -> str | None:
        """Claim `path` for writing by `nodeid`: None, or the node id that claimed it first."""
        marker = self.claims() / _short_hash(os.path.normcase(os.path.abspath(path)))
        try:
            fd = os.open(marker, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            owner = marker.read_text(encoding="utf-8", errors="replace")
            return None if owner == nodeid else owner
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(nodeid)
        return None

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_makereport(self, item, call):
        # The checks' entries travel on the test report, which pytest-xdist sends to the controller.
        outcome = yield
        entries = item.stash.get(_STASH_ENTRIES, [])
        if entries:
            outcome.get_result().renderer_images = list(entries)
            entries.clear()

    def pytest_runtest_logreport(self, report) -> None:
        if self.is_worker:
            return
        for entry in getattr(report, "renderer_images", ()):
            public = {k: v for k, v in entry.items() if not k.startswith("_")}
            self.entries.append(public)
            if entry.get("_baseline_folder"):
                self.used.setdefault(entry["_baseline_folder"], set()).add(entry["_stem"])

    @pytest.hookimpl(tryfirst=True)
    def pytest_sessionfinish(self, session) -> None:
        if self.is_worker:
            return
        if self.report_dir is not None:
            from .report import write_report

            write_report(self.report_dir, self.entries, "renderer image checks")
        if self.config.getoption("renderer_fail_unused"):
            self.unused = sorted(path for folder, stems in self.used.items()
                                 for path in Path(folder).glob("*.png") if _generic_stem(path.name) not in stems)
            if self.unused and session.exitstatus == pytest.ExitCode.OK:
                session.exitstatus = pytest.ExitCode.TESTS_FAILED

    def pytest_terminal_summary(self, terminalreporter) -> None:
        if self.is_worker or not (self.entries or self.unused):
            return
        write = terminalreporter.write_line
        terminalreporter.section("renderer image checks")
        counts = {}
        for entry in self.entries:
            counts[entry["status"]] = counts.get(entry["status"], 0) + 1
        write(", ".join(f"{n} {status}" for status, n in sorted(counts.items())))
        if self.report_dir is not None:
            write(f"report: {_shown(self.report_dir / 'index.html', self.config)}")
        if self.unused:
            write(f"{len(self.unused)} baseline(s) no check of this run used (--renderer-fail-unused):")
            for path in self.unused:
                write(f"  {_shown(path, self.config)}")

    def pytest_unconfigure(self) -> None:
        if self._own_claims and self._claims is not None:
            shutil.rmtree(self._claims, ignore_errors=True)


def _prepare_report_dir(directory: Path) -> None:
    """An empty report folder, or one holding an earlier report (whose files are removed)."""
    if directory.exists() and not directory.is_dir():
        raise pytest.UsageError(f"--renderer-report: {directory} is a file, not a folder: give a folder")
    if directory.is_dir() and any(directory.iterdir()) and not (directory / "summary.json").is_file():
        raise pytest.UsageError(f"--renderer-report: {directory} holds files but no earlier report "
                                "(summary.json): give an empty or new folder")
    shutil.rmtree(directory / "images", ignore_errors=True)
    for name in ("index.html", "summary.json"):
        (directory / name).unlink(missing_ok=True)
    (directory / "images").mkdir(parents=True, exist_ok=True)


# --- one check -----------------------------------------------------------------------------------

class _Check:
    """What both fixtures share: a test's names, its results and report images, its entries."""

    fixture = ""

    def __init__(self, request) -> None:
        self._node = request.node
        self._config = request.config
        self._state: _RunState = request.config.pluginmanager.get_plugin(PLUGIN_NAME)
        self._used: set[str] = set()

    def _stem(self, name: str | None) -> str:
        if name is None:
            return _safe_name(self._node.name)
        if not isinstance(name, str):
            raise TypeError(f"name: expected a str, got {type(name).__name__}")
        stem = name[:-4] if name.endswith(".png") else name
        if not stem or stem.startswith(".") or re.search(r"[^\w.\-\[\]]", stem) or ENV_TAG in stem:
            raise ValueError(f"name: use letters, digits and . _ - [ ] only (and no {ENV_TAG!r}), got {name!r}")
        return stem

    def _claim_name(self, name: str | None) -> str:
        stem = self._stem(name)
        if stem in self._used:
            raise ValueError(f"name: {stem!r} is already used in this test; give each "
                             f"{self.fixture} call its own name")
        self._used.add(stem)
        return stem

    def _results_dir(self, name: str | None) -> Path:
        directory = _results_root(self._config) / _safe_name(self._node.nodeid)
        return directory if name is None else directory / self._stem(name)

    def _entry(self, stem: str) -> dict:
        from .report import new_entry

        entry = new_entry(self._node.nodeid, stem, self.fixture.removeprefix("image_"))
        self._node.stash.setdefault(_STASH_ENTRIES, []).append(entry)
        return entry

    def _images(self, entry: dict, name: str | None, results: bool, **images) -> None:
        """Write the check's images (role -> array or None) to the results folder (when `results`)
        and to the report folder (when there is one), and name them in the entry."""
        from .files import save_png

        if results:
            folder = self._results_dir(name)
            folder.mkdir(parents=True, exist_ok=True)
            for role, image in images.items():
                if image is not None:
                    save_png(image, folder / f"{role}.png")
        if self._state.report_dir is not None:
            key = f"{_safe_name(self._node.nodeid)[:80]}-{_short_hash(self._node.nodeid, entry['name'])}"
            folder = self._state.report_dir / "images" / key
            folder.mkdir(parents=True, exist_ok=True)
            for role, image in images.items():
                if image is not None:
                    save_png(image, folder / f"{role}.png")
                    entry["paths"][role] = f"images/{key}/{role}.png"

    def _remove_stale(self, name: str | None) -> None:
        # Artifacts of an earlier failing run would otherwise be uploaded by CI as if this run had failed.
        results = self._results_dir(name)
        for file_name in ("actual.png", "expected.png", "diff.png"):
            (results / file_name).unlink(missing_ok=True)
        if results.is_dir() and not any(results.iterdir()):
            results.rmdir()

    def _fail_one_line(self, entry: dict, status: str, message: str):
        __tracebackhide__ = True
        message = _one_line(f"{self.fixture}: {message}")
        entry.update(status=status, message=message)
        pytest.fail(message, pytrace=False)

    def _fail_report(self, entry: dict, name: str | None, headline: str, report, actual, expected):
        """The failure of a comparison: the table, and actual, expected and diff images."""
        __tracebackhide__ = True
        from .compare import diff_image
        from .report import report_fields

        entry.update(status="failed", message=f"{headline}\n{report}", **report_fields(report))
        self._images(entry, name, True, actual=actual, expected=expected, diff=diff_image(actual, expected, report))
        results = self._results_dir(name)
        pytest.fail(f"{self.fixture}: {headline}\n{report}\n"
                    f"actual:   {results / 'actual.png'}\n"
                    f"expected: {results / 'expected.png'}\n"
                    f"diff:     {results / 'diff.png'}", pytrace=False)

    def _pass(self, entry: dict, name: str | None, report, actual, expected):
        from .compare import diff_image
        from .report import report_fields

        entry.update(status="passed", **report_fields(report))
        self._remove_stale(name)
        if self._state.report_dir is not None:
            self._images(entry, name, False, actual=actual, expected=expected,
                         diff=diff_image(actual, expected, report))
        return report


def _mismatch(expected, actual) -> str | None:
    """Why a baseline image cannot be compared with `actual` (another size or channel count), or None."""
    if expected.shape[:2] != actual.shape[:2]:
        return (f"is {expected.shape[1]}x{expected.shape[0]} but the image is "
                f"{actual.shape[1]}x{actual.shape[0]}")
    if expected.shape[2] != actual.shape[2]:
        kinds = {3: "RGB", 4: "RGBA"}
        return f"is {kinds[expected.shape[2]]} but the image is {kinds[actual.shape[2]]}"
    return None


def _tolerances(**given) -> dict:
    # None: compare's defaults (or the reference rule's), the one source.
    return {key: value for key, value in given.items() if value is not None}


class ImageBaseline(_Check):
    """The callable behind the `image_baseline` fixture, bound to one test."""

    fixture = "image_baseline"

    def __init__(self, request) -> None:
        super().__init__(request)
        folder = Path(self._config.getini(BASELINE_DIR_INI) or BASELINE_DIR)
        self._folder = folder if folder.is_absolute() else Path(request.node.path).parent / folder

    def baseline_path(self, name: str | None = None, environment: dict | None = None) -> Path:
        """`<baseline folder>/<name or test name>.png`, or with an environment its own
        `<name>.env-<fingerprint>.png`."""
        tag = "" if environment is None else f"{ENV_TAG}{environment['fingerprint']}"
        return self._folder / f"{self._stem(name)}{tag}.png"

    def __call__(self, image, name: str | None = None, *, max_abs=None, max_coverage_fraction=None,
                 max_outlier_fraction=None, min_ssim=None, flip=None, exclude=None, environment=None):
        """Compare `image` ((H, W, 3|4) uint8 array or Frame) with its baseline PNG.

        The environment (`environment_of(environment, image)`) picks the baseline: its own one
        when it exists, else the generic one. Tolerances are those of `renderer.compare.compare`
        (None: its defaults). Returns the Report when the check passes (None when a baseline was
        just written); fails the test with the Report and the paths of actual.png, expected.png
        and diff.png otherwise, and with one line for a baseline that cannot be compared with.
        """
        __tracebackhide__ = True
        from .compare import as_rgba, compare

        stem = self._claim_name(name)
        rgba = as_rgba(image, "image")
        given = getattr(image, "color", image)
        actual = given if given.shape[2] == 3 else rgba        # a baseline keeps the image's channels
        env = environment_of(environment, image)
        generic, own = self.baseline_path(name), (None if env is None else self.baseline_path(name, env))
        entry = self._entry(stem)
        entry.update(environment=env, _baseline_folder=os.fspath(self._folder), _stem=stem)
        mode = self._config.getoption("renderer_update_baselines")
        show = lambda path: _shown(path, self._config)               # noqa: E731
        update_hint = f"{UPDATE_OPTION}=failed {self._node.nodeid}"

        if self._folder.exists() and not self._folder.is_dir():
            self._fail_one_line(entry, "error", f"the baseline folder {show(self._folder)} is a file, not a "
                                                f"folder: move it away (or set {BASELINE_DIR_INI} in the ini file)")
        chosen = own if own is not None and own.exists() else (generic if generic.exists() else None)
        if mode == "all":
            targets = [generic] + ([own] if own is not None and own.exists() else [])
            return self._write(entry, name, targets, actual, env, chosen)
        if chosen is None:
            if mode is not None:                                     # missing or failed
                return self._write(entry, name, [generic], actual, env, None)
            self._images(entry, name, True, actual=actual)
            entry.update(status="missing", message=f"no baseline {show(generic)}")
            pytest.fail(f"image_baseline: no baseline {show(generic)}\n"
                        f"create it with: pytest {UPDATE_OPTION}=missing {self._node.nodeid}\n"
                        f"(this run's image: {self._results_dir(name) / 'actual.png'}); review it, then commit "
                        f"the baseline", pytrace=False)
        which = "this environment's own baseline" if chosen == own else "the generic baseline"
        entry.update(compared_with=which, baseline=show(chosen))
        try:
            expected, baseline_env = read_baseline(chosen)
            problem = _mismatch(expected, actual)
        except _BadBaseline as error:
            expected, baseline_env, problem = None, None, str(error)
        entry["baseline_environment"] = baseline_env
        if problem is not None:                          # outside the except block: no chained traceback
            if mode == "failed":
                return self._write(entry, name, [chosen], actual, env, chosen)
            self._images(entry, name, True, actual=actual, expected=expected)
            self._fail_one_line(entry, "error", f"baseline {show(chosen)} {problem}: rewrite it with "
                                                f"pytest {update_hint}")

        report = compare(actual, expected, exclude=exclude, **_tolerances(
            max_abs=max_abs, max_coverage_fraction=max_coverage_fraction,
            max_outlier_fraction=max_outlier_fraction, min_ssim=min_ssim, flip=flip))
        if report.passed:
            return self._pass(entry, name, report, rgba, as_rgba(expected, "baseline"))
        if mode == "failed":
            from .report import report_fields

            entry.update(report_fields(report))
            # A comparison that fails: this environment's own baseline, beside the generic one.
            return self._write(entry, name, [own if own is not None else chosen], actual, env, chosen)
        self._fail_report(entry, name, f"image differs from {which} {show(chosen)}"
                          + (f" ({_describe(env)})" if env is not None else ""),
                          report, rgba, as_rgba(expected, "baseline"))

    def _write(self, entry: dict, name: str | None, targets: list[Path], actual, env, previous: Path | None):
        """Write the baseline files `targets` (the update options), once per run each."""
        __tracebackhide__ = True
        show = lambda path: _shown(path, self._config)               # noqa: E731
        for target in targets:
            owner = self._state.claim(target, self._node.nodeid)
            if owner is not None:
                self._fail_one_line(entry, "error", f"baseline {show(target)} is also written by {owner} in this "
                                                    "run: give each check its own name")
        old = None
        if previous is not None:
            try:
                old, _ = read_baseline(previous)
            except _BadBaseline:
                old = None
        self._folder.mkdir(parents=True, exist_ok=True)
        for target in targets:
            write_baseline(target, actual, env)
        written = ", ".join(show(t) for t in targets)
        entry.update(status="written", message=f"wrote {written}", baseline=show(targets[0]),
                     compared_with=None if old is None else "the baseline it replaces")
        from .compare import as_rgba

        shown_old = as_rgba(old, "baseline") if old is not None and old.shape == actual.shape else None
        self._images(entry, name, False, actual=as_rgba(actual, "image"), expected=shown_old)
        warnings.warn(BaselineWrittenWarning(f"image_baseline: wrote baseline {written}"), stacklevel=3)
        return None


class ImageReference(_Check):
    """The callable behind the `image_reference` fixture, bound to one test."""

    fixture = "image_reference"

    def __call__(self, scene, width: int = 64, height: int = 48, *, name: str | None = None, backend=None,
                 shading=None, max_abs=None, max_coverage_fraction=None, max_outlier_fraction=None,
                 min_ssim=None, flip=None):
        """Render `scene` (a Scene, dict or .toml path) on the GPU and on the float64 NumPy reference
        and compare them: the reference's exclusion mask, and the tolerances of the frame's draws
        (renderer.compare.reference_tolerances) unless given. Returns the Report when they agree;
        fails the test like image_baseline otherwise (one line for a scene that cannot render)."""
        __tracebackhide__ = True
        from . import limits
        from .backends import open_backend
        from .compare import compare_with_reference
        from .errors import RendererError
        from .pipeline import Renderer

        stem = self._claim_name(name)
        entry = self._entry(stem)
        entry["compared_with"] = "the NumPy reference (float64)"
        try:
            limits.check_reference_size(width, height)
            with Renderer(width, height, backend=backend) as gpu_renderer:
                entry["environment"] = environment_of(gpu_renderer)
                prepared = gpu_renderer.prepare(scene, shading=shading)
                gpu = gpu_renderer.render_prepared(prepared)
            with open_backend("reference", width, height) as reference:
                expected = reference.render_prepared(prepared)
            problem = None
        except RendererError as error:
            problem = str(error)
        if problem is not None:                          # outside the except block: no chained traceback
            self._fail_one_line(entry, "error", problem)
        report = compare_with_reference(gpu, expected, prepared, **_tolerances(
            max_abs=max_abs, max_coverage_fraction=max_coverage_fraction,
            max_outlier_fraction=max_outlier_fraction, min_ssim=min_ssim, flip=flip))
        if report.passed:
            return self._pass(entry, name, report, gpu.color, expected.color)
        self._fail_report(entry, name, f"the GPU image differs from the NumPy reference ({_describe(entry['environment'])})",
                          report, gpu.color, expected.color)


@pytest.fixture
def image_baseline(request) -> ImageBaseline:
    """Compare a Frame or (H, W, 3|4) uint8 image with its baseline PNG in `<test dir>/baselines/`.

    Call it as `image_baseline(frame_or_array, name=None, *, max_abs=None, max_coverage_fraction=None,
    max_outlier_fraction=None, min_ssim=None, flip=None, exclude=None, environment=None)`, None
    meaning compare's defaults (max_abs 2, coverage 0.001); `name` defaults to the test's name.
    The environment's own baseline (`<name>.env-<fingerprint>.png`) is used where it exists, else
    the generic `<name>.png`. `pytest --renderer-update-baselines[=missing|failed|all]` writes them.
    """
    return ImageBaseline(request)


@pytest.fixture
def image_reference(request) -> ImageReference:
    """Render a scene on the GPU and on the NumPy reference and compare them: no stored PNG.

    Call it as `image_reference(scene, width=64, height=48, *, name=None, backend=None, shading=None,
    max_abs=None, max_coverage_fraction=None, max_outlier_fraction=None, min_ssim=None, flip=None)`.
    """
    return ImageReference(request)

"""Image comparison: coverage, per-channel error, PSNR and FLIP between two renders.

Owns `compare` (a Report with tolerances and pass/fail), `diff_image` (a heat map of
the error with coverage differences marked) and the body of `renderer compare`.
Only NumPy is imported at module level; Pillow and flip-evaluator load on first use.
"""
from __future__ import annotations

import contextlib
import io
import math
import os
import sys
from dataclasses import dataclass, field
from numbers import Real

import numpy as np

from .masks import edge_band

CHANNELS = ("R", "G", "B", "A")

# The default tolerances of every comparison (compare, `renderer compare`, the pytest plugin):
# 2 levels of 255 per channel on pixels covered in both (float32 GPU arithmetic against float64
# covers 1; one more for rounding ties), and coverage differences on 0.1 % of the pixels.
DEFAULT_MAX_ABS = 2
DEFAULT_MAX_COVERAGE_FRACTION = 0.001

# diff_image colours (RGB); chosen to stand apart from the black-red-yellow heat ramp.
EDGE_COVERAGE_COLOR = (255, 0, 255)      # magenta: coverage differs on a silhouette
OFF_EDGE_COVERAGE_COLOR = (0, 255, 255)  # cyan: coverage differs away from any edge
# A non-zero error is drawn at least this bright (of 255), so a 1-level error stays
# visible even when the scale is large.
MIN_VISIBLE_LEVEL = 64


@dataclass
class Report:
    """What `compare` found, with the tolerances it was judged against.

    Errors are in 8-bit levels (0-255). Per-channel tuples are ordered R, G, B, A and
    cover only the pixels covered in both images and outside the exclude mask.
    """

    shape: tuple[int, int]                       # (H, W)
    background: tuple[int, int, int, int]        # RGBA colour that counts as "not covered"
    n_pixels: int
    n_compared: int                              # covered on both sides, not excluded
    n_coverage_diff: int                         # covered on exactly one side
    n_coverage_diff_on_edge: int
    n_coverage_diff_off_edge: int
    max_abs_error: tuple[int, int, int, int]
    mean_abs_error: tuple[float, float, float, float]
    p999_abs_error: tuple[float, float, float, float]   # 99.9th percentile, linear interpolation
    psnr: float                                  # dB over all pixels and RGBA channels; inf if equal
    flip_mean: float | None                      # None when FLIP could not be computed
    flip_note: str                               # why FLIP is missing, else ""
    max_abs: tuple[float, float, float, float]   # tolerance per channel
    max_coverage_fraction: float
    flip: float | None                           # FLIP tolerance, None = not checked
    passed: bool
    failures: list[str]
    coverage_diff: np.ndarray = field(repr=False)   # (H, W) bool
    on_edge: np.ndarray = field(repr=False)         # (H, W) bool: expected's edge band or excluded

    @property
    def coverage_diff_fraction(self) -> float:
        return self.n_coverage_diff / self.n_pixels if self.n_pixels else 0.0

    def __bool__(self) -> bool:
        return self.passed

    def __str__(self) -> str:
        h, w = self.shape
        over_abs = any(e > lim for e, lim in zip(self.max_abs_error, self.max_abs))
        cov_fail = (self.n_coverage_diff_off_edge > 0
                    or self.n_coverage_diff > self.max_coverage_fraction * self.n_pixels)
        flip_fail = self.flip is not None and (self.flip_mean is None or self.flip_mean > self.flip)

        def row(name, value, limit="", failed=None):
            mark = "" if failed is None else ("FAIL" if failed else "ok")
            return f"{name:<22}{value:<38}{limit:<20}{mark}".rstrip()

        limit = "/".join(_fmt_num(v) for v in dict.fromkeys(self.max_abs))
        psnr = "inf" if math.isinf(self.psnr) else f"{self.psnr:.2f}"
        if self.flip_mean is None:
            flip_value = "unavailable"
        else:
            flip_value = f"{self.flip_mean:.5f}"
        rows = [
            f"image compare {w}x{h}, background RGBA {self.background}, "
            f"{self.n_compared} of {self.n_pixels} pixels compared",
            row("", "".join(f"{c:>9}" for c in CHANNELS), "limit"),
            row("max abs error", "".join(f"{v:>9d}" for v in self.max_abs_error),
                f"<= {limit}", over_abs),
            row("mean abs error", "".join(f"{v:>9.3f}" for v in self.mean_abs_error)),
            row("99.9th pct abs error", "".join(f"{v:>9.3f}" for v in self.p999_abs_error)),
            row("coverage diffs", f"{self.n_coverage_diff} ({100.0 * self.coverage_diff_fraction:.3f} %)",
                f"<= {100.0 * self.max_coverage_fraction:.3f} %", cov_fail),
            row("  on / off edges", f"{self.n_coverage_diff_on_edge} / {self.n_coverage_diff_off_edge}",
                "off edges = 0"),
            row("PSNR", f"{psnr} dB"),
            row("FLIP mean", flip_value, "not checked" if self.flip is None else f"<= {self.flip:g}",
                flip_fail if self.flip is not None else None),
            f"result: {'PASS' if self.passed else 'FAIL'}",
        ]
        rows.extend(f"  - {reason}" for reason in self.failures)
        if self.flip_mean is None and self.flip is None:
            rows.append(f"  note: FLIP {self.flip_note}")
        return "\n".join(rows)


def _fmt_num(value: float) -> str:
    return f"{value:g}"


def as_rgba(image, name: str) -> np.ndarray:
    """An (H, W, 4) uint8 view of `image`: an array, or anything with `.color` (a Frame).

    (H, W, 3) uint8 input gets alpha 255. Raises TypeError/ValueError naming `name`.
    """
    array = getattr(image, "color", image)
    if not isinstance(array, np.ndarray):
        raise TypeError(f"{name}: expected an (H, W, 4) uint8 array or a Frame, "
                        f"got {type(image).__name__}")
    if array.dtype != np.uint8:
        raise TypeError(f"{name}: expected dtype uint8, got {array.dtype}")
    if array.ndim != 3 or array.shape[2] not in (3, 4) or array.shape[0] == 0 or array.shape[1] == 0:
        raise ValueError(f"{name}: expected shape (H, W, 4) with H, W > 0, got {array.shape}")
    if array.shape[2] == 3:
        alpha = np.full(array.shape[:2] + (1,), 255, np.uint8)
        array = np.concatenate([array, alpha], axis=2)
    return array


def border_background(image: np.ndarray) -> tuple[int, int, int, int]:
    """The most common RGBA colour on the outermost ring of pixels of an (H, W, 4) image.

    Ties go to the numerically smallest colour (packed as big-endian RGBA), so the
    choice is deterministic.
    """
    ring = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]], axis=0)
    packed = ring.astype(np.uint32)
    packed = (packed[:, 0] << 24) | (packed[:, 1] << 16) | (packed[:, 2] << 8) | packed[:, 3]
    values, counts = np.unique(packed, return_counts=True)
    best = int(values[np.argmax(counts)])
    return ((best >> 24) & 255, (best >> 16) & 255, (best >> 8) & 255, best & 255)


def _check_tolerances(max_abs, max_coverage_fraction, flip) -> tuple[tuple[float, ...], float, float | None]:
    if isinstance(max_abs, Real) and not isinstance(max_abs, bool):
        limits = (float(max_abs),) * 4
    else:
        try:
            limits = tuple(float(v) for v in max_abs)
        except TypeError:
            raise TypeError(f"max_abs: expected a number or 4 numbers (RGBA), got {max_abs!r}") from None
        if len(limits) != 4:
            raise ValueError(f"max_abs: expected a number or 4 numbers (RGBA), got {max_abs!r}")
    if any(not (v >= 0.0) for v in limits):
        raise ValueError(f"max_abs: must be >= 0, got {max_abs!r}")
    if isinstance(max_coverage_fraction, bool) or not isinstance(max_coverage_fraction, Real):
        raise TypeError(f"max_coverage_fraction: expected a number, got {max_coverage_fraction!r}")
    if not 0.0 <= max_coverage_fraction <= 1.0:
        raise ValueError(f"max_coverage_fraction: must be in [0, 1], got {max_coverage_fraction!r}")
    if flip is not None:
        if isinstance(flip, bool) or not isinstance(flip, Real):
            raise TypeError(f"flip: expected a number or None, got {flip!r}")
        if not flip >= 0.0:
            raise ValueError(f"flip: must be >= 0, got {flip!r}")
        flip = float(flip)
    return limits, float(max_coverage_fraction), flip


def flip_mean_error(actual: np.ndarray, expected: np.ndarray) -> tuple[float | None, str]:
    """Mean LDR-FLIP error of the RGB channels (alpha is ignored; inputs read as sRGB).

    Returns (mean, "") or (None, reason) when the flip-evaluator package is missing.
    """
    try:
        import flip_evaluator
    except ImportError:
        return None, "unavailable: flip-evaluator is not installed (pip install 'renderer[flip]')"
    reference = expected[..., :3].astype(np.float32) / 255.0
    test = actual[..., :3].astype(np.float32) / 255.0
    _, mean, _ = flip_evaluator.evaluate(reference, test, "LDR", applyMagma=False)
    return float(mean), ""


def compare(actual, expected, *, max_abs=DEFAULT_MAX_ABS, max_coverage_fraction=DEFAULT_MAX_COVERAGE_FRACTION, flip=None,
            exclude=None, background=None) -> Report:
    """Compare two (H, W, 4) uint8 images (or Frames) and judge them against tolerances.

    Coverage rule: a pixel is covered where any RGBA channel differs from `background`;
    when `background` is None it is the most common colour on the border ring of
    `expected` (see `border_background`), and the same colour is used for both images.
    A coverage difference (covered on one side only) is "on an edge" when it lies within
    one pixel of a coverage boundary of `expected` (`edge_band`) or inside `exclude`.
    That band holds every pixel a silhouette moved by up to one pixel, either way, can
    flip; a boundary only `actual` has (a crack inside a surface, a stray blob) does
    not count, so such differences are off edges and fail.

    Passes when
      - every channel's max abs error (8-bit levels) on pixels covered on both sides
        and outside `exclude` is <= `max_abs` (a number, or 4 numbers for R, G, B, A);
      - no coverage difference lies off an edge, and the coverage differences are at
        most `max_coverage_fraction` of all pixels;
      - the FLIP mean error is <= `flip`, when `flip` is given (FLIP is computed on RGB
        whenever flip-evaluator is installed; a missing package fails only a FLIP limit).
    `exclude`: optional (H, W) bool mask, e.g. the reference renderer's silhouette pixels.
    """
    actual = as_rgba(actual, "actual")
    expected = as_rgba(expected, "expected")
    if actual.shape != expected.shape:
        raise ValueError(f"actual: shape {actual.shape} differs from expected {expected.shape}")
    limits, max_coverage_fraction, flip = _check_tolerances(max_abs, max_coverage_fraction, flip)
    h, w = expected.shape[:2]
    exclude = _exclude_mask(exclude, h, w)
    bg = border_background(expected) if background is None else _background(background)

    bg_array = np.asarray(bg, np.uint8)
    covered_a = np.any(actual != bg_array, axis=2)
    covered_e = np.any(expected != bg_array, axis=2)
    coverage_diff = covered_a != covered_e
    # Only expected's boundary: with actual's too, a one-pixel crack would make its own
    # boundary and excuse itself.
    on_edge = edge_band(covered_e) | exclude
    n_diff = int(coverage_diff.sum())
    n_on_edge = int((coverage_diff & on_edge).sum())

    compared = covered_a & covered_e & ~exclude
    error = np.abs(actual.astype(np.int16) - expected.astype(np.int16))
    max_err, mean_err, p999 = _error_statistics(error[compared])
    psnr, flip_mean, flip_note = _image_metrics(actual, expected, error)
    failures = _failures(max_err, limits, n_diff, n_on_edge, max_coverage_fraction, h * w,
                         flip, flip_mean, flip_note)
    return Report(
        shape=(h, w), background=bg, n_pixels=h * w, n_compared=int(compared.sum()),
        n_coverage_diff=n_diff, n_coverage_diff_on_edge=n_on_edge,
        n_coverage_diff_off_edge=n_diff - n_on_edge,
        max_abs_error=max_err, mean_abs_error=mean_err, p999_abs_error=p999,
        psnr=psnr, flip_mean=flip_mean, flip_note=flip_note,
        max_abs=limits, max_coverage_fraction=max_coverage_fraction, flip=flip,
        passed=not failures, failures=failures,
        coverage_diff=coverage_diff, on_edge=on_edge,
    )


def _exclude_mask(exclude, h: int, w: int) -> np.ndarray:
    if exclude is None:
        return np.zeros((h, w), bool)
    exclude = np.asarray(exclude)
    if exclude.shape != (h, w) or exclude.dtype != np.bool_:
        raise ValueError(f"exclude: expected an ({h}, {w}) bool mask, got {exclude.shape} {exclude.dtype}")
    return exclude


def _background(background) -> tuple[int, int, int, int]:
    bg = tuple(int(v) for v in np.asarray(background).ravel())
    if len(bg) != 4 or any(not 0 <= v <= 255 for v in bg):
        raise ValueError(f"background: expected 4 values in [0, 255] (RGBA), got {background!r}")
    return bg


def _error_statistics(values: np.ndarray):
    """Per-channel max, mean and 99.9th percentile of (N, 4) absolute errors (zeros for N = 0)."""
    if not values.shape[0]:
        return (0, 0, 0, 0), (0.0,) * 4, (0.0,) * 4
    return (tuple(int(v) for v in values.max(axis=0)),
            tuple(float(v) for v in values.mean(axis=0, dtype=np.float64)),
            tuple(float(v) for v in np.percentile(values, 99.9, axis=0)))


def _image_metrics(actual: np.ndarray, expected: np.ndarray, error: np.ndarray):
    """(PSNR over every pixel and channel, FLIP mean or None, FLIP note)."""
    mse = float(np.mean(np.square(error, dtype=np.float64)))
    psnr = math.inf if mse == 0.0 else 10.0 * math.log10(255.0 ** 2 / mse)
    if mse == 0.0 and flip_available():
        # FLIP of identical images is 0 by definition; skipping it saves ~0.4 s at 640 x 480.
        # Only with flip-evaluator installed: without it no FLIP figure is reported at all.
        return psnr, 0.0, ""
    return (psnr, *flip_mean_error(actual, expected))


def _failures(max_err, limits, n_diff: int, n_on_edge: int, max_coverage_fraction: float, n_pixels: int,
              flip, flip_mean, flip_note) -> list[str]:
    """One line per tolerance the comparison exceeds."""
    failures = []
    over = [f"{c} {e} > {lim:g}" for c, e, lim in zip(CHANNELS, max_err, limits) if e > lim]
    if over:
        failures.append("max abs error over tolerance: " + ", ".join(over))
    if n_diff - n_on_edge:
        failures.append(f"{n_diff - n_on_edge} coverage differences off edges")
    if n_diff > max_coverage_fraction * n_pixels:
        failures.append(f"coverage differences {n_diff} / {n_pixels} pixels "
                        f"({100.0 * n_diff / n_pixels:.3f} %) > {100.0 * max_coverage_fraction:.3f} %")
    if flip is not None:
        if flip_mean is None:
            failures.append(f"FLIP limit {flip:g} given but FLIP is {flip_note}")
        elif flip_mean > flip:
            failures.append(f"FLIP mean {flip_mean:.5f} > {flip:g}")
    return failures


def diff_image(actual, expected, report_or_none: Report | None = None,
               scale: float | None = None) -> np.ndarray:
    """A heat map of the error, (H, W, 4) uint8 RGBA with alpha 255.

    Each pixel's largest channel error e (8-bit levels) maps through black (0) to red
    (e = scale / 2) to yellow (e >= scale); any non-zero error is at least
    MIN_VISIBLE_LEVEL red. `scale` defaults to twice the report's largest max_abs
    tolerance (4 without a report: twice the default tolerance of 2), so the tolerance
    itself is pure red and anything yellowish is over it. Pixels whose coverage differs
    are drawn magenta when on an edge and cyan when off every edge. Without a report,
    `compare` with default settings decides coverage.
    """
    actual = as_rgba(actual, "actual")
    expected = as_rgba(expected, "expected")
    report = compare(actual, expected) if report_or_none is None else report_or_none
    if actual.shape != expected.shape or report.shape != expected.shape[:2]:
        raise ValueError(f"actual: shape {actual.shape}, expected {expected.shape} and "
                         f"report {report.shape} must agree")
    if scale is None:
        scale = 2.0 * max(max(report.max_abs), 1.0)
    elif not scale > 0:
        raise ValueError(f"scale: must be > 0, got {scale!r}")

    error = np.abs(actual.astype(np.int16) - expected.astype(np.int16)).max(axis=2)
    t = np.clip(error / float(scale), 0.0, 1.0)
    red = np.clip(2.0 * t, 0.0, 1.0) * 255.0
    red = np.where(error > 0, np.maximum(red, MIN_VISIBLE_LEVEL), 0.0)
    green = np.clip(2.0 * t - 1.0, 0.0, 1.0) * 255.0
    out = np.zeros(expected.shape, np.uint8)
    out[..., 0] = np.rint(red)
    out[..., 1] = np.rint(green)
    out[..., 3] = 255
    edge = report.coverage_diff & report.on_edge
    off_edge = report.coverage_diff & ~report.on_edge
    out[edge, :3] = EDGE_COVERAGE_COLOR
    out[off_edge, :3] = OFF_EDGE_COVERAGE_COLOR
    return out


def _load(path, role: str) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    from renderer.errors import RendererError
    from renderer.inputs import read_regular, show_path

    field = f"{role} image {show_path(path)}"
    data = read_regular(path, field, error=RendererError, named=True)   # no FIFO can block the read
    try:
        with Image.open(io.BytesIO(data)) as img:
            return np.asarray(img.convert("RGBA")).copy()
    except UnidentifiedImageError:
        raise RendererError(f"{field}: cannot read as PNG (not an image format Pillow knows)") from None
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        reason = " ".join(str(exc).split())[:80]
        raise RendererError(f"{field}: cannot read as PNG ({reason})") from None


def flip_available() -> bool:
    """Whether flip-evaluator can be imported (the `renderer[flip]` extra)."""
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return False
    return True


def run_compare_command(a_path, b_path, max_abs=DEFAULT_MAX_ABS, flip=None, diff_path=None) -> int:
    """`renderer compare A.png B.png`: A is the image under test, B the expected one.

    Prints the Report, writes the diff image to `diff_path` (atomically) when given,
    and returns 0 on pass, 1 on fail (images of different sizes fail). Raises
    RendererError (one line) for a missing or unreadable file, a bad tolerance, a FLIP
    limit without flip-evaluator installed, or an unwritable diff path; all of these are
    found before the report is printed.
    """
    from renderer.errors import RendererError
    from renderer.files import claim, encode_image, image_format

    if isinstance(max_abs, bool) or not isinstance(max_abs, Real) or not max_abs >= 0:
        raise RendererError(f"--max-abs: must be a number >= 0, got {max_abs!r}")
    if flip is not None and (isinstance(flip, bool) or not isinstance(flip, Real) or not flip >= 0):
        raise RendererError(f"--flip: must be a number >= 0, got {flip!r}")
    if flip is not None and not flip_available():
        raise RendererError("--flip: FLIP needs the flip-evaluator package: "
                            "pip install 'renderer[flip]'")
    diff_type = image_format(diff_path, "--diff") if diff_path is not None else None
    with contextlib.ExitStack() as stack:
        diff = claim(stack, diff_path, "--diff") if diff_path is not None else None
        actual = _load(a_path, "A")
        expected = _load(b_path, "B")
        out = sys.stderr if diff is not None and diff.stdout else sys.stdout
        if actual.shape != expected.shape:
            print(f"image compare: size mismatch: A {os.fspath(a_path)} is "
                  f"{actual.shape[1]}x{actual.shape[0]}, B {os.fspath(b_path)} is "
                  f"{expected.shape[1]}x{expected.shape[0]}\nresult: FAIL\n  - sizes differ"
                  + ("; no diff image written" if diff is not None else ""), file=out)
            return 1
        report = compare(actual, expected, max_abs=max_abs, flip=flip)
        print(report, file=out)
        if diff is not None:
            image = diff_image(actual, expected, report)
            diff.commit(lambda handle: encode_image(image, handle, diff_type))
            print(f"diff image written to {os.fspath(diff_path)}", file=out)
    return 0 if report.passed else 1

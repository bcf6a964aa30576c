"""Image comparison: coverage, per-channel error, PSNR, SSIM and FLIP between two renders.

Owns `compare` (a Report with tolerances and pass/fail), `diff_image` (a heat map of
the error with coverage differences marked), SSIM, and the tolerances of a GPU frame
against the NumPy reference (`reference_tolerances`, `compare_with_reference`).
Only NumPy is imported at module level; Pillow and flip-evaluator load on first use.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from numbers import Real

import numpy as np

from .masks import edge_band

CHANNELS = ("R", "G", "B", "A")

from .tolerances import (DEFAULT_MAX_ABS, DEFAULT_MAX_COVERAGE_FRACTION, DEFAULT_MAX_OUTLIER_FRACTION,  # noqa: F401
                         TEXTURE_TOLERANCES)

# What the coverage figure counts, in one sentence (the table, the report page, docs/ci.md).
COVERAGE_SENTENCE = ("coverage: the fraction of pixels that show the background colour in one image "
                     "but not in the other (a silhouette moved, a hole, a missing or extra object); "
                     "those within one pixel of the expected image's silhouette may differ up to the "
                     "limit, any other fails.")

# SSIM as scikit-image's structural_similarity computes it by default (Wang et al. 2004 with a
# 7 x 7 uniform window, sample covariance, K1 = 0.01, K2 = 0.03, data range 255).
SSIM_WINDOW = 7
SSIM_K1, SSIM_K2 = 0.01, 0.03

# diff_image colours (RGB); chosen to stand apart from the black-red-yellow heat ramp.
EDGE_COVERAGE_COLOR = (255, 0, 255)      # magenta: coverage differs on a silhouette
OFF_EDGE_COVERAGE_COLOR = (0, 255, 255)  # cyan: coverage differs away from any edge
EXCLUDED_COLOR = (40, 80, 255)           # blue: differs inside `exclude` (not judged)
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
    n_over_max_abs: int = 0                      # compared pixels with a channel over its max_abs
    max_outlier_fraction: float = DEFAULT_MAX_OUTLIER_FRACTION   # of n_compared, allowed over max_abs
    ssim: float | None = None                    # mean SSIM of R, G, B; None below a 7 x 7 image
    ssim_channels: tuple[float, float, float, float] | None = None   # SSIM of R, G, B, A
    min_ssim: float | None = None                # SSIM tolerance, None = not checked
    excluded: np.ndarray | None = field(default=None, repr=False)   # (H, W) bool: `exclude`

    @property
    def coverage_diff_fraction(self) -> float:
        return self.n_coverage_diff / self.n_pixels if self.n_pixels else 0.0

    def metrics(self) -> dict:
        """The figures as JSON values: max_abs (largest channel error, levels of 255), coverage
        (coverage_diff_fraction), psnr (dB; None for identical images, whose PSNR is infinite),
        ssim (None below 7 x 7 pixels) and, where flip-evaluator is installed, flip (mean)."""
        metrics = {"max_abs": max(self.max_abs_error), "coverage": self.coverage_diff_fraction,
                   "psnr": None if math.isinf(self.psnr) else self.psnr, "ssim": self.ssim}
        if self.flip_mean is not None:
            metrics["flip"] = self.flip_mean
        return metrics

    def checks(self) -> dict:
        """Per tolerance whether it held: max_abs, coverage, ssim and flip (None: not checked)."""
        return {
            "max_abs": self.n_over_max_abs <= self.max_outlier_fraction * self.n_compared,
            "coverage": (self.n_coverage_diff_off_edge == 0
                         and self.n_coverage_diff <= self.max_coverage_fraction * self.n_pixels),
            "ssim": None if self.min_ssim is None else self.ssim is not None and self.ssim >= self.min_ssim,
            "flip": None if self.flip is None else self.flip_mean is not None and self.flip_mean <= self.flip,
        }

    def tolerances(self) -> dict:
        """The limits it was judged against, as JSON values (None: not checked)."""
        return {"max_abs": list(self.max_abs), "max_outlier_fraction": self.max_outlier_fraction,
                "max_coverage_fraction": self.max_coverage_fraction, "min_ssim": self.min_ssim,
                "flip": self.flip}

    def __bool__(self) -> bool:
        return self.passed

    def __str__(self) -> str:
        h, w = self.shape
        checks = self.checks()
        over_abs, cov_fail = not checks["max_abs"], not checks["coverage"]
        ssim_fail, flip_fail = checks["ssim"] is False, checks["flip"] is False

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
                f"<= {limit}", over_abs if not self.max_outlier_fraction else None),
            row("mean abs error", "".join(f"{v:>9.3f}" for v in self.mean_abs_error)),
            row("99.9th pct abs error", "".join(f"{v:>9.3f}" for v in self.p999_abs_error)),
            *([row("  pixels over max abs", f"{self.n_over_max_abs} ({100.0 * self.n_over_max_abs / max(self.n_compared, 1):.3f} %)",
                   f"<= {100.0 * self.max_outlier_fraction:.3f} %", over_abs)] if self.max_outlier_fraction else []),
            row("coverage diffs", f"{self.n_coverage_diff} ({100.0 * self.coverage_diff_fraction:.3f} %)",
                f"<= {100.0 * self.max_coverage_fraction:.3f} %", cov_fail),
            row("  on / off edges", f"{self.n_coverage_diff_on_edge} / {self.n_coverage_diff_off_edge}",
                "off edges = 0"),
            row("PSNR", f"{psnr} dB"),
            row("SSIM", "unavailable (under 7 x 7 pixels)" if self.ssim_channels is None else
                "".join(f"{v:>9.4f}" for v in self.ssim_channels)),
            *([row("  mean of R, G, B", f"{self.ssim:.4f}",
                   "not checked" if self.min_ssim is None else f">= {self.min_ssim:g}",
                   ssim_fail if self.min_ssim is not None else None)] if self.ssim is not None else []),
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


def _fraction(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise TypeError(f"{name}: expected a number, got {value!r}")
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name}: must be in [0, 1], got {value!r}")
    return float(value)


def _check_tolerances(max_abs, max_coverage_fraction, max_outlier_fraction, flip, min_ssim):
    """(limits per channel, coverage fraction, outlier fraction, flip or None, min_ssim or None)."""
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
    max_coverage_fraction = _fraction(max_coverage_fraction, "max_coverage_fraction")
    max_outlier_fraction = _fraction(max_outlier_fraction, "max_outlier_fraction")
    if flip is not None:
        if isinstance(flip, bool) or not isinstance(flip, Real):
            raise TypeError(f"flip: expected a number or None, got {flip!r}")
        if not flip >= 0.0:
            raise ValueError(f"flip: must be >= 0, got {flip!r}")
        flip = float(flip)
    if min_ssim is not None:
        if isinstance(min_ssim, bool) or not isinstance(min_ssim, Real):
            raise TypeError(f"min_ssim: expected a number or None, got {min_ssim!r}")
        if not -1.0 <= min_ssim <= 1.0:
            raise ValueError(f"min_ssim: must be in [-1, 1] (SSIM's range), got {min_ssim!r}")
        min_ssim = float(min_ssim)
    return limits, max_coverage_fraction, max_outlier_fraction, flip, min_ssim


def _window_sums(values: np.ndarray, k: int) -> np.ndarray:
    """Sums over every k x k window lying inside an (H, W, C) integer array: (H-k+1, W-k+1, C)."""
    h, w = values.shape[:2]
    rows = values[: h - k + 1].copy()
    for i in range(1, k):
        rows += values[i: h - k + 1 + i]
    sums = rows[:, : w - k + 1].copy()
    for j in range(1, k):
        sums += rows[:, j: w - k + 1 + j]
    return sums


def ssim(actual, expected) -> tuple[float, ...] | None:
    """SSIM of each channel of two (H, W, C) uint8 images, or None when H or W is below 7.

    scikit-image's `structural_similarity(a, b, channel_axis=-1, data_range=255)` with its
    defaults, channel by channel: a 7 x 7 uniform window, sample (co)variances (n / (n - 1)),
    C1 = (0.01 * 255)^2, C2 = (0.03 * 255)^2, the mean over the windows that lie inside the
    image. The window sums are exact integers (int64), so only the final formula rounds.
    """
    h, w = expected.shape[:2]
    k = SSIM_WINDOW
    if h < k or w < k:
        return None
    x = actual.astype(np.int64)
    y = expected.astype(np.int64)
    n = k * k
    sums = [_window_sums(q, k) for q in (x, y, x * x, y * y, x * y)]
    ux, uy, uxx, uyy, uxy = (total / n for total in sums)
    norm = n / (n - 1)
    vx, vy, vxy = norm * (uxx - ux * ux), norm * (uyy - uy * uy), norm * (uxy - ux * uy)
    c1, c2 = (SSIM_K1 * 255.0) ** 2, (SSIM_K2 * 255.0) ** 2
    s = (2 * ux * uy + c1) * (2 * vxy + c2) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))
    return tuple(float(v) for v in s.mean(axis=(0, 1), dtype=np.float64))


def reference_tolerances(prepared) -> dict:
    """compare()'s tolerances for a GPU frame against the NumPy reference of `prepared`.

    `prepared` is a PreparedFrame (read for its draws' materials only). Untextured draws:
    max_abs = DEFAULT_MAX_ABS on every compared pixel; a textured draw brings its filter's row
    of TEXTURE_TOLERANCES. The frame takes the loosest rule of its draws. Returns keyword
    arguments of `compare`: max_abs and max_outlier_fraction.
    """
    max_abs, outliers = DEFAULT_MAX_ABS, DEFAULT_MAX_OUTLIER_FRACTION
    for draw in prepared.draws:
        if draw.material.texture is not None:
            limit, fraction = TEXTURE_TOLERANCES[draw.material.texture_filter]
            max_abs, outliers = max(max_abs, limit), max(outliers, fraction)
    return {"max_abs": max_abs, "max_outlier_fraction": outliers}


def compare_with_reference(gpu, reference_frame, prepared, **tolerances) -> Report:
    """A GPU Frame against the reference's Frame of the same `prepared`, as `renderer check` and
    the `image_reference` fixture judge it: the reference's exclusion mask (`edge_mask`), the
    prepared background colour, `reference_tolerances(prepared)`; `tolerances` (compare's
    keywords) override those, None meaning the rule's value."""
    from .shading import to_unorm8

    options = reference_tolerances(prepared)
    options.update({key: value for key, value in tolerances.items() if value is not None})
    background = tuple(int(v) for v in to_unorm8(prepared.output_background()))
    return compare(gpu, reference_frame, exclude=reference_frame.edge_mask, background=background, **options)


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


def compare(actual, expected, *, max_abs=DEFAULT_MAX_ABS, max_coverage_fraction=DEFAULT_MAX_COVERAGE_FRACTION,
            max_outlier_fraction=DEFAULT_MAX_OUTLIER_FRACTION, min_ssim=None, flip=None,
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
      - on pixels covered on both sides and outside `exclude`, every channel's abs error
        (8-bit levels) is <= `max_abs` (a number, or 4 numbers for R, G, B, A), except on
        at most `max_outlier_fraction` of those pixels (default 0: none);
      - no coverage difference lies off an edge, and the coverage differences are at
        most `max_coverage_fraction` of all pixels;
      - the mean SSIM of R, G, B (`ssim`, over the whole image) is >= `min_ssim`, when given;
      - the FLIP mean error is <= `flip`, when `flip` is given (FLIP is computed on RGB
        whenever flip-evaluator is installed; a missing package fails only a FLIP limit).
    `exclude`: optional (H, W) bool mask, e.g. the reference renderer's silhouette pixels.
    """
    actual = as_rgba(actual, "actual")
    expected = as_rgba(expected, "expected")
    if actual.shape != expected.shape:
        raise ValueError(f"actual: shape {actual.shape} differs from expected {expected.shape}")
    limits, max_coverage_fraction, max_outlier_fraction, flip, min_ssim = _check_tolerances(
        max_abs, max_coverage_fraction, max_outlier_fraction, flip, min_ssim)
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
    compared_error = error[compared]
    n_over = int(np.any(compared_error > np.asarray(limits), axis=1).sum())
    max_err, mean_err, p999 = _error_statistics(compared_error)
    psnr, flip_mean, flip_note = _image_metrics(actual, expected, error)
    identical = math.isinf(psnr) and min(h, w) >= SSIM_WINDOW     # SSIM 1 by its formula, not computed
    channels = (1.0,) * 4 if identical else ssim(actual, expected)
    mean_ssim = None if channels is None else sum(channels[:3]) / 3.0
    report = Report(
        shape=(h, w), background=bg, n_pixels=h * w, n_compared=int(compared.sum()),
        n_coverage_diff=n_diff, n_coverage_diff_on_edge=n_on_edge,
        n_coverage_diff_off_edge=n_diff - n_on_edge,
        max_abs_error=max_err, mean_abs_error=mean_err, p999_abs_error=p999,
        psnr=psnr, flip_mean=flip_mean, flip_note=flip_note,
        max_abs=limits, max_coverage_fraction=max_coverage_fraction, flip=flip,
        passed=False, failures=[], coverage_diff=coverage_diff, on_edge=on_edge, excluded=exclude,
        n_over_max_abs=n_over, max_outlier_fraction=max_outlier_fraction,
        ssim=mean_ssim, ssim_channels=channels, min_ssim=min_ssim,
    )
    report.failures = _failures(report, border_background(actual))
    report.passed = not report.failures
    return report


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


def _failures(report: Report, actual_border: tuple[int, int, int, int]) -> list[str]:
    """One line per tolerance the comparison exceeds."""
    r = report
    failures = []
    over = [f"{c} {e} > {lim:g}" for c, e, lim in zip(CHANNELS, r.max_abs_error, r.max_abs) if e > lim]
    if r.n_over_max_abs > r.max_outlier_fraction * r.n_compared:
        if r.max_outlier_fraction:
            failures.append(f"{r.n_over_max_abs} of {r.n_compared} compared pixels "
                            f"({100.0 * r.n_over_max_abs / r.n_compared:.3f} %) over max abs error, more than "
                            f"the {100.0 * r.max_outlier_fraction:.3f} % allowed: " + ", ".join(over))
        else:
            failures.append("max abs error over tolerance: " + ", ".join(over))
    n_diff = r.n_coverage_diff
    coverage = []
    if r.n_coverage_diff_off_edge:
        coverage.append(f"{r.n_coverage_diff_off_edge} coverage differences off edges "
                        f"(pixels that show the background RGBA {r.background} in one image only)")
    if n_diff > r.max_coverage_fraction * r.n_pixels:
        coverage.append(f"coverage differences {n_diff} / {r.n_pixels} pixels "
                        f"({100.0 * n_diff / r.n_pixels:.3f} %) > {100.0 * r.max_coverage_fraction:.3f} %")
    if coverage and actual_border != r.background:
        # The case that reads worst without it: a changed background makes every background
        # pixel "covered" in one image only, whatever max_abs allows.
        coverage.append(f"the background differs: the actual image's border is mostly RGBA {actual_border}, "
                        f"the expected's RGBA {r.background}")
    failures += coverage
    if r.min_ssim is not None:
        if r.ssim is None:
            failures.append(f"SSIM limit {r.min_ssim:g} given but SSIM needs at least 7 x 7 pixels")
        elif r.ssim < r.min_ssim:
            failures.append(f"SSIM {r.ssim:.4f} < {r.min_ssim:g}")
    if r.flip is not None:
        if r.flip_mean is None:
            failures.append(f"FLIP limit {r.flip:g} given but FLIP is {r.flip_note}")
        elif r.flip_mean > r.flip:
            failures.append(f"FLIP mean {r.flip_mean:.5f} > {r.flip:g}")
    return failures


def diff_image(actual, expected, report_or_none: Report | None = None,
               scale: float | None = None) -> np.ndarray:
    """A heat map of the error, (H, W, 4) uint8 RGBA with alpha 255.

    Each pixel's largest channel error e (8-bit levels) maps through black (0) to red
    (e = scale / 2) to yellow (e >= scale); any non-zero error is at least
    MIN_VISIBLE_LEVEL red. `scale` defaults to twice the report's largest max_abs
    tolerance (4 without a report: twice the default tolerance of 2), so the tolerance
    itself is pure red and anything yellowish is over it. Pixels that differ inside the
    report's `exclude` mask (not judged) are blue; pixels whose coverage differs are drawn
    magenta when on an edge and cyan when off every edge. Without a report,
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
    if report.excluded is not None:
        out[report.excluded & (error > 0), :3] = EXCLUDED_COLOR
    out[edge, :3] = EDGE_COVERAGE_COLOR
    out[off_edge, :3] = OFF_EDGE_COVERAGE_COLOR
    return out


def flip_available() -> bool:
    """Whether flip-evaluator can be imported (the `renderer[flip]` extra)."""
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        return False
    return True

"""Tests for renderer.compare: metrics against closed forms, coverage classification,
diff image colours, SSIM against closed forms and scikit-image, the reference rule, and the
`renderer compare` command body (its table, --json and --html)."""
from __future__ import annotations

import dataclasses
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from renderer import compare as cmp
from renderer.compare import compare, diff_image
from renderer.report import run_compare_command
from renderer.errors import RendererError
from renderer.frame import Frame
from renderer.files import load_png, save_png

BG = (10, 20, 30, 255)


def canvas(h=40, w=50, bg=BG) -> np.ndarray:
    image = np.empty((h, w, 4), np.uint8)
    image[...] = bg
    return image


def square_scene(h=40, w=50, rect=(10, 20, 12, 30), color=(200, 120, 60, 255)) -> np.ndarray:
    """A background canvas with one filled rectangle rows [r0, r1), cols [c0, c1)."""
    image = canvas(h, w)
    r0, r1, c0, c1 = rect
    image[r0:r1, c0:c1] = color
    return image


def textured_scene(seed=1, h=48, w=64) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = canvas(h, w)
    image[8:40, 8:56, :3] = rng.integers(0, 256, (32, 48, 3), dtype=np.uint8)
    image[8:40, 8:56, 3] = 255
    return image


# --- metrics ----------------------------------------------------------------------

def test_identical_images_pass_with_zero_error():
    image = textured_scene()
    report = compare(image, image.copy())
    assert report.passed and report.failures == []
    assert report.max_abs_error == (0, 0, 0, 0)
    assert report.mean_abs_error == (0.0, 0.0, 0.0, 0.0)
    assert report.p999_abs_error == (0.0, 0.0, 0.0, 0.0)
    assert report.n_coverage_diff == 0
    assert math.isinf(report.psnr)
    assert report.n_compared == 32 * 48
    assert report.background == BG
    assert "PASS" in str(report)


def test_frame_input_is_accepted():
    image = textured_scene()
    report = compare(Frame(color=image), Frame(color=image.copy()))
    assert report.passed


def test_single_channel_offset_gives_exact_max_and_mean():
    expected = square_scene()
    actual = expected.copy()
    # +3 on green of the left half of the square, +1 on the right half: 10 x 18 pixels.
    actual[10:20, 12:21, 1] += 3
    actual[10:20, 21:30, 1] += 1
    report = compare(actual, expected, max_abs=3)
    assert report.max_abs_error == (0, 3, 0, 0)
    n = 10 * 18
    assert report.n_compared == n
    assert report.mean_abs_error[1] == pytest.approx((90 * 3 + 90 * 1) / n, abs=1e-12)
    assert report.mean_abs_error[0] == report.mean_abs_error[2] == report.mean_abs_error[3] == 0.0
    # 99.9th percentile of 90 ones and 90 threes with linear interpolation:
    # rank 0.999 * 179 = 178.821 lies between two 3s.
    assert report.p999_abs_error[1] == 3.0
    assert report.passed
    failing = compare(actual, expected, max_abs=2)
    assert not failing.passed
    assert any("G 3 > 2" in reason for reason in failing.failures)


def test_percentile_interpolates_between_sorted_errors():
    expected = canvas(10, 100, bg=(0, 0, 0, 255))
    expected[:, :, 0] = 100            # every pixel covered
    actual = expected.copy()
    actual[0, :2, 0] += 50             # 2 of 1000 pixels differ by 50
    report = compare(actual, expected, max_abs=255, background=(0, 0, 0, 0))
    # Sorted errors: 998 zeros then two 50s; rank 0.999 * 999 = 998.001 lies between
    # indices 998 and 999, both 50.
    assert report.p999_abs_error[0] == 50.0
    actual[0, 1, 0] = 100              # now only one differs: rank 998.001 between 0 and 50
    report = compare(actual, expected, max_abs=255, background=(0, 0, 0, 0))
    assert report.p999_abs_error[0] == pytest.approx(0.001 * 50.0, abs=1e-9)


def test_per_channel_tolerance_sequence():
    expected = square_scene()
    actual = expected.copy()
    actual[10:20, 12:30, 3] -= 40      # alpha differs only
    assert not compare(actual, expected).passed
    assert compare(actual, expected, max_abs=(2, 2, 2, 40)).passed


def test_psnr_matches_closed_form():
    rng = np.random.default_rng(7)
    expected = rng.integers(0, 256, (30, 40, 4), dtype=np.uint8)
    actual = np.clip(expected.astype(int) + rng.integers(-9, 10, expected.shape), 0, 255).astype(np.uint8)
    diff = actual.astype(np.float64) - expected.astype(np.float64)
    mse = float(np.sum(diff ** 2)) / diff.size
    report = compare(actual, expected, max_abs=255, max_coverage_fraction=1.0)
    assert report.psnr == pytest.approx(10.0 * math.log10(255.0 ** 2 / mse), rel=1e-12)


def test_psnr_single_pixel_closed_form():
    expected = canvas(4, 5)
    actual = expected.copy()
    actual[1, 2, 0] += 17               # one value of 4 * 5 * 4 = 80 differs by 17
    report = compare(actual, expected, max_abs=255, max_coverage_fraction=1.0)
    assert report.psnr == pytest.approx(10.0 * math.log10(255.0 ** 2 * 80 / 17 ** 2), rel=1e-12)


# --- coverage ---------------------------------------------------------------------

def test_coverage_difference_on_edge_is_classified_on_edge():
    expected = square_scene(rect=(10, 20, 12, 30))
    actual = square_scene(rect=(10, 20, 12, 31))          # silhouette one column wider
    report = compare(actual, expected)
    assert report.n_coverage_diff == 10
    assert report.n_coverage_diff_on_edge == 10
    assert report.n_coverage_diff_off_edge == 0
    assert report.coverage_diff[10:20, 30].all() and report.coverage_diff.sum() == 10
    # 10 / 2000 = 0.5 % of the pixels is over the default 0.1 % limit ...
    assert not report.passed
    assert any("coverage differences 10 / 2000" in reason for reason in report.failures)
    # ... and within a 1 % limit.
    assert compare(actual, expected, max_coverage_fraction=0.01).passed


def test_coverage_difference_off_edge_fails():
    expected = square_scene(h=60, w=60, rect=(10, 40, 10, 40))
    actual = expected.copy()
    actual[25, 25] = BG                                   # a hole in the middle
    report = compare(actual, expected, max_coverage_fraction=0.01)
    assert report.n_coverage_diff == 1
    assert report.n_coverage_diff_off_edge == 1
    assert not report.passed
    assert any("off edges" in reason for reason in report.failures)


def test_silhouette_shifts_are_on_edge_both_ways():
    expected = square_scene(h=60, w=60, rect=(10, 40, 10, 40))
    grown = square_scene(h=60, w=60, rect=(9, 41, 9, 41))        # one pixel out all round
    shrunk = square_scene(h=60, w=60, rect=(11, 39, 11, 39))     # one pixel in all round
    for actual, n in ((grown, 32 * 32 - 30 * 30), (shrunk, 30 * 30 - 28 * 28)):
        report = compare(actual, expected, max_coverage_fraction=0.1)
        assert report.n_coverage_diff == n
        assert report.n_coverage_diff_on_edge == n
        assert report.passed
    # Two pixels out is no longer within one pixel of the expected silhouette.
    far = square_scene(h=60, w=60, rect=(8, 40, 10, 40))
    report = compare(far, expected, max_coverage_fraction=0.1)
    assert report.n_coverage_diff == 60
    assert report.n_coverage_diff_on_edge == 30                  # row 9
    assert report.n_coverage_diff_off_edge == 30                 # row 8
    assert not report.on_edge[8, 20] and report.on_edge[9, 20]


def test_crack_inside_a_surface_is_off_edge():
    expected = square_scene(h=60, w=60, rect=(10, 40, 10, 40))
    actual = expected.copy()
    actual[10, 25] = BG                  # on the top row: the silhouette moved in there
    report = compare(actual, expected, max_coverage_fraction=0.01)
    assert (report.n_coverage_diff_on_edge, report.n_coverage_diff_off_edge) == (1, 0)
    # A diagonal crack through the interior, as a fill-rule bug on a shared edge makes:
    # only the pixels next to the silhouette count as on an edge.
    for i in range(10, 40):
        actual[i, i] = BG
    report = compare(actual, expected, max_coverage_fraction=0.1)
    assert report.n_coverage_diff == 31
    assert report.n_coverage_diff_on_edge == 3            # (10, 25), (10, 10), (39, 39)
    assert report.n_coverage_diff_off_edge == 28
    assert not report.passed


def test_exclude_mask_classifies_coverage_and_drops_error():
    expected = square_scene(h=60, w=60, rect=(10, 40, 10, 40))
    actual = expected.copy()
    actual[25, 25] = BG                                   # off-edge hole
    actual[30, 30, 0] = 0                                 # error of 200 inside
    exclude = np.zeros((60, 60), bool)
    assert not compare(actual, expected, max_coverage_fraction=0.01, exclude=exclude).passed
    exclude[25, 25] = True
    exclude[30, 30] = True
    report = compare(actual, expected, max_coverage_fraction=0.01, exclude=exclude)
    assert report.n_coverage_diff_off_edge == 0
    assert report.max_abs_error == (0, 0, 0, 0)
    assert report.n_compared == 30 * 30 - 2
    assert report.passed


def test_background_rule_most_common_border_colour():
    image = canvas(20, 30)
    image[0, :] = (1, 2, 3, 4)
    # The ring lists 30 + 30 + 20 + 20 = 100 entries (corners twice): 32 are the top
    # row's colour, 68 the canvas colour.
    assert cmp.border_background(image) == BG
    report = compare(image, image)
    assert report.background == BG
    assert report.n_compared == 30                         # the odd row is "covered"
    explicit = compare(image, image, background=(1, 2, 3, 4))
    assert explicit.n_compared == 20 * 30 - 30


def test_flip_zero_for_identical_positive_otherwise():
    pytest.importorskip("flip_evaluator")
    image = textured_scene()
    assert compare(image, image).flip_mean == 0.0
    assert cmp.flip_mean_error(image, image.copy()) == (0.0, "")     # FLIP itself, no shortcut
    near = image.copy()
    near[20, 20, 0] ^= 1
    assert 0.0 < compare(near, image).flip_mean < 0.001
    other = image.copy()
    other[8:40, 8:56, :3] = 255 - other[8:40, 8:56, :3]
    report = compare(other, image, max_abs=255, flip=0.01)
    assert report.flip_mean > 0.01
    assert not report.passed
    assert any("FLIP mean" in reason for reason in report.failures)
    assert compare(other, image, max_abs=255, flip=1.0).passed


def test_flip_unavailable_is_reported(monkeypatch):
    monkeypatch.setitem(sys.modules, "flip_evaluator", None)   # makes the import fail
    image = textured_scene()
    other = image.copy()
    other[20, 20, 0] ^= 1
    report = compare(other, image)
    assert report.flip_mean is None and "not installed" in report.flip_note
    assert report.passed                                   # no FLIP limit asked for
    assert "unavailable" in str(report)
    # Identical images: no FLIP figure either, since none was computed (issue 9: it said 0.00000 ok).
    same = compare(image, image)
    assert same.flip_mean is None and "FLIP mean" in str(same) and "0.00000" not in str(same)
    assert not compare(image, image, flip=0.1).passed
    limited = compare(other, image, flip=0.1)
    assert not limited.passed
    assert any("unavailable" in reason for reason in limited.failures)


@pytest.mark.parametrize("kwargs, message", [
    (dict(max_abs=-1), "max_abs"),
    (dict(max_abs=(1, 2, 3)), "max_abs"),
    (dict(max_coverage_fraction=1.5), "max_coverage_fraction"),
    (dict(flip=-0.1), "flip"),
    (dict(exclude=np.zeros((3, 3), bool)), "exclude"),
    (dict(background=(1, 2, 3)), "background"),
])
def test_bad_arguments_name_the_parameter(kwargs, message):
    image = square_scene()
    with pytest.raises((ValueError, TypeError), match=message):
        compare(image, image, **kwargs)


def test_bad_images_are_rejected():
    image = square_scene()
    with pytest.raises(ValueError, match="actual: shape"):
        compare(image[:, :-1], image)
    with pytest.raises(TypeError, match="expected: expected dtype uint8"):
        compare(image, image.astype(np.float32))
    with pytest.raises(TypeError, match="actual"):
        compare([[1]], image)


# --- diff image -------------------------------------------------------------------

def test_diff_image_colours_at_known_pixels():
    expected = square_scene(h=60, w=60, rect=(10, 40, 10, 40))
    actual = square_scene(h=60, w=60, rect=(10, 40, 10, 41))   # edge coverage diff at col 40
    actual[25, 25] = BG                                         # off-edge coverage diff
    actual[20, 20, 0] += 4                                      # error 4 = scale: yellow
    actual[20, 22, 1] += 2                                      # error 2 = tolerance: red
    actual[20, 24, 2] += 1                                      # error 1: dark red
    report = compare(actual, expected)
    diff = diff_image(actual, expected, report)
    assert diff.shape == (60, 60, 4) and diff.dtype == np.uint8
    assert (diff[..., 3] == 255).all()
    assert tuple(diff[0, 0]) == (0, 0, 0, 255)                  # background, no error
    assert tuple(diff[30, 30]) == (0, 0, 0, 255)                # covered, no error
    assert tuple(diff[15, 40]) == (*cmp.EDGE_COVERAGE_COLOR, 255)
    assert tuple(diff[25, 25]) == (*cmp.OFF_EDGE_COVERAGE_COLOR, 255)
    assert tuple(diff[20, 20]) == (255, 255, 0, 255)            # default scale = 2 * max_abs = 4
    assert tuple(diff[20, 22]) == (255, 0, 0, 255)
    assert tuple(diff[20, 24]) == (128, 0, 0, 255)              # 1 / 4 of the scale: 0.5 red
    # A wide scale keeps a 1-level error visible.
    wide = diff_image(actual, expected, report, scale=1000)
    assert tuple(wide[20, 24]) == (cmp.MIN_VISIBLE_LEVEL, 0, 0, 255)
    # Without a report the default comparison decides coverage: same picture.
    assert np.array_equal(diff_image(actual, expected), diff)
    # A difference inside the exclude mask is not judged, and drawn blue (a coverage difference
    # there is on an edge: magenta).
    exclude = np.zeros((60, 60), bool)
    exclude[20, 20] = exclude[25, 25] = exclude[30, 30] = True
    masked = diff_image(actual, expected, compare(actual, expected, exclude=exclude))
    assert tuple(masked[20, 20]) == (*cmp.EXCLUDED_COLOR, 255)
    assert tuple(masked[25, 25]) == (*cmp.EDGE_COVERAGE_COLOR, 255)
    assert tuple(masked[30, 30]) == (0, 0, 0, 255) and tuple(masked[20, 22]) == (255, 0, 0, 255)


# --- the command ------------------------------------------------------------------

@pytest.fixture
def png_pair(tmp_path):
    expected = textured_scene()
    a = tmp_path / "a.png"
    b = tmp_path / "b.png"
    save_png(expected, b)
    return a, b, expected


def test_command_pass(png_pair, capsys):
    a, b, expected = png_pair
    actual = expected.copy()
    value = int(actual[20, 20, 0])
    actual[20, 20, 0] = value + 2 if value <= 253 else value - 2     # exactly at the tolerance
    save_png(actual, a)
    assert run_compare_command(a, b, max_abs=2, flip=None, diff_path=None) == 0
    out = capsys.readouterr().out
    assert "result: PASS" in out


def test_command_fail_and_diff_written(png_pair, tmp_path, capsys):
    a, b, expected = png_pair
    actual = expected.copy()
    actual[20, 20, :3] = np.where(expected[20, 20, :3] > 127, 0, 255)   # error >= 128
    save_png(actual, a)
    diff_path = tmp_path / "diff.png"
    assert run_compare_command(a, b, max_abs=2, flip=None, diff_path=diff_path) == 1
    out = capsys.readouterr().out
    assert "result: FAIL" in out and str(diff_path) in out
    diff = load_png(diff_path)
    assert diff.shape == expected.shape
    assert tuple(diff[20, 20]) == (255, 255, 0, 255)
    assert tuple(diff[0, 0]) == (0, 0, 0, 255)
    assert not list(tmp_path.glob(".diff.png.*"))          # no temporary left behind


def test_command_flip_limit(png_pair, capsys):
    pytest.importorskip("flip_evaluator")
    a, b, expected = png_pair
    actual = expected.copy()
    actual[8:40, 8:56, :3] = 255 - actual[8:40, 8:56, :3]
    save_png(actual, a)
    assert run_compare_command(a, b, max_abs=255, flip=1.0, diff_path=None) == 0
    assert run_compare_command(a, b, max_abs=255, flip=0.01, diff_path=None) == 1


def test_command_missing_file(png_pair):
    a, b, _ = png_pair
    with pytest.raises(RendererError, match="file not found") as info:
        run_compare_command(a, b, max_abs=2, flip=None, diff_path=None)
    assert "\n" not in str(info.value) and str(a) in str(info.value)


def test_command_unreadable_file(png_pair):
    a, b, _ = png_pair
    a.write_bytes(b"not a png at all")
    with pytest.raises(RendererError, match="cannot read as PNG") as info:
        run_compare_command(a, b, max_abs=2, flip=None, diff_path=None)
    assert "\n" not in str(info.value)


def test_command_size_mismatch_is_a_failed_comparison(png_pair, tmp_path, capsys):
    a, b, expected = png_pair
    save_png(expected[:, :-3], a)
    diff = tmp_path / "d.png"
    assert run_compare_command(a, b, max_abs=2, flip=None, diff_path=diff) == 1
    out = capsys.readouterr().out
    assert re.search(r"size mismatch: .* is 61x48, .* is 64x48", out) and "result: FAIL" in out
    assert not diff.exists() and not list(tmp_path.glob(".d.png.*"))     # nothing half-made


def test_command_bad_tolerance_and_diff_path(png_pair, tmp_path):
    a, b, expected = png_pair
    save_png(expected, a)
    with pytest.raises(RendererError, match="--max-abs"):
        run_compare_command(a, b, max_abs=-1, flip=None, diff_path=None)
    with pytest.raises(RendererError, match="--diff"):
        run_compare_command(a, b, max_abs=2, flip=None, diff_path=tmp_path / "no" / "dir" / "d.png")


def test_cli_compare_exit_codes(png_pair, tmp_path, capsys):
    from renderer.cli import main

    a, b, expected = png_pair
    save_png(expected, a)
    assert main(["compare", str(a), str(b)]) == 0
    changed = expected.copy()
    changed[20, 20, :3] = np.where(expected[20, 20, :3] > 127, 0, 255)
    save_png(changed, a)
    diff_path = tmp_path / "d.png"
    assert main(["compare", str(a), str(b), "--max-abs", "2", "--diff", str(diff_path)]) == 1
    assert diff_path.exists()
    assert main(["compare", str(a), str(b), "--max-abs", "255"]) == 0
    assert main(["compare", str(tmp_path / "missing.png"), str(b)]) == 2
    save_png(expected[:-1], a)
    capsys.readouterr()
    assert main(["compare", str(a), str(b)]) == 1          # different sizes: a failed comparison
    assert "size mismatch" in capsys.readouterr().out


def test_compare_imports_only_numpy():
    code = ("import sys; import renderer.compare; "
            "bad = [m for m in ('PIL', 'flip_evaluator', 'moderngl') if m in sys.modules]; "
            "print(','.join(bad))")
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                         env={"PYTHONPATH": str(root), "PATH": ""}, check=True)
    assert out.stdout.strip() == ""


# --- SSIM -------------------------------------------------------------------------

C1, C2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2


def test_ssim_of_constant_images_is_the_closed_form():
    # Constant windows: variances and covariance 0, so SSIM = (2ab + C1) / (a^2 + b^2 + C1).
    a, b = canvas(9, 11, bg=(100, 50, 0, 255)), canvas(9, 11, bg=(110, 50, 255, 255))
    values = cmp.ssim(a, b)
    for mine, x, y in zip(values, (100, 50, 0, 255), (110, 50, 255, 255)):
        assert mine == pytest.approx((2 * x * y + C1) / (x * x + y * y + C1), abs=1e-12)
    report = compare(a, b, max_abs=255, max_coverage_fraction=1.0)
    assert report.ssim_channels == values and report.ssim == pytest.approx(sum(values[:3]) / 3, abs=1e-15)


def test_ssim_of_one_window_is_wang_bovik_by_hand():
    # A 7 x 7 image is one window: means, sample variances and covariance by hand.
    rng = np.random.default_rng(3)
    x = rng.integers(0, 256, (7, 7)).astype(float)
    y = np.clip(x + rng.integers(-40, 41, (7, 7)), 0, 255)
    mx, my = x.mean(), y.mean()
    vx, vy = x.var(ddof=1), y.var(ddof=1)
    cxy = ((x - mx) * (y - my)).sum() / 48
    expected = (2 * mx * my + C1) * (2 * cxy + C2) / ((mx ** 2 + my ** 2 + C1) * (vx + vy + C2))
    a = np.repeat(x.astype(np.uint8)[..., None], 4, axis=2)
    b = np.repeat(y.astype(np.uint8)[..., None], 4, axis=2)
    assert cmp.ssim(a, b)[0] == pytest.approx(expected, abs=1e-12)


def rendered_pair():
    """A teapot-like picture and the same with a shift, noise and a changed block (RGB)."""
    image = textured_scene(seed=5)
    other = image.copy()
    other[8:40, 8:56, :3] = np.clip(other[8:40, 8:56, :3].astype(int)
                                    + np.random.default_rng(9).integers(-12, 13, (32, 48, 3)), 0, 255)
    other[20:30, 30:50, 1] //= 2
    return other, image


@pytest.mark.parametrize("size", [(7, 7), (48, 64), (31, 9)])
def test_ssim_equals_scikit_image(size):
    skimage_metrics = pytest.importorskip("skimage.metrics")     # the test extra installs it
    rng = np.random.default_rng(size[0])
    a = rng.integers(0, 256, size + (4,), dtype=np.uint8)
    b = np.clip(a.astype(int) + rng.integers(-30, 31, a.shape), 0, 255).astype(np.uint8)
    b[..., 3] = 255 - b[..., 3] // 3
    for x, y in ((a, b), rendered_pair()):
        report = compare(x, y, max_abs=255, max_coverage_fraction=1.0)
        theirs = skimage_metrics.structural_similarity(x[..., :3], y[..., :3], channel_axis=-1, data_range=255)
        assert abs(report.ssim - theirs) <= 1e-4 and abs(report.ssim - theirs) <= 1e-12
        for channel in range(4):
            one = skimage_metrics.structural_similarity(x[..., channel], y[..., channel], data_range=255)
            assert report.ssim_channels[channel] == pytest.approx(one, abs=1e-12)
        every = skimage_metrics.structural_similarity(x, y, channel_axis=-1, data_range=255)
        assert sum(report.ssim_channels) / 4 == pytest.approx(every, abs=1e-12)


def test_min_ssim_tolerance_and_small_images():
    actual, expected = rendered_pair()
    report = compare(actual, expected, max_abs=255, min_ssim=0.5)
    assert report.passed and 0.5 < report.ssim < 0.99 and "SSIM" in str(report)
    failing = compare(actual, expected, max_abs=255, min_ssim=0.99)
    assert not failing.passed and failing.checks()["ssim"] is False
    assert any(reason.startswith("SSIM ") and "< 0.99" in reason for reason in failing.failures)
    assert compare(expected, expected, min_ssim=1.0).ssim == 1.0
    tiny = canvas(6, 40)
    small = compare(tiny, tiny)
    assert small.ssim is None and small.ssim_channels is None and small.passed
    assert not compare(tiny, tiny, min_ssim=0.5).passed
    with pytest.raises(ValueError, match="min_ssim"):
        compare(tiny, tiny, min_ssim=1.5)


# --- pixels over max_abs, the background, the JSON figures ---------------------------

def test_outlier_fraction_counts_pixels_over_max_abs():
    expected = square_scene(h=40, w=50, rect=(0, 40, 0, 50), color=(100, 100, 100, 255))   # 2000 covered
    actual = expected.copy()
    actual[5, 5, 0] = 200                      # one pixel over in two channels counts once
    actual[5, 5, 2] = 0
    actual[6, 6, 1] = 103
    report = compare(actual, expected, background=(0, 0, 0, 0))
    assert report.n_over_max_abs == 2 and not report.passed and report.checks()["max_abs"] is False
    allowed = compare(actual, expected, background=(0, 0, 0, 0), max_outlier_fraction=0.001)   # 2 of 2000
    assert allowed.passed and "pixels over max abs" in str(allowed)
    too_few = compare(actual, expected, background=(0, 0, 0, 0), max_outlier_fraction=0.0009)
    assert not too_few.passed and any("more than the 0.090 % allowed" in r for r in too_few.failures)


def test_a_changed_background_is_named_as_such():
    # A one-level change of the background is a coverage change of every background pixel.
    expected = square_scene()
    actual = expected.copy()
    actual[np.all(actual == BG, axis=2)] = (11, 20, 30, 255)
    report = compare(actual, expected)
    assert not report.passed and report.max_abs_error == (0, 0, 0, 0)
    assert report.failures[-1] == ("the background differs: the actual image's border is mostly RGBA "
                                   "(11, 20, 30, 255), the expected's RGBA (10, 20, 30, 255)")
    # A silhouette moved within the limit is no background change.
    grown = square_scene(rect=(10, 20, 12, 31))
    assert not any("background differs" in r for r in compare(grown, expected).failures)


def test_metrics_are_json_values():
    actual, expected = rendered_pair()
    report = compare(actual, expected, max_abs=255)
    metrics = report.metrics()
    keys = {"max_abs", "coverage", "psnr", "ssim"} | ({"flip"} if cmp.flip_available() else set())
    assert set(metrics) == keys
    assert metrics["max_abs"] == max(report.max_abs_error) and metrics["ssim"] == report.ssim
    assert metrics["psnr"] == report.psnr and metrics["coverage"] == report.coverage_diff_fraction
    assert compare(expected, expected).metrics()["psnr"] is None          # infinite: no JSON number
    json.dumps(report.tolerances(), allow_nan=False)


# --- the reference rule -------------------------------------------------------------

def textured_draw(filter):
    from helpers import item, material
    from renderer.geometry import Texture

    textured = dataclasses.replace(material(emissive=(1.0, 1.0, 1.0)), texture=Texture(np.zeros((2, 2, 3), np.uint8)),
                                   texture_filter=filter)
    return item([(0, 0, 0), (8, 0, 0), (8, 8, 0)], [0, 1, 2], mat=textured)


@pytest.mark.parametrize("filters, expected", [
    ((), (2, 0.0)),
    ((None,), (2, 0.0)),
    (("linear",), (2, 0.0)),
    (("nearest",), (2, 0.0)),
    (("mipmap",), (3, 0.001)),
    ((None, "nearest", "mipmap", "linear"), (3, 0.001)),        # the loosest rule of the frame's draws
])
def test_reference_tolerances_follow_the_draws(filters, expected):
    from helpers import frame, item

    draws = [item([(0, 0, 0), (8, 0, 0), (8, 8, 0)], [0, 1, 2]) if f is None else textured_draw(f) for f in filters]
    assert cmp.reference_tolerances(frame(draws)) == {"max_abs": expected[0], "max_outlier_fraction": expected[1]}
    assert cmp.TEXTURE_TOLERANCES["mipmap"] == (3, 0.001)      # docs/lighting.md: 3/255 at the 99.9th percentile


def test_compare_with_reference_uses_the_prepared_background_and_mask():
    from helpers import frame

    prepared = frame([], size=(20, 10), background=(0.0, 0.0, 1.0, 1.0))
    picture = canvas(10, 20, bg=(0, 0, 255, 255))
    picture[:, :12] = (255, 0, 0, 255)              # covers most of the border: the border rule would fail
    gpu = Frame(color=picture.copy())
    gpu.color[5, 5, 1] = 50                         # a difference inside the mask only
    mask = np.zeros((10, 20), bool)
    mask[5, 5] = True
    report = cmp.compare_with_reference(gpu, Frame(color=picture, edge_mask=mask), prepared)
    assert report.background == (0, 0, 255, 255) and report.passed and report.n_compared == 10 * 12 - 1
    assert not cmp.compare_with_reference(gpu, Frame(color=picture, edge_mask=~mask & mask), prepared).passed
    assert cmp.compare_with_reference(gpu, Frame(color=picture, edge_mask=~mask & mask), prepared, max_abs=50).passed


FLOOR_OBJ = """v -4 0 -12
v 4 0 -12
v 4 0 2
v -4 0 2
vt 0 6
vt 4 6
vt 4 0
vt 0 0
vn 0 1 0
f 4/4/1 3/3/1 2/2/1
f 4/4/1 2/2/1 1/1/1
"""


def test_check_holds_a_mipmapped_floor_to_its_filters_rule(tmp_path, default_backend, capsys, filter="mipmap"):
    # A receding floor of 8 x 8-texel squares (tests/test_textures.py's): every mipmap level and
    # blend weight, under the mipmap rule (3/255 on all but 0.1 % of the pixels).
    from PIL import Image

    from renderer.cli import main

    squares = np.kron(np.random.default_rng(7).integers(0, 256, (16, 16, 3)), np.ones((8, 8, 1))).astype(np.uint8)
    Image.fromarray(squares).save(tmp_path / "squares.png")
    (tmp_path / "floor.obj").write_text(FLOOR_OBJ)
    (tmp_path / "floor.toml").write_text(f"""
camera = {{ eye = [0, 1.2, 2.5], target = [0, 0, -4], fovy = 50 }}
lights = [{{ type = "directional", direction = [0.2, -1, -0.3], ambient = [0.3, 0.3, 0.3] }}]
materials.m = {{ ambient = [1, 1, 1], diffuse = [0.7, 0.7, 0.7], texture = "squares.png", texture_filter = "{filter}" }}
objects = [{{ mesh = "floor.obj", material = "m" }}]
""")
    code = main(["check", str(tmp_path / "floor.toml"), "--width", "320", "--height", "240"])
    out = capsys.readouterr().out
    assert code == 0, out
    limit, fraction = cmp.TEXTURE_TOLERANCES[filter]
    assert re.search(rf"max abs error .*<= {limit}\b", out) and "result: PASS" in out
    assert "pixels over max abs 0 (0.000 %)" in out and f"<= {100 * fraction:.3f} %" in out


# --- the command's --json, --min-ssim and --html ----------------------------------------

def test_command_json_prints_one_object(png_pair, capsys):
    a, b, expected = png_pair
    actual, _ = rendered_pair()
    save_png(actual, a)
    save_png(rendered_pair()[1], b)
    assert run_compare_command(a, b, max_abs=255, json_output=True) == 0
    out = capsys.readouterr()
    result = json.loads(out.out)
    report = compare(actual, rendered_pair()[1], max_abs=255)
    assert result == {**report.metrics(), "passed": True, "failures": []}
    assert run_compare_command(a, b, max_abs=255, min_ssim=0.99, json_output=True) == 1
    result = json.loads(capsys.readouterr().out)
    assert result["passed"] is False and result["failures"][0].startswith("SSIM")
    save_png(expected[:, :-3], a)
    assert run_compare_command(a, b, json_output=True) == 1
    result = json.loads(capsys.readouterr().out)
    assert result["max_abs"] is None and "size mismatch" in result["failures"][0]


def test_cli_compare_min_ssim_html_and_bad_values(png_pair, tmp_path, capsys):
    from renderer.cli import main

    a, b, expected = png_pair
    actual, _ = rendered_pair()
    save_png(actual, a)
    save_png(rendered_pair()[1], b)
    page = tmp_path / "page.html"
    assert main(["compare", str(a), str(b), "--max-abs", "255", "--min-ssim", "0.5", "--html", str(page)]) == 0
    assert "report page written to" in capsys.readouterr().out
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == ["a.png", "b.png", "page-actual.png", "page-diff.png", "page-expected.png", "page.html"]
    text = page.read_text()
    for name in ("page-actual.png", "page-expected.png", "page-diff.png"):
        assert f'src="{name}"' in text
    assert "http:" not in text and "https:" not in text and "<link rel=\"stylesheet\"" not in text
    assert np.array_equal(load_png(tmp_path / "page-actual.png"), actual)
    assert main(["compare", str(a), str(b), "--min-ssim", "1.5"]) == 2
    assert "--min-ssim: must be a number in [-1, 1]" in capsys.readouterr().err
    assert main(["compare", str(a), str(b), "--html", "-"]) == 2
    assert main(["compare", str(a), str(b), "--html", str(tmp_path / "no" / "p.html")]) == 2
    assert "--html: directory does not exist" in capsys.readouterr().err
    assert main(["compare", str(a), str(b), "--diff", str(tmp_path / "x-diff.png"), "--html", str(tmp_path / "x.html")]) == 2
    assert "the same file as --diff" in capsys.readouterr().err
    assert not list(tmp_path.glob("x*")) and not list(tmp_path.glob(".x*"))   # nothing written, no temporaries

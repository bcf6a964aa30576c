"""The image pairs of docs/ci.md ("Choosing tolerances") and their figures: `python docs/make_ci_images.py`.

Each pair is the shipped teapot scene rendered twice, the second time changed in one way; the
script writes docs/images/ci/<pair>-expected.png, -actual.png and -diff.png, prints the metrics
of every pair as the Markdown table docs/ci.md shows, and, where Selenium and Debian's chromium
and chromium-driver are installed, a screenshot of one pair's report page (docs/images/ci/report.png).
"""
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

import renderer
from renderer.compare import DEFAULT_MAX_ABS, compare, diff_image, flip_available
from renderer.files import save_png
from renderer.report import run_compare_command
from renderer.resources import scenes_dir

OUT = Path(__file__).parent / "images" / "ci"
WIDTH, HEIGHT = 200, 150


def teapot(**changes) -> dict:
    """The shipped teapot scene as a dict, with the porcelain material's or the object's entries changed."""
    scene = renderer.load_scene(scenes_dir() / "teapot.toml").to_dict()
    scene["materials"]["porcelain"].update(changes.pop("material", {}))
    scene["objects"][0].update(changes.pop("object", {}))
    scene.update(changes)
    return scene


def rgb565(image: np.ndarray) -> np.ndarray:
    """The image as a 16-bit RGB565 framebuffer would hold it (5, 6 and 5 bits), read back as 8 bits."""
    out = image.copy()
    for channel, bits in ((0, 5), (1, 6), (2, 5)):
        levels = (1 << bits) - 1
        out[..., channel] = np.rint(np.rint(image[..., channel] / 255.0 * levels) * 255.0 / levels)
    return out


def orbited_eye(degrees: float) -> list:
    """The teapot scene's eye turned about the vertical through its target (the teapot turns the other way)."""
    camera = teapot()["camera"]
    eye, target = np.array(camera["eye"]), np.array(camera["target"])
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    x, y, z = eye - target
    return (target + [c * x + s * z, y, -s * x + c * z]).tolist()


def pairs():
    """(name, what changed, actual image, expected image)."""
    expected = renderer.render(teapot(), WIDTH, HEIGHT).color
    yield ("max_abs", "the highlight: shininess 45 instead of 60",
           renderer.render(teapot(material={"shininess": 45.0}), WIDTH, HEIGHT).color, expected)
    camera = {**teapot()["camera"], "eye": orbited_eye(2.0)}
    yield ("coverage", "the camera turned by 2 degrees about the teapot's vertical",
           renderer.render(teapot(camera=camera), WIDTH, HEIGHT).color, expected)
    yield ("ssim", "a 16-bit RGB565 framebuffer (the same render kept at 5, 6 and 5 bits a channel)",
           rgb565(expected), expected)
    yield ("flip", "4 MSAA samples instead of 1",
           renderer.render(teapot(), WIDTH, HEIGHT, samples=4).color, expected)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, change, actual, expected in pairs():
        report = compare(actual, expected)
        save_png(expected, OUT / f"{name}-expected.png")
        save_png(actual, OUT / f"{name}-actual.png")
        save_png(diff_image(actual, expected, report), OUT / f"{name}-diff.png")
        flip = f"{report.flip_mean:.4f}" if report.flip_mean is not None else "n/a"
        rows.append(f"| {name} | {change} | {max(report.max_abs_error)} | {report.n_over_max_abs} | "
                    f"{100 * report.coverage_diff_fraction:.2f} % ({report.n_coverage_diff_off_edge} off edges) | "
                    f"{report.psnr:.1f} | {report.ssim:.4f} | {flip} | {'pass' if report.passed else 'fail'} |")
    print(f"{WIDTH} x {HEIGHT} renders of scenes/teapot.toml on {renderer.render(teapot(), 8, 8).gl_renderer}, "
          f"compare's defaults (max_abs {DEFAULT_MAX_ABS}):\n")
    print("| pair | actual: what changed | max abs | pixels over 2 | coverage | PSNR dB | SSIM | FLIP | default |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    if not flip_available():
        print("\n(FLIP: flip-evaluator is not installed)")
    screenshot(OUT / "report.png")


def screenshot(path: Path) -> None:
    """The report page of the max_abs pair, as headless Chromium shows it (skipped without it)."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        print("no screenshot: selenium is not installed", file=sys.stderr)
        return
    browser, driver_path = shutil.which("chromium"), shutil.which("chromedriver")
    if browser is None or driver_path is None:
        print("no screenshot: chromium or chromedriver is not installed", file=sys.stderr)
        return
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as folder:
        os.chdir(folder)                                   # the page names the files as given: no folders
        try:
            for role in ("actual", "expected"):
                shutil.copy(OUT / f"max_abs-{role}.png", f"{role}.png")
            run_compare_command("actual.png", "expected.png", html_path="page.html", min_ssim=0.98)
        finally:
            os.chdir(here)
        page = Path(folder) / "page.html"
        options = webdriver.ChromeOptions()
        options.binary_location = browser
        for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                     "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1200,900",
                     f"--user-data-dir={Path(folder) / 'profile'}"):
            options.add_argument(flag)
        driver = webdriver.Chrome(service=Service(driver_path), options=options)
        try:
            driver.get(page.as_uri())
            driver.execute_script("document.querySelector('pre.message').style.display = 'none'")
            driver.save_screenshot(str(path))
        finally:
            driver.quit()
    print(f"\nscreenshot of the report page: {path}")


if __name__ == "__main__":
    main()

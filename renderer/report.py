"""The image report: one HTML page and summary.json for a set of image checks.

Owns the entry of one check (a plain, JSON-ready dict; the schema is in docs/ci.md), the page
(`page_html`: each check's images side by side, a slider and a flicker toggle between the
expected and actual image, nearest-neighbour zoom, the metrics with what each one measures)
and writing them. The page is one file with its images beside it: inline CSS and script,
relative image paths, nothing fetched from anywhere else.
"""
from __future__ import annotations

import html
import json
import math
from pathlib import Path

from .compare import COVERAGE_SENTENCE, Report

SCHEMA = "renderer-image-report/1"
# Statuses, in the order the page lists them: what needs a look first.
STATUSES = ("failed", "error", "missing", "written", "passed")
IMAGE_ROLES = ("expected", "actual", "diff")
ZOOMS = (1, 2, 4, 8, 16, 32)

# What each figure measures, one sentence each (the page shows them beside the numbers).
METRIC_SENTENCES = {
    "max_abs": "max abs: the largest difference of one channel (R, G, B or A, in levels of 255) "
               "on the pixels covered in both images (outside the reference's exclusion mask, when "
               "compared with the reference).",
    "coverage": COVERAGE_SENTENCE,
    "psnr": "PSNR: peak signal-to-noise ratio over every pixel and channel, in dB; higher is closer, "
            "infinite for identical images.",
    "ssim": "SSIM: structural similarity of R, G and B (mean of the three; 1 is identical), as "
            "scikit-image's structural_similarity computes it with its defaults (7 x 7 window).",
    "flip": "FLIP: NVIDIA's perceptual difference of the RGB images as a viewer would see them, "
            "the mean over the pixels (0 is identical, 1 the largest).",
}


def report_fields(report: Report) -> dict:
    """The JSON parts of an entry that come from a Report: metrics, tolerances, failures, details."""
    return {
        "metrics": report.metrics(),
        "tolerances": report.tolerances(),
        "failures": list(report.failures),
        "checks": report.checks(),
        "details": {
            "size": [report.shape[1], report.shape[0]],
            "background": list(report.background),
            "pixels": report.n_pixels,
            "compared": report.n_compared,
            "max_abs_channels": list(report.max_abs_error),
            "over_max_abs": report.n_over_max_abs,
            "coverage_pixels": report.n_coverage_diff,
            "coverage_off_edge": report.n_coverage_diff_off_edge,
            "ssim_channels": None if report.ssim_channels is None else list(report.ssim_channels),
            "flip_note": report.flip_note,
        },
    }


def new_entry(nodeid: str, name: str, kind: str) -> dict:
    """An entry with every key of the schema; the caller fills in what it knows."""
    return {"nodeid": nodeid, "name": name, "kind": kind, "status": "error", "message": "",
            "compared_with": None, "baseline": None, "environment": None, "baseline_environment": None,
            "metrics": None, "tolerances": None, "failures": [], "checks": None, "details": None,
            "paths": {role: None for role in IMAGE_ROLES}}


def sorted_entries(entries) -> list[dict]:
    """Failures first (STATUSES order), then by node id and name."""
    return sorted(entries, key=lambda e: (STATUSES.index(e["status"]) if e["status"] in STATUSES else 0,
                                          e["nodeid"], e["name"]))


def summary(entries, title: str) -> dict:
    entries = sorted_entries(entries)
    counts = {status: sum(e["status"] == status for e in entries) for status in STATUSES}
    return {"schema": SCHEMA, "title": title, "counts": counts, "tests": entries}


def summary_json(entries, title: str) -> str:
    return json.dumps(summary(entries, title), indent=2, allow_nan=False) + "\n"


# --- the page ------------------------------------------------------------------------------------

_CSS = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1em 2em; color: #1d1d1f; background: #fafafa; }
h1 { font-size: 1.4em; } h2 { font-size: 1.05em; margin: 0 0 .4em; }
code, pre { font: 12px/1.35 ui-monospace, monospace; }
pre.message { background: #f0f0f0; padding: .5em; overflow-x: auto; white-space: pre; }
section.entry { background: #fff; border: 1px solid #ddd; border-left: 6px solid #999; margin: 1em 0; padding: .8em 1em; }
section.failed, section.error { border-left-color: #c62828; }
section.missing { border-left-color: #ef6c00; } section.written { border-left-color: #1565c0; }
section.passed { border-left-color: #2e7d32; }
.badge { display: inline-block; padding: 0 .5em; border-radius: 3px; color: #fff; background: #999; font-size: .85em; }
.badge.failed, .badge.error { background: #c62828; } .badge.missing { background: #ef6c00; }
.badge.written { background: #1565c0; } .badge.passed { background: #2e7d32; }
.counts span { margin-right: 1em; }
.controls { margin: .5em 0; display: flex; gap: 1em; align-items: center; flex-wrap: wrap; }
.row { display: flex; gap: 1em; align-items: flex-start; flex-wrap: wrap; }
figure { margin: 0; display: table; }      /* the caption wraps at the image's width */
figcaption { display: table-caption; caption-side: bottom; font-size: .85em; color: #555; min-width: 8em; }
.frame { overflow: auto; max-width: 44vw; max-height: 70vh; border: 1px solid #ccc;
         background: repeating-conic-gradient(#ddd 0 25%, #fff 0 50%) 0 0 / 16px 16px; }
.legend { font-size: .85em; color: #555; margin: .3em 0; }
.frame img, .stack img { display: block; image-rendering: pixelated; image-rendering: crisp-edges; }
.stack { position: relative; display: inline-block; vertical-align: top; line-height: 0; }
.stack img.over { position: absolute; left: 0; top: 0; }
.stack.show-expected img.over { visibility: hidden; }
.stack.show-actual img.over { clip-path: none !important; }
table { border-collapse: collapse; margin: .5em 0; }
td, th { border: 1px solid #ddd; padding: .2em .5em; text-align: left; vertical-align: top; }
td.num { font-family: ui-monospace, monospace; white-space: nowrap; }
td.why { color: #555; max-width: 44em; }
.ok { color: #2e7d32; } .fail { color: #c62828; font-weight: bold; }
.readout { font-family: ui-monospace, monospace; color: #555; min-width: 10em; }
"""

# Each entry's controls act on its own images only. The slider clips the actual image (over the
# expected one) at its position; the flicker button shows one whole image, then the other;
# zoom scales every image of the entry by whole pixels (image-rendering: pixelated).
_SCRIPT = """
"use strict";
function setZoom(entry, zoom) {
  for (const img of entry.querySelectorAll("img.zoomable")) {
    if (img.naturalWidth > 0) {
      img.style.width = (img.naturalWidth * zoom) + "px";
      img.style.height = (img.naturalHeight * zoom) + "px";
    }
  }
  entry.dataset.zoom = String(zoom);
}
function setSplit(entry, percent) {
  const stack = entry.querySelector(".stack");
  if (!stack) return;
  stack.classList.remove("show-expected", "show-actual");
  stack.querySelector("img.over").style.clipPath = "inset(0 " + (100 - percent) + "% 0 0)";
  const state = entry.querySelector(".state");
  if (state) state.textContent = "actual left of " + percent + " %, expected right";
}
function flicker(entry) {
  const stack = entry.querySelector(".stack");
  if (!stack) return;
  const showExpected = !stack.classList.contains("show-expected");
  stack.classList.toggle("show-expected", showExpected);
  stack.classList.toggle("show-actual", !showExpected);
  const state = entry.querySelector(".state");
  if (state) state.textContent = showExpected ? "showing expected" : "showing actual";
}
function pointAt(entry, event) {
  const zoom = Number(entry.dataset.zoom || "1");
  const box = event.target.getBoundingClientRect();
  const x = Math.floor((event.clientX - box.left) / zoom), y = Math.floor((event.clientY - box.top) / zoom);
  const out = entry.querySelector(".readout");
  if (out) out.textContent = "pixel x " + x + ", y " + y;
}
for (const entry of document.querySelectorAll("section.entry")) {
  const zoom = entry.querySelector("select.zoom");
  zoom.addEventListener("change", () => setZoom(entry, Number(zoom.value)));
  for (const img of entry.querySelectorAll("img.zoomable")) {
    if (img.complete) setZoom(entry, Number(zoom.value));
    else img.addEventListener("load", () => setZoom(entry, Number(zoom.value)));
    img.addEventListener("mousemove", (event) => pointAt(entry, event));
  }
  const split = entry.querySelector("input.split");
  if (split) {
    split.addEventListener("input", () => setSplit(entry, Number(split.value)));
    setSplit(entry, Number(split.value));
  }
  const button = entry.querySelector("button.flicker");
  if (button) button.addEventListener("click", () => flicker(entry));
  const auto = entry.querySelector("input.auto");
  let timer = null;
  if (auto) auto.addEventListener("change", () => {
    if (timer !== null) { clearInterval(timer); timer = null; }
    if (auto.checked) timer = setInterval(() => flicker(entry), 500);
  });
}
"""


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def _number(value, digits: int) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def _metric_rows(entry: dict) -> str:
    metrics, tolerances, details = entry["metrics"], entry["tolerances"] or {}, entry["details"] or {}
    if metrics is None:
        return ""
    checks = entry["checks"] or {}
    rows = []

    def row(key, value, limit, failed):
        mark = "" if failed is None else (' <span class="fail">FAIL</span>' if failed else ' <span class="ok">ok</span>')
        rows.append(f'<tr><th>{_e(key)}</th><td class="num">{value}</td><td class="num">{_e(limit)}{mark}</td>'
                    f'<td class="why">{_e(METRIC_SENTENCES[key])}</td></tr>')

    channels = details.get("max_abs_channels")
    limits = tolerances.get("max_abs")
    over_text = ""
    if tolerances.get("max_outlier_fraction"):
        over_text = f"; {details.get('over_max_abs')} pixels over, {100 * tolerances['max_outlier_fraction']:.3f} % allowed"
    row("max_abs", _e(metrics["max_abs"]) + (f" <small>(RGBA {_e(channels)})</small>" if channels else ""),
        ("<= " + "/".join(f"{v:g}" for v in dict.fromkeys(limits)) + over_text) if limits else "",
        None if limits is None else not checks.get("max_abs", True))
    coverage = metrics["coverage"]
    row("coverage", f"{100 * coverage:.3f} % <small>({_e(details.get('coverage_pixels'))} pixels, "
                    f"{_e(details.get('coverage_off_edge'))} off edges)</small>",
        f"<= {100 * tolerances['max_coverage_fraction']:.3f} %, none off edges"
        if "max_coverage_fraction" in tolerances else "", None if "coverage" not in checks else not checks["coverage"])
    psnr = metrics["psnr"]
    row("psnr", "inf (identical)" if psnr is None else f"{psnr:.2f} dB", "not checked", None)
    ssim_limit = tolerances.get("min_ssim")
    ssim_channels = details.get("ssim_channels")
    row("ssim", _number(metrics["ssim"], 4) + (
        f" <small>(RGBA {_e(', '.join(f'{v:.4f}' for v in ssim_channels))})</small>" if ssim_channels else ""),
        "not checked" if ssim_limit is None else f">= {ssim_limit:g}",
        None if checks.get("ssim") is None else not checks["ssim"])
    if "flip" in metrics:
        flip_limit = tolerances.get("flip")
        row("flip", _number(metrics["flip"], 5), "not checked" if flip_limit is None else f"<= {flip_limit:g}",
            None if checks.get("flip") is None else not checks["flip"])
    return '<table class="metrics"><tr><th>metric</th><th>value</th><th>limit</th><th>what it counts</th></tr>' \
           + "".join(rows) + "</table>"


def _environment_table(environment: dict | None, caption: str) -> str:
    if not environment:
        return ""
    cells = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in environment.items())
    return f'<table class="env"><caption>{_e(caption)}</caption>{cells}</table>'


def _images(entry: dict, index: int) -> str:
    paths = entry["paths"]
    captions = {"expected": "expected: " + (entry["compared_with"] or "none"), "actual": "actual",
                "diff": "diff"}
    figures = []
    for role in IMAGE_ROLES:
        if paths.get(role):
            figures.append(f'<figure><div class="frame"><img class="zoomable {role}" alt="{role} image" '
                           f'src="{_e(paths[role])}"></div><figcaption>{_e(captions[role])}</figcaption></figure>')
    size = (entry["details"] or {}).get("size") or [64, 64]
    fit = max([z for z in ZOOMS if z * max(size) <= 320] or [1])      # about 320 px to start with
    controls = ['<label>zoom <select class="zoom">'
                + "".join(f'<option value="{z}"{" selected" if z == fit else ""}>{z}x</option>' for z in ZOOMS)
                + "</select></label>"]
    stack = ""
    if paths.get("expected") and paths.get("actual"):
        controls.append(f'<label>slider <input type="range" class="split" min="0" max="100" value="50" '
                        f'aria-label="slider between actual and expected, entry {index}"></label>')
        controls.append('<button type="button" class="flicker">flicker</button>')
        controls.append('<label><input type="checkbox" class="auto"> flicker every 0.5 s</label>')
        controls.append('<span class="state"></span>')
        stack = (f'<figure><div class="frame"><div class="stack">'
                 f'<img class="zoomable under" alt="expected image, under" src="{_e(paths["expected"])}">'
                 f'<img class="zoomable over" alt="actual image, over" src="{_e(paths["actual"])}">'
                 f'</div></div><figcaption>actual over expected: the slider or the flicker button'
                 f'</figcaption></figure>')
    controls.append('<span class="readout"></span>')
    legend = ('<p class="legend">diff: black where equal, red up to the max abs tolerance, then orange to '
              'yellow (twice the tolerance and more); blue: differs inside the reference\'s exclusion mask (not judged); '
              'magenta: coverage differs on an edge, cyan: off every edge.</p>' if paths.get("diff") else "")
    return (f'<div class="controls">{"".join(controls)}</div>'
            f'<div class="row">{stack}{"".join(figures)}</div>{legend}')


def _entry_html(entry: dict, index: int) -> str:
    status = entry["status"] if entry["status"] in STATUSES else "error"
    against = ""
    if entry["compared_with"]:
        against = f"<p>compared with: {_e(entry['compared_with'])}"
        if entry["baseline"]:
            against += f" <code>{_e(entry['baseline'])}</code>"
        against += "</p>"
    message = f'<pre class="message">{_e(entry["message"])}</pre>' if entry["message"] else ""
    return (f'<section class="entry {status}" id="entry-{index}">'
            f'<h2><span class="badge {status}">{status}</span> <code>{_e(entry["nodeid"])}</code> '
            f'<small>{_e(entry["name"])} ({_e(entry["kind"])})</small></h2>'
            f'{against}{message}{_images(entry, index)}{_metric_rows(entry)}'
            f'<div class="row">{_environment_table(entry["environment"], "environment of this run")}'
            f'{_environment_table(entry["baseline_environment"], "environment that wrote the baseline")}</div>'
            f'</section>')


def page_html(entries, title: str) -> str:
    """The report page of `entries` (failures first); image paths are relative to the page."""
    entries = sorted_entries(entries)
    counts = " ".join(f'<span><span class="badge {s}">{s}</span> {sum(e["status"] == s for e in entries)}</span>'
                      for s in STATUSES)
    body = "".join(_entry_html(entry, i) for i, entry in enumerate(entries))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            '<link rel="icon" href="data:,">'            # no favicon request
            f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{_e(title)}</h1><p class=\"counts\">{counts}</p>"
            f"{body or '<p>No image checks ran.</p>'}"
            f"<script>{_SCRIPT}</script></body></html>\n")


def write_text(path: Path, text: str, field: str) -> None:
    """Write `text` (UTF-8) to `path` atomically."""
    from .files import atomic_write

    data = text.encode("utf-8")
    atomic_write(path, lambda handle: handle.write(data), field)


def write_report(directory: Path, entries, title: str) -> None:
    """DIR/index.html and DIR/summary.json for `entries` (their images already in DIR)."""
    entries = list(entries)
    write_text(directory / "summary.json", summary_json(entries, title), "--renderer-report")
    write_text(directory / "index.html", page_html(entries, title), "--renderer-report")


# --- `renderer compare` --------------------------------------------------------------------------

def _load(path, role: str):
    import io

    import numpy as np
    from PIL import Image, UnidentifiedImageError

    from .errors import RendererError
    from .inputs import read_regular, show_path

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


def _check_number(value, option: str, low: float, high: float = math.inf) -> None:
    from numbers import Real

    from .errors import RendererError

    if value is not None and (isinstance(value, bool) or not isinstance(value, Real) or not low <= value <= high):
        bound = f"in [{low:g}, {high:g}]" if high != math.inf else f">= {low:g}"
        raise RendererError(f"{option}: must be a number {bound}, got {value!r}")


def page_images(html_path) -> dict:
    """The images `renderer compare --html OUT.html` writes beside the page: OUT-<role>.png."""
    path = Path(html_path)
    return {role: path.with_name(f"{path.stem}-{role}.png") for role in IMAGE_ROLES}


def run_compare_command(a_path, b_path, max_abs=None, flip=None, diff_path=None, *, min_ssim=None,
                        html_path=None, json_output=False) -> int:
    """`renderer compare A.png B.png`: A is the image under test, B the expected one.

    Prints the Report (or, with `json_output`, one JSON object: Report.metrics() and `passed`,
    `failures`), writes the diff image to `diff_path` and the report page to `html_path` (with
    its images beside it, page_images) when given, all atomically, and returns 0 on pass, 1 on
    fail (images of different sizes fail). Raises RendererError (one line) for a missing or
    unreadable file, a bad tolerance, a FLIP limit without flip-evaluator installed, or an
    unwritable output; all of these are found before anything is printed or written.
    """
    import contextlib
    import os
    import sys

    from .compare import DEFAULT_MAX_ABS, compare, diff_image, flip_available
    from .errors import RendererError
    from .files import claim, encode_image, image_format

    max_abs = DEFAULT_MAX_ABS if max_abs is None else max_abs
    _check_number(max_abs, "--max-abs", 0)
    _check_number(flip, "--flip", 0)
    _check_number(min_ssim, "--min-ssim", -1, 1)
    if flip is not None and not flip_available():
        raise RendererError("--flip: FLIP needs the flip-evaluator package: "
                            "pip install 'renderer[flip]'")
    diff_type = image_format(diff_path, "--diff") if diff_path is not None else None
    if html_path is not None and os.fspath(html_path) == "-":
        raise RendererError("--html: give a file: the page's images are written beside it")
    named = [("--diff", diff_path)] if diff_path is not None else []
    if html_path is not None:
        named.append(("--html", html_path))
        named += [(f"--html's {role} image", path) for role, path in page_images(html_path).items()]
    with contextlib.ExitStack() as stack:
        outputs, seen = {}, {}
        for field, path in named:
            output = claim(stack, path, field)
            key = "-" if output.stdout else os.path.normcase(str(output.path))
            if key in seen:
                raise RendererError(f"{field}: the same file as {seen[key]}: {os.fspath(path)[:100]}")
            seen[key] = field
            outputs[field] = output
        actual = _load(a_path, "A")
        expected = _load(b_path, "B")
        diff = outputs.get("--diff")
        out = sys.stderr if json_output or (diff is not None and diff.stdout) else sys.stdout
        entry = new_entry(os.fspath(a_path), f"against {os.fspath(b_path)}", "compare")
        entry["compared_with"] = f"B, {os.fspath(b_path)}"
        if actual.shape != expected.shape:
            message = (f"size mismatch: A {os.fspath(a_path)} is {actual.shape[1]}x{actual.shape[0]}, "
                       f"B {os.fspath(b_path)} is {expected.shape[1]}x{expected.shape[0]}")
            report, images = None, {"actual": actual, "expected": expected}
            entry.update(status="failed", message=message, failures=["sizes differ"])
            if json_output:
                print(json.dumps({"max_abs": None, "coverage": None, "psnr": None, "ssim": None,
                                  "passed": False, "failures": [message]}))
            print(f"image compare: {message}\nresult: FAIL\n  - sizes differ"
                  + ("; no diff image written" if diff is not None else ""), file=out)
        else:
            report = compare(actual, expected, max_abs=max_abs, flip=flip, min_ssim=min_ssim)
            images = {"actual": actual, "expected": expected, "diff": diff_image(actual, expected, report)}
            entry.update(status="passed" if report.passed else "failed", message=str(report), **report_fields(report))
            if json_output:
                print(json.dumps({**report.metrics(), "passed": report.passed, "failures": report.failures},
                                 allow_nan=False))
            else:
                print(report, file=out)
            if diff is not None:
                diff.commit(lambda handle: encode_image(images["diff"], handle, diff_type))
                print(f"diff image written to {os.fspath(diff_path)}", file=out)
        if html_path is not None:
            for role, path in page_images(html_path).items():
                output = outputs[f"--html's {role} image"]
                if role in images:
                    output.commit(lambda handle, image=images[role]: encode_image(image, handle, "PNG"))
                    entry["paths"][role] = path.name
            page = page_html([entry], "renderer compare").encode("utf-8")
            outputs["--html"].commit(lambda handle: handle.write(page))
            print(f"report page written to {os.fspath(html_path)}", file=out)
    return 0 if report is not None and report.passed else 1

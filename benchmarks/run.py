"""The documentation benchmark: `python benchmarks/run.py [--smoke] --output FILE [--plot DIR]` runs
every section on the machine at hand and writes one Markdown document (and PNG plots) only where
it is told."""
from __future__ import annotations

import argparse
import datetime
import os
import shlex
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):          # run as a script: make the checkout's packages importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import accuracy, cold_start, frames, materials, shadows, skipping  # noqa: E402
from benchmarks.config import CONFIGS, Bench  # noqa: E402
from renderer.files import atomic_write  # noqa: E402
from renderer.heap import keep_freed_memory  # noqa: E402


# Each section: its title, the function writing it, and whether it compares with EGL programs (the
# floor, the bare script), so that it is measured only where the run's GL context is EGL.
SECTIONS = (
    ("Machine", lambda bench: bench.machine, False),
    ("The floor", frames.floor_note, True),
    ("Small viewports against the floor", frames.small_viewport, True),
    ("Warm frames against the floor", frames.warm_frames, True),
    ("Cold start", cold_start.cold_start, True),
    ("First image of a mesh file", cold_start.first_image, False),
    ("Tessellation", accuracy.tessellation, False),
    ("Shading: Gouraud vs Phong", accuracy.shading, False),
    ("Skip what a scene doesn't need", skipping.skipping, False),
    ("Shadows: run time against error", shadows.shadows, False),
    ("Materials: PBR vs Phong", materials.pbr_vs_phong, False),
)

def document(bench, command: str, sections: tuple[str, ...]) -> str:
    """The Markdown of the sections named (and the machine's), or of every one where none is."""
    kept = ("This process fixes glibc's malloc thresholds first (`renderer.heap.keep_freed_memory()`, as the "
            "`renderer` command does), for the floor and the renderer alike." if bench.kept_memory else "")
    smoke = " **Smoke run: tiny sizes and one or two rounds; the figures mean nothing.**"
    parts = ["# Benchmarks", "",
             f"Every figure below was produced by `{command}` (run from the repository root) on "
             f"{datetime.date.today().isoformat()}, on the machine described in the first section; times are "
             f"medians of repeated runs, and runs that are compared alternate in one process. "
             f"{kept}{smoke if bench.config.name == 'smoke' else ''}", ""]
    for title, section, on_egl in SECTIONS:
        if sections and title not in sections + ("Machine",):
            continue
        started = time.perf_counter()
        body = (f"Not measured: it compares with EGL programs and this run's GL context is {bench.gl_context}."
                if on_egl and bench.gl_context != "egl" else section(bench))
        text = f"## {title}\n\n{body}\n"
        print(text, flush=True)
        print(f"({title}: {time.perf_counter() - started:.1f} s)\n", file=sys.stderr, flush=True)
        parts.append(text)
    return "\n".join(parts)


SHADOW_SERIES = [((kind, filter_), marker + style, f"{kind}, {filter_}")
                 for kind, marker in (("directional", "o"), ("spot", "s"), ("point", "^"))
                 for filter_, style in (("hard", "-"), ("pcf", "--"))]
# Each curve plot: the results it draws, a point's series, the series (key, marker, label), a point's
# x, y and note, the axes' scale, the notes' font size, and the x label, y label and title.
CURVES = (
    ("tessellation", lambda x: x["kind"], (("uniform", "o-", "uniform n"), ("tolerance", "s-", "error-bounded (tolerance)")),
     lambda x: x["cpu_ms"] + x["gpu_ms"], lambda x: x["error"], lambda x: x["label"].split("= ")[1], "loglog", 7,
     ("tessellation + frame time (ms)", "measured geometric error (object units)", "Teapot: error vs time")),
    ("shading", lambda x: x["shading"], (("gouraud", "o-", "gouraud"), ("phong", "s-", "phong")),
     lambda x: x["ms"], lambda x: max(x["mean_error"], 1e-3), lambda x: f"n={x['n']}", "semilogy", 7,
     ("frame time (ms)", "mean abs error vs the reference image (8-bit levels)", "Gouraud vs Phong")),
    ("shadows", lambda x: (x["kind"], x["filter"]), SHADOW_SERIES, lambda x: x["kept_ms"] / x["off_ms"],
     lambda x: max(100 * x["error"], 1e-3), lambda x: str(x["size"]), "semilogy", 6,
     ("frame time / frame without shadows (map kept)", "misclassified pixels (%) vs the exact reference",
      "Shadow maps: run time against error")),
)


def plot(results: dict, directory: Path) -> list[Path]:
    """PNG plots of a run's curves and frame ratios in `directory`; none, with a note, without matplotlib."""
    try:
        import matplotlib
    except ImportError:
        print("benchmarks: matplotlib is not installed (pip install -e '.[bench]'): no plots", file=sys.stderr)
        return []
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []

    def save(fig, ax, name: str, xlabel: str, ylabel: str, title: str) -> None:
        ax.set_xlabel(xlabel), ax.set_ylabel(ylabel), ax.set_title(title)
        if name != "frames":
            ax.grid(True, which="both", alpha=0.3)
            ax.legend()
        fig.tight_layout()
        fig.savefig(directory / f"{name}.png", dpi=110)
        plt.close(fig)
        written.append(directory / f"{name}.png")

    for name, series_of, series, xs, ys, notes, scale, fontsize, labels in CURVES:
        points = results.get(name, [])
        if points:
            fig, ax = plt.subplots(figsize=(6.4, 4.2))
            for key, marker, label in series:
                chosen = [x for x in points if series_of(x) == key]
                getattr(ax, scale)([xs(x) for x in chosen], [ys(x) for x in chosen], marker, label=label)
                for x in chosen:
                    ax.annotate(notes(x), (xs(x), ys(x)), fontsize=fontsize)
            save(fig, ax, name, *labels)
    frames = results.get("small_viewport", []) + results.get("warm_frames", [])
    if frames:
        fig, ax = plt.subplots(figsize=(7.5, 4.4))
        ax.bar(range(len(frames)), [x["ratio"] for x in frames])
        ax.axhline(1.0, color="black", linewidth=0.5)
        ax.set_xticks(range(len(frames)), [f"{x['case']}\n{x['size']}" + (f" x{x['samples']}" if x.get("samples", 1) > 1
                                                                           else "") for x in frames],
                      fontsize=5, rotation=70)
        save(fig, ax, "frames", "", "renderer / floor (frame time)", "Frame time relative to the plain ModernGL floor")
    return written


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="python benchmarks/run.py", description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny sizes, one or two rounds: checks the code only")
    parser.add_argument("--output", required=True, metavar="FILE", help="Markdown file to write")
    parser.add_argument("--plot", metavar="DIR", help="also write PNG plots here (needs matplotlib)")
    parser.add_argument("--backend", choices=("auto", "egl", "osmesa"), default=None,
                        help="GL context (default: $RENDERER_GL_BACKEND or auto)")
    parser.add_argument("--section", action="append", metavar="TITLE", choices=[section[0] for section in SECTIONS],
                        help="run only this section (repeatable; default: every one): "
                             + "; ".join(f"'{section[0]}'" for section in SECTIONS))
    args = parser.parse_args(argv)
    output = Path(args.output)
    for option, directory in (("--output", output.parent), ("--plot", args.plot and Path(args.plot))):
        if directory and not directory.is_dir():
            print(f"benchmarks: error: {option}: directory does not exist: {directory}", file=sys.stderr)
            return 2
    config = CONFIGS["smoke" if args.smoke else "full"]
    command = "python benchmarks/run.py " + " ".join(shlex.quote(a) for a in argv)
    with tempfile.TemporaryDirectory(prefix="renderer-bench-") as tmp:
        bench = Bench(config, args.backend, Path(tmp), kept_memory=keep_freed_memory())
        text = document(bench, command, tuple(args.section or ()))
    if args.plot:
        written = plot(bench.results, Path(args.plot))
        print("".join(f"wrote {path}\n" for path in written), end="")
        if written:
            links = [f"![{path.stem}]({os.path.relpath(path, output.parent)})" for path in written]
            text += "\n## Plots\n\n" + "\n\n".join(links) + "\n"
    atomic_write(output, lambda handle: handle.write(text.encode()))
    print(f"wrote {output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

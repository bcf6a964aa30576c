"""The documentation benchmark: `python benchmarks/run.py [--quick] --output FILE [--plot DIR]` runs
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
    quick = {"quick": " **Quick run: few repeats, smaller sizes; not the published figures.**",
             "smoke": " **Smoke run: tiny sizes and one or two rounds; the figures mean nothing.**"}
    parts = ["# Benchmarks", "",
             f"Every figure below was produced by `{command}` (run from the repository root) on "
             f"{datetime.date.today().isoformat()}, on the machine described in the first section; times are "
             f"medians of repeated runs, and runs that are compared alternate in one process. "
             f"{kept}{quick.get(bench.config.name, '')}", ""]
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


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="python benchmarks/run.py", description=__doc__.splitlines()[0])
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument("--quick", action="store_true", help="fewer sizes and repeats: a check, not the published figures")
    kind.add_argument("--smoke", action="store_true", help="tiny sizes, one or two rounds: checks the code only")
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
    config = CONFIGS["quick" if args.quick else "smoke" if args.smoke else "full"]
    command = "python benchmarks/run.py " + " ".join(shlex.quote(a) for a in argv)
    with tempfile.TemporaryDirectory(prefix="renderer-bench-") as tmp:
        bench = Bench(config, args.backend, Path(tmp), kept_memory=keep_freed_memory())
        text = document(bench, command, tuple(args.section or ()))
    if args.plot:
        from benchmarks.plots import plot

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

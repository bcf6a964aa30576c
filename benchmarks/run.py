"""The documentation benchmark: `python benchmarks/run.py [--quick] --output FILE [--plot DIR]`.

Runs every section on the machine at hand and writes one Markdown document (and, with --plot,
PNG plots) only where it is told. Every figure in the document comes from this run; the
sentence about the machine is built from what the run detected.
"""
from __future__ import annotations

import argparse
import datetime
import os
import shlex
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

if __package__ in (None, ""):          # run as a script: make the checkout's packages importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import cold_start, frames, heap, machine, quality, skipping, tessellation, views  # noqa: E402
from renderer.heap import keep_freed_memory  # noqa: E402


@dataclass(frozen=True)
class Config:
    """Sizes and repeats of one kind of run."""
    name: str
    repeats: int                          # rounds of most alternating comparisons
    frame_seconds: float                  # about this much floor time per frame comparison...
    small_rounds: int                     # ...but at most this many rounds at 64x64
    warm_rounds: int                      # ...and this many at the larger sizes
    small_size: int = 64
    small_sphere: int = 4                 # icosphere subdivisions: 5,120 triangles
    small_views: int = 256                # Renderer.render_views of this many views at small_size
    small_processes: int = 5              # the small viewports are measured in this many fresh processes
    warm_sizes: tuple = ((640, 480), (1920, 1080))
    warm_spheres: tuple = (5, 7)          # 20,480 and 327,680 triangles
    warm_samples: tuple = (1, 4)
    warm_sets: int = 5                    # the warm frames: sets of fresh contexts per row...
    warm_set_rounds: int = 7              # ...of at least this many rounds each
    cold_repeats: int = 15
    heap_frames: int = 30                 # the heap section: timed frames per process...
    heap_rounds: int = 5                  # ...and alternating rounds of its processes (each a fresh one)
    tess_repeats: int = 9
    tess_size: tuple = (1920, 1080)
    n_values: tuple = (2, 4, 8, 16, 32, 64)
    tolerances: tuple = (0.1, 0.03, 0.01, 0.003, 0.001)   # object units; the teapot is about 6 x 3 x 4
    recursive_depths: tuple = (1, 2, 3, 4, 5)
    shading_size: tuple = (1920, 1080)
    reference_n: int = 64
    cameras: int = 200
    skip_size: tuple = (1920, 1080)
    cache_rounds: int = 7
    row_spheres: int = 100
    backface_sphere: int = 7
    tolerances_px: tuple = (0.5, 2.0)
    batch_views: int = 240                # renderer.batch views per second (benchmarks/views.py)
    batch_size: int = 256
    batch_rounds: int = 3
    batch_ray: bool = True                # a local Ray cluster too, when Ray is installed


CONFIGS = {
    "full": Config("full", repeats=15, frame_seconds=3.0, small_rounds=401, warm_rounds=101, cold_repeats=31),
    "quick": Config("quick", repeats=5, frame_seconds=0.3, small_rounds=101, warm_rounds=21,
                    warm_sizes=((640, 480),), warm_spheres=(5,), warm_sets=1, small_processes=1, cold_repeats=3,
                    heap_frames=10, heap_rounds=1, tess_repeats=3, tess_size=(640, 480), n_values=(2, 8, 32),
                    tolerances=(0.03, 0.003), recursive_depths=(3, 5),
                    shading_size=(640, 480), cameras=20, skip_size=(640, 480), cache_rounds=3, backface_sphere=5,
                    tolerances_px=(0.5,), batch_views=40, batch_rounds=1),
    # Every code path on tiny sizes with one or two rounds: checks the code, the figures mean nothing.
    "smoke": Config("smoke", repeats=2, frame_seconds=0.0, small_rounds=2, warm_rounds=2,
                    warm_sizes=((96, 72),), warm_spheres=(2,), warm_sets=2, warm_set_rounds=1, cold_repeats=1,
                    heap_frames=2, heap_rounds=1, tess_repeats=1, tess_size=(96, 72),
                    n_values=(2, 4), tolerances=(0.03,), recursive_depths=(2,), shading_size=(96, 72),
                    reference_n=8, cameras=4, skip_size=(96, 72), cache_rounds=1, row_spheres=8,
                    backface_sphere=2, tolerances_px=(2.0,), batch_views=4, batch_size=32, batch_rounds=1,
                    small_views=8, small_processes=2,
                    batch_ray=False),
}

SECTIONS = (
    ("Machine", lambda bench: machine.markdown(bench.machine)),
    ("The floor", lambda bench: bench.floor_section()),
    ("Small viewports against the floor", lambda bench: bench.if_floor(frames.small_viewport)),
    ("Warm frames against the floor", lambda bench: bench.if_floor(frames.warm_frames)),
    ("The heap", heap.heap),
    ("Cold start", cold_start.cold_start),
    ("Tessellation", tessellation.tessellation),
    ("Shading: Gouraud vs Phong", quality.shading),
    ("Matrices: float64 vs float32", quality.matrices),
    ("Skip what a scene doesn't need", skipping.skipping),
    ("Batches: views per second", lambda bench: views.markdown(views.measure(
        bench.config.batch_views, bench.config.batch_size, bench.config.batch_size, bench.config.batch_rounds,
        use_ray=bench.config.batch_ray))),
)


# The benchmark's process keeps freed memory, as the renderer command does (renderer.heap).
KEPT_NOTE = ("This process fixes glibc's malloc thresholds first (`renderer.heap.keep_freed_memory()`, as the "
             "`renderer` command does), for the floor and the renderer alike; \"The heap\" shows what that changes.")


class Bench:
    """One run: its configuration, GL backend, scratch directory, detected machine and results."""

    def __init__(self, config: Config, backend: str | None, tmp: Path, kept_memory: bool = False):
        self.config, self.backend, self.tmp, self.kept_memory = config, backend, tmp, kept_memory
        self.results: dict[str, object] = {}
        with self.renderer(8, 8) as r:
            self.machine = machine.detect(r.info)

    def renderer(self, width: int, height: int, samples: int = 1):
        from renderer.pipeline import Renderer

        return Renderer(width, height, backend=self.backend, samples=samples)

    def if_floor(self, section) -> str:
        if self.machine["backend"] != "egl":
            return f"Not measured: the floor uses EGL and this run's backend is {self.machine['backend']}."
        return section(self)

    def floor_section(self) -> str:
        if self.machine["backend"] != "egl":
            return frames.FLOOR_NOTE
        from benchmarks.floor import Floor
        from benchmarks.scenes import floor_spec, teapot_scene
        from renderer.prepare import prepare_frame

        scene = teapot_scene()
        floor = Floor(floor_spec(scene, prepare_frame(scene, 8, 8)), 8, 8)
        try:
            info = floor.info()
        finally:
            floor.close()
        return (f"{frames.FLOOR_NOTE}\n\nThe floor's context in this run: GL_RENDERER {info['GL_RENDERER']}, "
                f"GL_VERSION {info['GL_VERSION']}.")

    def document(self, command: str) -> str:
        quick = {"quick": " **Quick run: few repeats, smaller sizes; not the published figures.**",
                 "smoke": " **Smoke run: tiny sizes and one or two rounds; the figures mean nothing.**"}
        parts = ["# Benchmarks", "",
                 f"Every figure below was produced by `{command}` (run from the repository root) on "
                 f"{datetime.date.today().isoformat()}, on the machine described in the first section; times are "
                 f"medians of repeated runs, and runs that are compared alternate in one process. "
                 f"{KEPT_NOTE if self.kept_memory else ''}"
                 f"{quick.get(self.config.name, '')}", ""]
        for title, section in SECTIONS:
            started = time.perf_counter()
            text = f"## {title}\n\n{section(self)}\n"
            print(text, flush=True)
            print(f"({title}: {time.perf_counter() - started:.1f} s)\n", file=sys.stderr, flush=True)
            parts.append(text)
        return "\n".join(parts)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python benchmarks/run.py", description=__doc__.splitlines()[0])
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument("--quick", action="store_true", help="fewer sizes and repeats: a check, not the published figures")
    kind.add_argument("--smoke", action="store_true", help="tiny sizes, one or two rounds: checks the code only")
    parser.add_argument("--output", required=True, metavar="FILE", help="Markdown file to write")
    parser.add_argument("--plot", metavar="DIR", help="also write PNG plots here (needs matplotlib)")
    parser.add_argument("--backend", choices=("auto", "egl", "osmesa"), default=None,
                        help="GL backend (default: $RENDERER_GL_BACKEND or auto)")
    return parser


def _write(path: Path, text: str) -> None:
    """Write atomically: a temporary file in the same directory, then a rename."""
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = _parser().parse_args(argv)
    output = Path(args.output)
    for option, directory in (("--output", output.parent), ("--plot", args.plot and Path(args.plot))):
        if directory and not directory.is_dir():
            print(f"benchmarks: error: {option}: directory does not exist: {directory}", file=sys.stderr)
            return 2
    config = CONFIGS["quick" if args.quick else "smoke" if args.smoke else "full"]
    command = "python benchmarks/run.py " + " ".join(shlex.quote(a) for a in argv)
    with tempfile.TemporaryDirectory(prefix="renderer-bench-") as tmp:
        bench = Bench(config, args.backend, Path(tmp), kept_memory=keep_freed_memory())
        document = bench.document(command)
    if args.plot:
        from benchmarks.plots import plot

        written = plot(bench.results, Path(args.plot))
        for path in written:
            print(f"wrote {path}")
        if written:
            links = [f"![{path.stem}]({os.path.relpath(path, output.parent)})" for path in written]
            document += "\n## Plots\n\n" + "\n\n".join(links) + "\n"
    _write(output, document)
    print(f"wrote {output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

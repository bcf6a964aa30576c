"""One benchmark run: the sizes and repeats of each kind of run (Config), what its sections share
(Bench) and the machine it detects (CPU, load, GL context, versions)."""
from __future__ import annotations

import os
import platform
from dataclasses import dataclass
from pathlib import Path

from benchmarks.timing import table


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
    warm_sets: int = 9                    # the warm frames: sets of fresh contexts per row (one set in
    warm_set_rounds: int = 5              # four may come out apart)... of at least this many rounds each
    cold_repeats: int = 15
    large_size: tuple = (1920, 1080)      # the tessellation, shading and skipping frames
    tess_repeats: int = 9
    n_values: tuple = (2, 4, 8, 16, 32, 64)
    tolerances: tuple = (0.1, 0.03, 0.01, 0.003, 0.001)   # object units; the teapot is about 6 x 3 x 4
    reference_n: int = 64
    row_spheres: int = 100
    backface_sphere: int = 7
    shadow_size: tuple = (640, 480)             # the map-size sweep's frames
    shadow_error_size: tuple = (320, 240)       # its error against the reference
    shadow_map_sizes: tuple = (512, 1024, 2048, 4096, 8192)
    shadow_big_size: tuple = (1920, 1080)       # the 1080p frame of the large model
    shadow_big_sphere: int = 7                  # 327,680 triangles


CONFIGS = {
    "full": Config("full", repeats=15, frame_seconds=3.0, small_rounds=401, warm_rounds=101, cold_repeats=31),
    # Every code path on tiny sizes with one or two rounds: checks the code, the figures mean nothing.
    "smoke": Config("smoke", repeats=2, frame_seconds=0.0, small_rounds=2, warm_rounds=2,
                    warm_sizes=((96, 72),), warm_spheres=(2,), warm_sets=2, warm_set_rounds=1, cold_repeats=1,
                    tess_repeats=1, large_size=(96, 72), n_values=(2, 4), tolerances=(0.03,),
                    reference_n=8, row_spheres=8, backface_sphere=2,
                    small_views=8, small_processes=2, shadow_size=(96, 72), shadow_error_size=(64, 48),
                    shadow_map_sizes=(256, 512), shadow_big_size=(96, 72), shadow_big_sphere=2),
}


class Bench:
    """One run: its configuration, GL context kind (None: the renderer's default), scratch directory,
    detected machine and results (for the plots)."""

    def __init__(self, config: Config, context: str | None, tmp: Path, kept_memory: bool = False):
        self.config, self.context, self.tmp, self.kept_memory = config, context, tmp, kept_memory
        self.results: dict[str, object] = {}
        with self.renderer(8, 8) as r:
            self.gl_context, self.machine = r.info.backend, machine_markdown(r.info)

    def renderer(self, width: int, height: int, samples: int = 1):
        from renderer.pipeline import Renderer

        return Renderer(width, height, backend=self.context, samples=samples)


def machine_markdown(info) -> str:
    """The table of the machine detected (info: the renderer's ContextInfo: its context kind as
    `backend`, GL strings, software flag)."""
    import moderngl
    import numpy as np

    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))
    except (OSError, StopIteration):
        cpu = platform.processor() or platform.machine() or "unknown"
    load = f"{os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "unknown"
    count = os.cpu_count() or 1
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else count
    raster = "software: every frame below is rasterized on the CPUs above" if info.software else "hardware (a GPU)"
    rows = [["CPU", cpu], ["logical CPUs (usable)", f"{count} ({usable})"], ["1-minute load average at the start", load],
            ["OS", platform.platform()], ["GL context", info.backend], ["GL_RENDERER", info.renderer],
            ["GL_VERSION", info.version], ["GL_VENDOR", info.vendor], ["rasterizer", raster],
            ["Python / NumPy / ModernGL", f"{platform.python_version()} / {np.__version__} / {moderngl.__version__}"]]
    return table(["", ""], rows)

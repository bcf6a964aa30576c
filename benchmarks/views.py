"""Views per second of a dataset batch (renderer.batch): VIEWS views of the teapot at 256 x 256 in
one process, with 2 spawned workers and on a local Ray cluster of 2 CPUs, and Ray's overhead per
view. Each figure is the wall time of the whole call (Renderers, processes and actors started,
files written); a warm-up batch runs first so that every mode finds the same files cache.

    python benchmarks/views.py [--views 240] [--size 256]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import renderer  # noqa: E402
from benchmarks.machine import cpu_model, usable_cpus  # noqa: E402
from renderer.resources import default_scene_path  # noqa: E402


def timed(label: str, views: int, out: Path, **options) -> float:
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    result = renderer.batch([default_scene_path()], views, out, progress=None, **options)
    seconds = time.perf_counter() - start
    assert result.ok and result.rendered == views, result.summary()
    print(f"{label:<34} {views} views in {seconds:6.2f} s = {views / seconds:6.1f} views/s", flush=True)
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=240)
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()
    size = dict(width=args.size, height=args.size)
    with renderer.Renderer(8, 8) as probe:
        gl = probe.info.renderer if probe.info else "?"
    print(f"machine: {cpu_model()}, {usable_cpus()} usable CPUs, load {os.getloadavg()[0]:.2f}; GL: {gl}")
    print(f"batch of the teapot at {args.size} x {args.size}, {args.views} views, color only")
    with tempfile.TemporaryDirectory(prefix="renderer-views-") as tmp:
        out = Path(tmp) / "out"
        timed("warm-up (one process)", 16, out, **size)
        one = timed("one process", args.views, out, **size)
        timed("--workers 2 (spawn)", args.views, out, workers=2, **size)
        try:
            import ray
        except ImportError:
            print("--ray: not measured (pip install 'renderer[ray]')")
            return
        start = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        print(f"{'ray.init(num_cpus=2)':<34} {time.perf_counter() - start:6.2f} s (not in the figures below)")
        try:
            timed("--ray, 2 actors", args.views, out, ray=True, **size)
            ray_one = timed("--ray, 1 actor", args.views, out, ray=True, workers=1, **size)
        finally:
            ray.shutdown()
        overhead = (ray_one - one) / args.views
        print(f"Ray overhead per view (1 actor against one process): {overhead * 1000:.2f} ms "
              f"(actor start and {args.views} views' files sent back to the driver)")


if __name__ == "__main__":
    main()

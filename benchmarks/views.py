"""Views per second of a dataset batch (renderer.batch): VIEWS views of the teapot at 256 x 256 in
one process, with 2 spawned workers and on a local Ray cluster of 2 CPUs, and Ray's overhead per
view. Each time is the wall time of the whole call (Renderers, processes and actors started, files
written); each mode runs ROUNDS times, alternating with the others, and the best round counts (the
machine may be shared). Ray's overhead is its one-actor batch against the one-process batch, both
measured while the Ray cluster is up.

    python benchmarks/views.py [--views 240] [--size 256] [--rounds 3]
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


def timed(views: int, out: Path, **options) -> float:
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    result = renderer.batch([default_scene_path()], views, out, progress=None, **options)
    seconds = time.perf_counter() - start
    assert result.ok and result.rendered == views, result.summary()
    return seconds


def best_of(modes: dict[str, dict], views: int, out: Path, rounds: int) -> dict[str, float]:
    """The fastest of `rounds` runs of each mode, the modes alternating within each round."""
    times: dict[str, list[float]] = {label: [] for label in modes}
    for _ in range(rounds):
        for label, options in modes.items():
            times[label].append(timed(views, out, **options))
    for label, runs in times.items():
        shown = ", ".join(f"{t:.2f}" for t in runs)
        print(f"{label:<28} {views / min(runs):6.1f} views/s  (best of {shown} s)", flush=True)
    return {label: min(runs) for label, runs in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=240)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    size = dict(width=args.size, height=args.size)
    with renderer.Renderer(8, 8) as probe:
        gl = probe.info.renderer if probe.info else "?"
    print(f"machine: {cpu_model()}, {usable_cpus()} usable CPUs, load {os.getloadavg()[0]:.2f}; GL: {gl}")
    print(f"batch of the teapot at {args.size} x {args.size}, {args.views} views, color only")
    with tempfile.TemporaryDirectory(prefix="renderer-views-") as tmp:
        out = Path(tmp) / "out"
        timed(16, out, **size)                                   # warm-up: imports, files cache
        best_of({"one process": size, "--workers 2 (spawn)": dict(workers=2, **size)}, args.views, out,
                args.rounds)
        try:
            import ray
        except ImportError:
            print("--ray: not measured (pip install 'renderer[ray]')")
            return
        start = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        print(f"ray.init(num_cpus=2): {time.perf_counter() - start:.2f} s (in no figure)")
        try:
            best = best_of({"--ray, 2 actors": dict(ray=True, **size),
                            "--ray, 1 actor": dict(ray=True, workers=1, **size),
                            "one process (Ray up)": size}, args.views, out, args.rounds)
            # A batch of one view: what a Ray batch costs before its first view (the actor's
            # process and Renderer) against a Renderer made in this process.
            single = {label: min(timed(1, out, **options) for _ in range(args.rounds))
                      for label, options in (("ray", dict(ray=True, workers=1, **size)), ("here", size))}
        finally:
            ray.shutdown()
        overhead = (best["--ray, 1 actor"] - best["one process (Ray up)"]) / args.views
        fixed = single["ray"] - single["here"]
        print(f"Ray overhead per view (1 actor against one process): {overhead * 1000:.2f} ms over "
              f"{args.views} views; of it, starting the actor: {fixed:.2f} s once "
              f"({fixed / args.views * 1000:.2f} ms a view), the rest "
              f"{overhead * 1000 - fixed / args.views * 1000:.2f} ms a view (tasks, files sent to the driver)")
        print(f"load at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

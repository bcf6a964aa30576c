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


def measure(views: int, width: int, height: int, rounds: int, use_ray: bool = True) -> dict:
    """Seconds of each batch mode (the best round), Ray's start and overhead; Ray only when asked
    for and installed."""
    size = dict(width=width, height=height)
    result: dict = {"views": views, "width": width, "height": height, "rounds": rounds}
    with tempfile.TemporaryDirectory(prefix="renderer-views-") as tmp:
        out = Path(tmp) / "out"
        timed(min(views, 16), out, **size)                      # warm-up: imports, files cache
        result["modes"] = best_of({"one process": size, "--workers 2 (spawn)": dict(workers=2, **size)},
                                  views, out, rounds)
        if not use_ray:
            return result
        try:
            import ray
        except ImportError:
            result["ray"] = "not installed (pip install 'renderer[ray]')"
            return result
        start = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        result["ray_init"] = time.perf_counter() - start
        try:
            best = best_of({"--ray, 2 actors": dict(ray=True, **size),
                            "--ray, 1 actor": dict(ray=True, workers=1, **size),
                            "one process (Ray up)": size}, views, out, rounds)
            # A batch of one view: what a Ray batch costs before its first view (the actor's
            # process and Renderer) against a Renderer made in this process.
            single = {label: min(timed(1, out, **options) for _ in range(rounds))
                      for label, options in (("ray", dict(ray=True, workers=1, **size)), ("here", size))}
        finally:
            ray.shutdown()
        result["modes"].update(best)
        result["ray_overhead"] = (best["--ray, 1 actor"] - best["one process (Ray up)"]) / views
        result["ray_actor_start"] = single["ray"] - single["here"]
        return result


def markdown(result: dict) -> str:
    views = result["views"]
    rows = ["| mode | seconds for the batch | views per second |", "|---|---:|---:|"]
    rows += [f"| {label} | {seconds:.2f} | {views / seconds:.1f} |" for label, seconds in result["modes"].items()]
    text = (f"`renderer.batch` of the default teapot scene, {views} views at {result['width']} x "
            f"{result['height']}, colour only, PNG files written: the wall time of the whole call (Renderers, "
            f"processes and actors started, files written), the best of {result['rounds']} rounds with the "
            f"modes alternating.\n\n" + "\n".join(rows) + "\n")
    if isinstance(result.get("ray"), str):
        return text + f"\nRay: {result['ray']}.\n"
    if "ray_overhead" in result:
        overhead, start = result["ray_overhead"], result["ray_actor_start"]
        text += (f"\nRay on a local cluster of 2 CPUs (`ray.init` took {result['ray_init']:.2f} s, in no figure "
                 f"above): its overhead per view, one actor against one process with the cluster up, is "
                 f"{overhead * 1000:.2f} ms, of which starting the actor (its process and Renderer) is "
                 f"{start:.2f} s once ({start / views * 1000:.2f} ms a view over this batch). Each actor "
                 f"owns one Renderer and prepares, draws, reads back and encodes its views on its own; the "
                 f"driver receives the encoded files and writes them, and schedules the tasks: those are "
                 f"the serial parts when one actor runs per GPU.\n")
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=240)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    with renderer.Renderer(8, 8) as probe:
        gl = probe.info.renderer if probe.info else "?"
    print(f"machine: {cpu_model()}, {usable_cpus()} usable CPUs, load {os.getloadavg()[0]:.2f}; GL: {gl}")
    print(markdown(measure(args.views, args.size, args.size, args.rounds)))


if __name__ == "__main__":
    main()

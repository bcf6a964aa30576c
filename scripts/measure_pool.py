"""Figures for renderer.render() under threads, fork and many sizes (issue: threads and limits).

Prints: frames from THREADS threads x FRAMES frames that differ from a single-threaded render
and the errors raised; the time a forked child takes to get its ContextError; RSS and live GL
contexts after rendering SIZES distinct sizes. Usage: python scripts/measure_pool.py [--backend egl]
"""
import argparse
import gc
import multiprocessing
import os
import threading
import time
from collections import Counter

import numpy as np

import renderer

SCENE = {"objects": [{"mesh": "sphere", "material": "red"}, {"mesh": "cube", "translate": [1.5, 0, -1]}],
         "materials": {"red": {"diffuse": [0.9, 0.2, 0.1]}},
         "lights": [{"type": "point", "position": [2, 3, 5]}]}


def rss_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def live_contexts() -> int:
    """Native contexts still alive: GLContext objects not yet released."""
    from renderer.context import GLContext

    gc.collect()
    return sum(isinstance(o, GLContext) and not o.released for o in gc.get_objects())


def threads(backend, n_threads: int, frames: int) -> None:
    expected = renderer.render(SCENE, 96, 72, backend=backend).color
    differing, errors = [0], Counter()

    def worker():
        for _ in range(frames):
            try:
                if not np.array_equal(renderer.render(SCENE, 96, 72, backend=backend).color, expected):
                    differing[0] += 1
            except Exception as error:  # noqa: BLE001 - counted and reported
                errors[type(error).__name__] += 1

    workers = [threading.Thread(target=worker) for _ in range(n_threads)]
    start = time.perf_counter()
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    print(f"threads: {n_threads} x {frames} frames at 96x72 in {time.perf_counter() - start:.2f} s: "
          f"{differing[0]} differ from the single-threaded frame, errors {dict(errors)}")


def _child(backend, queue):
    start = time.perf_counter()
    try:
        renderer.render(SCENE, 96, 72, backend=backend)
        queue.put(("rendered", time.perf_counter() - start))
    except Exception as error:  # noqa: BLE001 - reported
        queue.put((f"{type(error).__name__}: {error}", time.perf_counter() - start))


def fork(backend) -> None:
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_child, args=(backend, queue))
    child.start()
    child.join(30)
    if child.is_alive():
        child.kill()
        print("fork: the child hung (killed after 30 s)")
        return
    what, seconds = queue.get(timeout=5)
    print(f"fork: child answered in {seconds * 1e3:.2f} ms with {what[:120]}...")


def sizes(backend, count: int) -> None:
    before = rss_mb()
    for i in range(count):
        renderer.render(SCENE, 40 + i, 30 + i, backend=backend)
    print(f"sizes: {count} distinct sizes: RSS {before:.0f} MB -> {rss_mb():.0f} MB, "
          f"{live_contexts()} live GL contexts")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default=None)
    parser.add_argument("--threads", type=int, default=4)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--sizes", type=int, default=300)
    args = parser.parse_args()
    threads(args.backend, args.threads, args.frames)
    fork(args.backend)
    sizes(args.backend, args.sizes)


if __name__ == "__main__":
    main()

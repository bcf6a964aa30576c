"""Timing and table helpers: alternating runs (the order rotating each round, so that a burst of
load elsewhere hits every run alike), medians, Markdown tables."""
from __future__ import annotations

import time

import numpy as np


def median_ms(samples) -> float:
    return 1e3 * float(np.median(samples))


def alternate(functions: dict, repeats: int, warmup: int = 1) -> dict[str, list[float]]:
    """Seconds per call of each function, run in turn `repeats` times (the order rotating) after `warmup` untimed ones."""
    names = list(functions)
    for name in names * warmup:
        functions[name]()
    times = {name: [] for name in names}
    for round_ in range(repeats):
        shift = round_ % len(names)
        for name in names[shift:] + names[:shift]:
            start = time.perf_counter()
            functions[name]()
            times[name].append(time.perf_counter() - start)
    return times


def medians(functions: dict, repeats: int, warmup: int = 1) -> dict[str, float]:
    """The median ms per call of each function, the functions alternating (see `alternate`)."""
    return {name: median_ms(seconds) for name, seconds in alternate(functions, repeats, warmup).items()}


def rendering(renderer, prepared: dict) -> dict:
    """For each prepared frame, a function drawing it (`render_prepared`) with `renderer`."""
    return {key: (lambda frame: lambda: renderer.render_prepared(frame))(frame) for key, frame in prepared.items()}


def rounds_for(function, least: int, most: int, seconds: float) -> int:
    """Rounds giving about `seconds` of `function` (its second call timed: the first may compile), in [least, most]."""
    function()
    start = time.perf_counter()
    function()
    once = max(time.perf_counter() - start, 1e-6)
    return int(min(most, max(least, seconds / once)))


def table(headers: list[str], rows: list[list], right: tuple[int, ...] = ()) -> str:
    """A Markdown table of cells formatted by the caller, the columns numbered in `right` right-aligned."""
    rule = "|" + "|".join("---:" if i in right else "---" for i in range(len(headers))) + "|"
    lines = ["| " + " | ".join(headers) + " |", rule]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def f(value: float, digits: int = 2) -> str:
    return f"{value:.{digits}f}"

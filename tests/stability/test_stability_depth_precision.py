"""Depth precision: where each depth mapping stops separating two parallel planes.

Renders the study of tests/stability/precision.py (two camera-facing planes a relative gap apart at
distances 1e-1 .. 1e6, near = 0.01) on the GPU path, records the table for docs/stability.md
and checks it against what the formats predict: reverse-Z with float32 depth separates a
fixed relative gap at every distance, the standard mappings only over the first few decades.
"""
from __future__ import annotations

import math

import numpy as np

import precision

DEPTH = ("color", "depth")   # the outputs of a frame with depth

DISTANCES = [10.0 ** k for k in range(-1, 7)]           # 1e-1 .. 1e6
REL_GAPS = [10.0 ** (-k / 2.0) for k in range(0, 17)]    # 1 .. 1e-8 in half decades
NEAR = 0.01
FIXED_GAP = 1e-4                                         # the relative gap of the range test


def test_depth_precision_table(renderer_for, stability_case, stability_figure):
    case = stability_case(
        "depth precision: two planes, gap/d fixed at 1e-4, d = 1e-1 .. 1e6, near 0.01",
        "reverse-Z (D32F, far inf) separates at every d; standard (D24, far 1e7 / inf) fails from "
        "some d on; reverse-Z covers >= 4 more decades")
    renderer = renderer_for(32, 32)
    table = precision.depth_separation_table(renderer, DISTANCES, REL_GAPS, near=NEAR)
    stability_figure("depth_table", precision.format_depth_table(DISTANCES, table))

    def separated(name):
        gaps = table[name]
        return [g is not None and g <= FIXED_GAP for g in gaps]

    reverse = separated(precision.DEPTH_MAPPINGS[2].name)
    assert all(reverse), f"reverse-Z lost the planes: {table}"
    for mapping in precision.DEPTH_MAPPINGS[:2]:
        standard = separated(mapping.name)
        # Separated over a prefix of the range, then lost for good.
        last = max((i for i, ok in enumerate(standard) if ok), default=-1)
        assert all(standard[: last + 1]) and not any(standard[last + 1:]), table
        assert sum(reverse) - sum(standard) >= 4, (mapping.name, table)
    # The standard mappings' resolvable gap follows the D24 model: relative gap ~ d / (n 2^24),
    # growing by 10x per decade, within a factor ~10 either way.
    model = [d / (NEAR * 2.0 ** 24) for d in DISTANCES]
    for mapping in precision.DEPTH_MAPPINGS[:2]:
        for g, m in zip(table[mapping.name], model):
            if g is not None and g < 1.0:
                assert m / 10.0 <= g <= m * 30.0, (mapping.name, g, m)
    # Reverse-Z: the float32 rounding of the model-view translation (~1e-7) everywhere.
    assert max(table[precision.DEPTH_MAPPINGS[2].name]) <= 1e-6
    standard_reach = max(d for d, ok in zip(DISTANCES, separated(precision.DEPTH_MAPPINGS[0].name)) if ok)
    case.observed = (f"standard separates 1e-4 up to d = {standard_reach:g}; reverse-Z at every d "
                     f"(worst gap {max(table[precision.DEPTH_MAPPINGS[2].name]):.0e})")


def test_near_plane_wins_is_strict(renderer_for, stability_case):
    """The study's probe itself: equal depths (gap 0 after float32 rounding) must count as a loss,
    a gap of the whole distance as a win, for every mapping."""
    case = stability_case("depth precision probe: gap rounding to 0 / gap = d",
                          "loss (far plane drawn first keeps ties) / win, for every mapping")
    renderer = renderer_for(32, 32)
    for mapping in precision.DEPTH_MAPPINGS:
        # 1e-9 relative is below float32's spacing: both planes land at the same depth.
        assert not precision.near_plane_wins(renderer, 10.0, 1e-8, mapping, NEAR), mapping
        assert precision.near_plane_wins(renderer, 10.0, 10.0, mapping, NEAR), mapping
    frame = renderer.render(precision.two_plane_scene(10.0, 10.0, precision.DEPTH_MAPPINGS[2]), outputs=DEPTH)
    # Reverse-Z stores n / z: the nearer plane's depth, 0.01 / 10, to float32 precision.
    assert math.isclose(float(np.median(frame.depth)), NEAR / 10.0, rel_tol=1e-6)
    case.observed = "ties lose, gap = d wins; reverse-Z depth = n/z"

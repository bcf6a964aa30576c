"""Depth ties: coplanar triangles that the GPU and the reference may order either way are in the
reference's exclusion mask, and nothing else joins it (reference.DEPTH_TIE_STEPS)."""
from __future__ import annotations

import numpy as np

from renderer import reference
from renderer.compare import compare
from renderer.prepare import prepare_frame
from renderer.scene import Scene, load_scene
from renderer.resources import scenes_dir


def coarse_teapot() -> Scene:
    """subdivisions = 1: the handle's and spout's inner and outer patches become the same
    quads with opposite windings, drawn at exactly equal depth."""
    d = load_scene(scenes_dir() / "teapot.toml").to_dict()
    d["objects"][0].pop("tolerance_px", None)
    d["objects"][0]["subdivisions"] = 1
    return Scene.from_dict(d)


def tie_pixels(prepared) -> np.ndarray:
    """(H, W) bool, rows top first: pixels whose two nearest fragments have equal stored depth,
    computed here from the reference's own fragments by brute force (a pixel loop)."""
    draw = prepared.draws[0]
    geometry = reference._draw_geometry(draw, prepared)
    tri, x, y = reference.rasterize(geometry.X, geometry.Y, prepared.width, prepared.height)
    parent = geometry.parent[tri]
    indices = draw.mesh.indices.astype(np.int64)
    b = reference._barycentrics(geometry.clip, indices, parent, x, y, prepared.width, prepared.height)
    z = reference.stored_depth(reference._window_depth(geometry.clip, indices, parent, b, False), False)
    ties = np.zeros((prepared.height, prepared.width), dtype=bool)
    for px in np.unique(y * prepared.width + x):
        depths = np.sort(z[y * prepared.width + x == px])
        if len(depths) > 1 and depths[1] - depths[0] <= reference.DEPTH_TIE_STEPS:
            ties[px // prepared.width, px % prepared.width] = True
    return ties[::-1]


def test_coplanar_quads_are_excluded_and_the_rest_matches(renderer_for):
    prepared = prepare_frame(coarse_teapot(), 160, 120)
    gpu = renderer_for(160, 120).render_prepared(prepared)
    expected = reference.render_prepared(prepared)
    ties = tie_pixels(prepared)
    assert ties.sum() > 50, "the coarse teapot must have depth ties to test"
    assert expected.edge_mask[ties].all()
    report = compare(gpu, expected, exclude=expected.edge_mask, background=None)
    assert report.passed, str(report)


def test_a_smooth_teapot_has_no_ties():
    """A tessellated teapot has no coincident surfaces: the tie test adds nothing to its mask."""
    prepared = prepare_frame(load_scene(scenes_dir() / "teapot.toml"), 80, 60)
    assert not tie_pixels(prepared).any()

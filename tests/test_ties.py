"""Ties the reference masks, as it masks depth ties: a pixel centre next to an edge across which
the shading jumps (the GPU may snap a vertex to the neighbouring 1/256-pixel step and put the
centre in the other triangle), and a nearest-filtered texel coordinate next to a texel boundary
(the GPU interpolates uv in float32)."""
from __future__ import annotations

import numpy as np
import pytest

import renderer
from renderer import reference
from renderer.backends import open_backend
from renderer.compare import compare
from renderer.prepare import prepare_frame

SIZE = 16


def folded_pair(distance: float) -> renderer.Mesh:
    """Two triangles sharing the edge A-B, folded along it (the far one tilted back in z), the
    edge passing `distance` pixels above the pixel centre (7.5, 4.5) of GL's window (the camera
    below maps world x, y to window pixels)."""
    slope = 0.5
    offset = distance * np.hypot(1.0, slope)                    # vertical shift for that distance
    line = lambda x: 4.5 + offset + slope * (x - 7.5)            # noqa: E731
    a, b = (0.5, line(0.5), 0.0), (15.5, line(15.5), 0.0)
    below, above = (8.0, -6.0, 0.0), (8.0, 15.5, -3.0)
    return renderer.Mesh([a, b, below, above], [[0, 2, 1], [0, 1, 3]])


def frame_of(mesh, shading: str):
    scene = {"camera": {"projection": "ortho", "left": 0, "right": SIZE, "bottom": 0, "top": SIZE,
                        "eye": [0, 0, 5], "target": [0, 0, 0], "near": 0.1, "far": 20},
             "lights": [{"type": "directional", "direction": [0.3, 0.2, -1]}],
             "objects": [{"mesh": mesh, "shading": shading, "two_sided": True}]}
    return reference.render_prepared(prepare_frame(renderer.Scene.from_dict(scene), SIZE, SIZE))


def test_a_centre_next_to_a_flat_shading_edge_is_a_tie():
    row, col = SIZE - 1 - 4, 7                                  # GL row 4 from the top
    near = frame_of(folded_pair(0.0002), "flat")
    assert near.edge_mask[row, col]
    far = frame_of(folded_pair(0.05), "flat")                   # well beyond the snapping's reach
    assert not far.edge_mask[row, col]
    # Welded by index, Phong shading is continuous across the edge: no tie to mask.
    assert not frame_of(folded_pair(0.0002), "phong").edge_mask[row, col]
    # The two sides really differ: a centre on the wrong side would be a different colour.
    colour = near.color[row, col, :3].astype(int)
    assert np.abs(colour - near.color[row - 2, col, :3].astype(int)).max() > 10


def test_discontinuous_edges_are_those_not_shared_by_index():
    jumps = reference.discontinuous_edges(np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]]))
    # 0-1, 1-2, 2-3, 3-0 and the lone triangle's edges are boundaries; 2-0 joins the first two.
    assert jumps.tolist() == [[True, True, False], [False, True, True], [True, True, True]]


def textured_floor(texels: int = 64):
    rng = np.random.default_rng(3)
    texture = rng.integers(0, 256, (texels, texels, 4), dtype=np.uint8)
    texture[..., 3] = 255
    corners = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], float) * 4
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * 3.3            # repeats, not dyadic
    mesh = renderer.Mesh(corners, [[0, 2, 1], [0, 3, 2]], uvs=uvs)
    return {"lights": [], "ambient": [1, 1, 1],
            "materials": {"t": {"ambient": [1, 1, 1], "diffuse": [0, 0, 0], "texture": texture,
                                "texture_filter": "nearest"}},
            "objects": [{"mesh": mesh, "material": "t"}]}


def test_a_texel_coordinate_next_to_a_boundary_is_a_tie():
    scene = renderer.Scene.from_dict({**textured_floor(), "camera": {"eye": [0.3, 1.2, 4.0]}})
    prepared = prepare_frame(scene, 40, 30)
    shader = reference._DrawShader(prepared.draws[0], prepared)
    ties = shader._texel_ties(np.array([[423.000047 / 64, 0.3], [423.01 / 64, 0.3], [0.3, 17.0 / 64]]))
    assert ties.tolist() == [True, False, True]


# Cameras of the receding floor whose nearest-filtered texels llvmpipe resolves the other way at
# one pixel each (found by a search; the masks must cover them).
TIED_CAMERAS = [{"eye": [-0.7041, 1.8923, 3.2113], "target": [-0.4, 0.0, 0.0]},
                {"eye": [0.3407, 1.2686, 5.4502], "target": [0.0, 0.0, 0.0]}]


@pytest.mark.parametrize("camera", TIED_CAMERAS)
def test_the_gpu_agrees_off_the_masks_on_nearest_texel_ties(renderer_for, camera, monkeypatch):
    r = renderer_for(160, 120)
    prepared = r.prepare({**textured_floor(), "camera": camera})
    gpu = r.render_prepared(prepared)
    expected = reference.render_prepared(prepared)
    report = compare(gpu, expected, max_abs=2, exclude=expected.edge_mask, background=None)
    assert report.passed, str(report)
    if "llvmpipe" in gpu.gl_renderer:       # where these cameras were found: without the tie mask it fails
        monkeypatch.setattr(reference, "TEXEL_TIE_ULPS", 0)
        unmasked = reference.render_prepared(prepared)
        assert not compare(gpu, unmasked, max_abs=2, exclude=unmasked.edge_mask, background=None).passed

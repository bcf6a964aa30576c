"""The GPU path (EGL and OSMesa) against the NumPy reference, pixel by pixel.

Hand-made frames on llvmpipe's 1/256 sub-pixel grid must match exactly in coverage
(fill rule, shared edges, culling, clipping) and in the depth formats (D24 ties and
rounding, float32 reverse-Z, read-back); lit scenes must agree within 2/255 per
channel off the reference's silhouette mask, with coverage differences only there.
"""
from __future__ import annotations

import numpy as np
import pytest

from helpers import (REVERSE_Z_PAIRS, d24_pair_expectation, depth_pairs_frame, frame, item,
                     light_towards_viewer, material, pair_winners, perspective_setup)
from renderer import reference
from renderer.compare import DEFAULT_MAX_ABS, DEFAULT_MAX_COVERAGE_FRACTION, compare
from renderer.prepare import prepare_frame
from renderer.resources import scenes_dir
from renderer.scene import as_scene
from renderer.shading import LIGHT_DIRECTIONAL, EyeLight, to_unorm8

DEPTH = ("color", "depth")   # the outputs of a frame with depth

S = reference.SUBPIXEL
MAX_ABS = DEFAULT_MAX_ABS   # 8-bit levels off silhouettes: float32 GPU arithmetic against float64


# A light that adds nothing: the emissive-only frames below carry it so that the shader keeps
# its normal input (with no light at all the GLSL compiler drops in_normal; see
# test_scene_without_lights for that case on its own).
BLACK_LIGHT = EyeLight(kind=LIGHT_DIRECTIONAL, position=np.array([0.0, 0.0, 1.0]), axis=np.zeros(3),
                       ambient=np.zeros(3), diffuse=np.zeros(3), specular=np.zeros(3),
                       attenuation=np.array([1.0, 0.0, 0.0]), cos_cutoff=-1.0, exponent=0.0)


def gpu_and_reference(renderer_for, prepared, outputs=None):
    gpu = renderer_for(prepared.width, prepared.height).render_prepared(prepared, outputs)
    return gpu, reference.render_prepared(prepared, outputs)


def assert_same_image(gpu, ref, prepared):
    """Bit-exact on llvmpipe, whose rasterizer, rounding and blending the reference reproduces
    (coverage first, so a failure says where). Hardware has its own fill-rule tie breaks,
    sub-pixel precision and blend arithmetic: there the issue's tolerances apply instead."""
    if "llvmpipe" not in gpu.gl_renderer:
        assert_matches_reference(gpu, ref, prepared, f"hand-made frame on {gpu.gl_renderer}")
        return
    bg = to_unorm8(prepared.background)
    gpu_covered = (gpu.color != bg).any(axis=-1)
    ref_covered = (ref.color != bg).any(axis=-1)
    where = np.argwhere(gpu_covered != ref_covered)
    assert where.size == 0, f"coverage differs at (row, col) {where[:10].tolist()} of {len(where)}"
    np.testing.assert_array_equal(gpu.color, ref.color)


def assert_matches_reference(gpu, ref, prepared, label):
    background = tuple(int(v) for v in to_unorm8(prepared.background))
    report = compare(gpu.color, ref.color, max_abs=MAX_ABS, max_coverage_fraction=DEFAULT_MAX_COVERAGE_FRACTION, exclude=ref.edge_mask,
                     background=background)
    assert report.passed, f"{label}\n{report}"


# --- exact cases ----------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_random_subpixel_triangles_cover_the_same_pixels(renderer_for, seed):
    """Triangles of both windings with vertices on the 1/256 grid, some far outside the view
    (so the GPU clips them), each blended at alpha 0.5: any pixel drawn twice would show."""
    rng = np.random.default_rng(seed)
    size = (61, 47)
    draws = []
    for k in range(12):
        spread = 3.0 if k % 4 else 40.0
        v = rng.integers(int(-spread * S), int((size[0] + spread) * S), size=(3, 2)) / S
        v[:, 1] = rng.integers(int(-spread * S), int((size[1] + spread) * S), size=3) / S
        colour = rng.random(3)
        draws.append(item([(x, y, 0.0) for x, y in v], [[0, 1, 2]], size=size,
                          mat=material(emissive=colour, alpha=0.5)))
    prepared = frame(draws, size, lights=[BLACK_LIGHT])
    gpu, ref = gpu_and_reference(renderer_for, prepared)
    assert_same_image(gpu, ref, prepared)


@pytest.mark.parametrize("seed", range(3))
def test_shared_edges_are_drawn_once_on_the_gpu_too(renderer_for, seed):
    """A jittered triangulation of a square, half transparent: one coverage per pixel on both."""
    rng = np.random.default_rng(seed)
    n, size = 9, (40, 40)
    g = np.linspace(3.5, 35.5, n)
    gx, gy = np.meshgrid(g, g, indexing="xy")
    jitter = np.round(rng.uniform(-0.75, 0.75, size=(n, n, 2)) * 2) / 2   # often exactly on centres
    jitter[[0, -1], :, 1] = 0.0
    jitter[:, [0, -1], 0] = 0.0
    p = (np.stack([gx, gy], axis=-1) + jitter).reshape(-1, 2)
    tris = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i
            tris += [[a, b, c], [a, c, d]] if rng.random() < 0.5 else [[a, b, d], [b, c, d]]
    draw = item([(x, y, 0.0) for x, y in p], tris, size=size, mat=material(emissive=(1.0, 1.0, 1.0), alpha=0.5))
    prepared = frame([draw], size, lights=[BLACK_LIGHT])
    gpu, ref = gpu_and_reference(renderer_for, prepared)
    assert_same_image(gpu, ref, prepared)
    assert len(np.unique(ref.color[..., 0])) == 2       # background and "blended exactly once"


@pytest.mark.parametrize("cull_back", [False, True])
@pytest.mark.parametrize("mirrored", [False, True])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_winding_culling_and_two_sided_lighting_match(renderer_for, cull_back, mirrored, shading):
    size = (32, 16)
    positions = [(1.5, 1.5, 0), (14.5, 1.5, 0), (1.5, 14.5, 0), (17.5, 1.5, 0), (17.5, 14.5, 0), (30.5, 1.5, 0)]
    mat = material(ambient=(0.2, 0.2, 0.2), diffuse=(0.5, 0.7, 0.9))
    lights = [light_towards_viewer(ambient=(1.0, 1.0, 1.0))]
    for two_sided in (False, True):
        draw = item(positions, [[0, 1, 2], [3, 4, 5]], size=size, mat=mat, shading=shading,
                    cull_back=cull_back and not two_sided, mirrored=mirrored, two_sided=two_sided)
        prepared = frame([draw], size, lights=lights)
        gpu, ref = gpu_and_reference(renderer_for, prepared)
        assert_same_image(gpu, ref, prepared)


def test_flat_shading_provoking_vertex_matches(renderer_for):
    size = (24, 24)
    nz = [0.9, 0.6, 0.3]
    normals = [(np.sqrt(1 - z * z), 0.0, z) for z in nz]
    draw = item([(1.5, 1.5, 0), (22.5, 1.5, 0), (1.5, 22.5, 0)], [[0, 1, 2]], normals=normals, size=size,
                mat=material(diffuse=(1.0, 1.0, 1.0)), shading="flat")
    prepared = frame([draw], size, lights=[light_towards_viewer()])
    gpu, ref = gpu_and_reference(renderer_for, prepared)
    assert_same_image(gpu, ref, prepared)


def test_alpha_blending_matches_in_8_bits(renderer_for):
    size = (24, 16)
    quad = [[0, 1, 2], [0, 2, 3]]

    def rect(x0, x1, z, emissive, alpha):
        return item([(x0, 1, z), (x1, 1, z), (x1, 15, z), (x0, 15, z)], quad, size=size,
                    mat=material(emissive=emissive, alpha=alpha))

    wall = rect(0, 6, 0.0, (0.1, 0.3, 0.9), 1.0)
    draws = [wall, rect(2, 14, 0.5, (1.0, 0.1, 0.0), 0.5), rect(8, 20, 0.7, (0.0, 0.9, 0.3), 0.3),
             rect(12, 23, -0.5, (0.7, 0.7, 0.2), 0.65)]
    for background in ((0.2, 0.4, 0.6, 1.0), (0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 0.5)):
        prepared = frame(draws, size, background=background, lights=[BLACK_LIGHT])
        gpu, ref = gpu_and_reference(renderer_for, prepared)
        assert_same_image(gpu, ref, prepared)


def test_near_plane_clipping_and_depth_match(renderer_for):
    width, height = 64, 48
    P = perspective_setup(width, height, 60.0, 2.0, 20.0)
    positions = [(-3.0, -1.0, 2.0), (3.0, -1.0, 2.0), (0.0, -1.0, -15.0)]    # two vertices behind the eye
    # Colours clear of 8-bit ties (k + 0.5) / 255, where float32 interpolation may round either way.
    draw = item(positions, [[0, 2, 1]], mvp=P, size=(width, height), mat=material(emissive=(0.31, 0.62, 0.93)))
    prepared = frame([draw], (width, height), projection=P, lights=[BLACK_LIGHT])
    gpu, ref = gpu_and_reference(renderer_for, prepared, outputs=DEPTH)
    exact = "llvmpipe" in gpu.gl_renderer          # see assert_same_image
    report = compare(gpu.color, ref.color, max_abs=0 if exact else MAX_ABS,
                     max_coverage_fraction=0.0 if exact else 0.001, exclude=ref.edge_mask)
    assert report.passed, str(report)
    covered = ref.depth < 1.0
    np.testing.assert_allclose(gpu.depth[covered], ref.depth[covered], rtol=0, atol=1e-6)  # 24-bit depth


def test_d24_depth_test_and_read_back_match(renderer_for):
    """Near-coplanar quads whose D24 values tie, or differ by one, where float64 (and float32)
    depth would always let the nearer one win; a quad whose depth rounds to the cleared 1.0."""
    pairs, winners = d24_pair_expectation()
    prepared = depth_pairs_frame(pairs, lights=[BLACK_LIGHT])
    gpu, ref = gpu_and_reference(renderer_for, prepared, outputs=DEPTH)
    assert pair_winners(gpu) == winners                  # the closed form, on the GPU itself
    assert_same_image(gpu, ref, prepared)
    if "llvmpipe" in gpu.gl_renderer:                    # glReadPixels(GL_FLOAT) of D24, bit for bit
        np.testing.assert_array_equal(gpu.depth.view(np.uint32), ref.depth.view(np.uint32))


def test_reverse_z_float32_depth_matches(renderer_for):
    """Clip z that float32 rounds onto the first quad's depth (a tie, the first stays) or one
    step past it (GREATER passes); and a pair that D24 would tie but float32 separates."""
    prepared = depth_pairs_frame([(a, b) for a, b, _ in REVERSE_Z_PAIRS], reverse_z=True, lights=[BLACK_LIGHT])
    gpu, ref = gpu_and_reference(renderer_for, prepared, outputs=DEPTH)
    assert pair_winners(gpu) == [w for _, _, w in REVERSE_Z_PAIRS]
    assert_same_image(gpu, ref, prepared)
    np.testing.assert_array_equal(gpu.depth.view(np.uint32), ref.depth.view(np.uint32))


def far_object_scene(reverse_z: bool) -> dict:
    """A large square at eye distance 1e3 and a small one at 1 (near 1e-6, far 1e9): standard
    window depth 1 - n/z is 1 - 1e-9 for the far one, which float32 rounds to 1.0."""
    def square(distance, half, x, material):
        return {"mesh": "plane", "material": material, "rotate": [90.0, 1.0, 0.0, 0.0],
                "scale": [half, half, half], "translate": [x * distance, 0.0, -distance]}
    return {"camera": {"eye": [0.0, 0.0, 0.0], "target": [0.0, 0.0, -1.0], "up": [0.0, 1.0, 0.0], "fovy": 45.0,
                       "near": 1e-6, "far": 1e9, "reverse_z": reverse_z},
            "materials": {"far": {"emissive": [0.2, 0.4, 0.8], "ambient": [0, 0, 0], "diffuse": [0, 0, 0]},
                          "near": {"emissive": [0.8, 0.6, 0.0], "ambient": [0, 0, 0], "diffuse": [0, 0, 0]}},
            "lights": [{"type": "directional", "direction": [0.0, 0.0, -1.0], "diffuse": [0, 0, 0]}],
            "objects": [square(1e3, 250.0, 0.0, "far"), square(1.0, 0.1, -0.25, "near")]}


def test_far_object_lost_in_d24_on_gpu_and_reference(renderer_for):
    """The documented limit of standard depth, now shared: D24 loses the object at 1e3 on
    both paths (the float64 reference used to draw it); reverse-Z draws it on both."""
    far_rgb = to_unorm8(np.array([0.2, 0.4, 0.8]))[:3]
    shown = {}
    for reverse_z in (False, True):
        prepared = prepare_frame(as_scene(far_object_scene(reverse_z)), 64, 48)
        gpu, ref = gpu_and_reference(renderer_for, prepared, outputs=DEPTH)
        assert_matches_reference(gpu, ref, prepared, f"far object, reverse_z={reverse_z} on {gpu.gl_renderer}")
        shown[reverse_z] = [np.all(f.color[..., :3] == far_rgb, axis=-1) for f in (gpu, ref)]
        assert (shown[reverse_z][0] == shown[reverse_z][1]).all()   # exact, edges included
        near_covered = [(f.color[..., :3] != 0).any(axis=-1) & ~s for f, s in zip((gpu, ref), shown[reverse_z])]
        assert all(c.sum() > 20 for c in near_covered)  # the near square is drawn in both modes
        if not reverse_z:
            for f, covered in zip((gpu, ref), near_covered):
                assert np.all(f.depth[~covered] == 1.0)   # the far square left the cleared depth
    assert not shown[False][0].any() and not shown[False][1].any()
    assert shown[True][0].sum() > 500 and shown[True][1].sum() > 500


def test_scene_without_lights(renderer_for):
    """Emissive and global-ambient light only: the vertex shader has no use for the normal."""
    scene = {"ambient": [0.3, 0.2, 0.1], "camera": {"eye": [0.0, 1.0, 3.0], "target": [0.0, 0.0, 0.0],
                                                     "up": [0.0, 1.0, 0.0]},
             "materials": {"glow": {"emissive": [0.2, 0.5, 0.1], "ambient": [1.0, 1.0, 1.0]}},
             "objects": [{"mesh": "sphere", "material": "glow"}]}
    prepared = prepare_frame(as_scene(scene), 64, 48)
    gpu, ref = gpu_and_reference(renderer_for, prepared)
    assert_matches_reference(gpu, ref, prepared, f"no lights on {gpu.gl_renderer}")


# --- lit scenes -----------------------------------------------------------------------------------
MIXED_SCENE = {
    "background": [0.1, 0.1, 0.2, 1.0], "ambient": [0.1, 0.1, 0.1],
    "camera": {"eye": [0.3, 2.5, 5.0], "target": [0.0, 0.3, 0.0], "up": [0.0, 1.0, 0.0], "fovy": 50.0,
               "near": 0.5, "far": 30.0},
    "lights": [{"type": "point", "position": [2.0, 3.0, 2.0], "specular": [1.0, 1.0, 1.0],
                "attenuation": [1.0, 0.05, 0.01]},
               {"type": "spot", "position": [-2.0, 3.0, 1.0], "direction": [1.0, -1.2, -0.5], "cutoff": 25.0,
                "exponent": 8.0, "diffuse": [0.6, 0.5, 0.3]},
               {"type": "directional", "direction": [0.3, -1.0, -0.4], "diffuse": [0.2, 0.2, 0.25]}],
    "materials": {"red": {"diffuse": [0.8, 0.2, 0.2], "specular": [0.5, 0.5, 0.5], "shininess": 40.0,
                          "ambient": [0.3, 0.1, 0.1]},
                  "glass": {"diffuse": [0.2, 0.4, 0.9], "alpha": 0.5, "specular": [0.8, 0.8, 0.8], "shininess": 20.0},
                  "floor": {"diffuse": [0.6, 0.6, 0.6], "ambient": [0.2, 0.2, 0.2]}},
    "objects": [
        # Reaches behind the eye and past every view edge: clipped against the near plane and the sides.
        {"mesh": "plane", "material": "floor", "scale": [6.0, 1.0, 6.0], "two_sided": True},
        {"mesh": "sphere", "material": "red", "translate": [-0.8, 0.8, 0.0], "scale": [0.8, 0.8, 0.8]},
        # Mirrored (negative scale): front faces wind clockwise on screen.
        {"mesh": "cube", "material": "red", "translate": [1.0, 0.55, 0.5], "rotate": [30.0, 0.0, 1.0, 0.0],
         "scale": [-0.5, 0.5, 0.5]},
        {"mesh": "sphere", "material": "glass", "translate": [0.3, 0.7, 1.6], "scale": [0.6, 0.6, 0.6]},
        {"mesh": "plane", "material": "glass", "translate": [-1.5, 1.2, 0.8], "rotate": [70.0, 1.0, 0.2, 0.0],
         "scale": [0.5, 1.0, 0.5], "two_sided": True},
    ]}


def with_camera(scene, drop=(), **camera):
    merged = {k: v for k, v in {**scene["camera"], **camera}.items() if k not in drop}
    return {**scene, "camera": merged}


SCENES = {
    "mixed": MIXED_SCENE,
    "mixed_blinn": {**MIXED_SCENE, "lighting": "blinn"},
    "mixed_reverse_z": with_camera(MIXED_SCENE, reverse_z=True),
    "mixed_ortho": with_camera(MIXED_SCENE, drop=("fovy",), projection="ortho", left=-3.0, right=3.0, bottom=-2.25,
                               top=2.25, near=0.5, far=30.0),
    "floor_from_below": with_camera(MIXED_SCENE, eye=[0.5, -2.0, 4.0], target=[0.0, 0.0, 0.0]),
}


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("name", sorted(SCENES))
def test_hand_made_scenes_match_the_reference(renderer_for, name, shading):
    prepared = prepare_frame(as_scene(SCENES[name]), 320, 240, shading=shading)
    gpu, ref = gpu_and_reference(renderer_for, prepared)
    assert_matches_reference(gpu, ref, prepared, f"{name} / {shading} on {gpu.gl_renderer}")
    assert ref.edge_mask.mean() < 0.1      # the mask leaves most of the image to compare


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("path", sorted(scenes_dir().glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_scenes_match_the_reference(renderer_for, path, shading):
    prepared = prepare_frame(as_scene(path), 320, 240, shading=shading)
    gpu, ref = gpu_and_reference(renderer_for, prepared)
    assert_matches_reference(gpu, ref, prepared, f"{path.name} / {shading} on {gpu.gl_renderer}")

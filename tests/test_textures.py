"""Textures: hand-made images whose expected pixels are known (checkerboards, a gradient, one
bright texel), wrap modes, mipmaps, the three shadings, from files and arrays; the GPU against
the reference: nearest and linear within 1/255 off the exclusion mask, mipmap within 3/255 at the 99.9th percentile."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import renderer
from helpers import frame, light_towards_viewer, window_mvp
from renderer import reference, sampling
from renderer import mesh as meshes
from renderer.errors import SceneError
from renderer.geometry import Texture
from renderer.prepare import DrawItem, prepare_frame
from renderer.scene import Material, Scene
from renderer.shading import EyeMaterial

WHITE_AMBIENT = [light_towards_viewer(ambient=(1.0, 1.0, 1.0))]


def textured(rgba, size, *, uv=((0, 0), (1, 0), (1, 1), (0, 1)), filter="nearest", wrap="repeat",
             shading="phong", colors=None, diffuse=0.0):
    """A quad over the whole window (GL pixels) with texture coordinates at its corners; lit
    so that colour = t exactly (ka = 1, ambient light 1)."""
    w, h = size
    positions = np.array([(0, 0, 0), (w, 0, 0), (w, h, 0), (0, h, 0)], float)
    mesh = meshes.MeshArrays(positions, np.tile([0.0, 0.0, 1.0], (4, 1)), np.array([[0, 1, 2], [0, 2, 3]]),
                       colors=colors, uvs=np.array(uv, float))
    if shading == "flat":
        mesh = meshes.flat_mesh(mesh)
    mat = EyeMaterial(ambient=np.ones(3), diffuse=np.full(3, diffuse), specular=np.zeros(3), emissive=np.zeros(3),
                      shininess=1.0, alpha=1.0, texture=Texture(rgba), texture_filter=filter, texture_wrap=wrap)
    draw = DrawItem(mesh=mesh, shading=shading, two_sided=False, cull_back=False, mirrored=False, material=mat,
                    model_view=np.eye(4), mvp=window_mvp(w, h), normal_matrix=np.eye(3))
    return frame([draw], size, lights=WHITE_AMBIENT)


def render_both(renderer_for, prepared):
    gpu = renderer_for(prepared.width, prepared.height).render_prepared(prepared)
    return gpu.color[..., :3].astype(int), reference.render_prepared(prepared).color[..., :3].astype(int)


def checkerboard(n, colours=((255, 255, 255), (0, 0, 0))) -> np.ndarray:
    ij = np.add.outer(np.arange(n), np.arange(n)) % 2
    return np.array(colours, np.uint8)[ij]


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_nearest_magnifies_each_texel_into_a_block(renderer_for, shading):
    tex = checkerboard(4, ((250, 20, 20), (10, 60, 240)))
    tex[0, 1] = (255, 255, 0)                       # one texel apart: the image's top row, second column
    gpu, ref = render_both(renderer_for, textured(tex, (16, 16), shading=shading))
    expected = np.kron(tex.astype(int), np.ones((4, 4, 1), int))   # row 0 of the texture at the top
    np.testing.assert_array_equal(ref, expected)
    np.testing.assert_array_equal(gpu, expected)


def test_linear_interpolates_between_texel_centres(renderer_for):
    tex = np.array([[[0, 0, 0], [255, 255, 255]]], np.uint8)          # 2 x 1: black then white
    gpu, ref = render_both(renderer_for, textured(tex, (16, 4), filter="linear", wrap="clamp"))
    u = (np.arange(16) + 0.5) / 16
    expected = np.round(255 * np.clip(u * 2 - 0.5, 0, 1))
    for image in (gpu, ref):
        assert np.abs(image[:, :, 0] - expected[None, :]).max() <= 1


def test_one_bright_texel(renderer_for):
    tex = np.zeros((8, 8, 3), np.uint8)
    tex[2, 5] = 255
    gpu, ref = render_both(renderer_for, textured(tex, (32, 32)))
    expected = np.zeros((32, 32), int)
    expected[8:12, 20:24] = 255
    np.testing.assert_array_equal(gpu[..., 1], expected)
    np.testing.assert_array_equal(ref[..., 1], expected)
    gpu, ref = render_both(renderer_for, textured(tex, (32, 32), filter="linear"))
    assert np.abs(gpu - ref).max() <= 1
    # a tent: the four pixels around the texel's centre are 1/8 texel off it in x and y
    assert np.abs(gpu[9:11, 21:23, 1] - 255 * (7 / 8) ** 2).max() <= 1 and gpu[..., 1].max() <= 196
    assert np.count_nonzero(gpu[..., 1]) == 8 * 8


@pytest.mark.parametrize("wrap", ["repeat", "clamp", "mirror"])
def test_wrap_modes(renderer_for, wrap):
    tex = np.arange(48, dtype=np.uint8).reshape(4, 4, 3) * 5
    prepared = textured(tex, (24, 24), uv=((-1, -1), (2, -1), (2, 2), (-1, 2)), wrap=wrap)
    gpu, ref = render_both(renderer_for, prepared)
    if wrap == "repeat":
        tiled = np.tile(tex, (3, 3, 1))
    elif wrap == "clamp":
        tiled = np.pad(tex, ((4, 4), (4, 4), (0, 0)), mode="edge")
    else:
        row = np.concatenate([tex[:, ::-1], tex, tex[:, ::-1]], axis=1)
        tiled = np.concatenate([row[::-1], row, row[::-1]], axis=0)
    expected = np.kron(tiled.astype(int), np.ones((2, 2, 1), int))
    np.testing.assert_array_equal(ref, expected)
    np.testing.assert_array_equal(gpu, expected)


def test_mipmaps_average_a_minified_checkerboard(renderer_for):
    tex = checkerboard(64)                          # one-texel squares, 4 texels per pixel
    gpu, ref = render_both(renderer_for, textured(tex, (16, 16), filter="mipmap"))
    assert np.abs(ref - 128).max() <= 1 and np.abs(gpu - 128).max() <= 1
    aliased, _ = render_both(renderer_for, textured(tex, (16, 16), filter="nearest"))
    assert np.abs(aliased - 128).max() > 60          # without mipmaps: the aliased pattern


def floor_scene(texture, filter, shading="phong", size=(96, 64)):
    """A textured floor receding from the camera: every mipmap level and blend weight."""
    positions = np.array([[-4, 0, -12], [4, 0, -12], [4, 0, 2], [-4, 0, 2]], float)
    uvs = np.array([[0, 6], [4, 6], [4, 0], [0, 0]], float)
    mesh = renderer.Mesh(positions, [[3, 2, 1], [3, 1, 0]], normals=np.tile([0, 1, 0], (4, 1)), uvs=uvs)
    return Scene.from_dict({
        "camera": {"eye": [0, 1.2, 2.5], "target": [0, 0, -4], "fovy": 50},
        "lights": [{"type": "directional", "direction": [0.2, -1, -0.3], "ambient": [0.3, 0.3, 0.3]}],
        "materials": {"m": {"ambient": [1, 1, 1], "diffuse": [0.7, 0.7, 0.7], "texture": texture,
                            "texture_filter": filter}},
        "objects": [{"mesh": mesh, "material": "m", "shading": shading}],
    }), size


def floor_textures(filter):
    """nearest and linear: squares of 8 x 8 texels of random colours; mipmap: those squares
    (sharp edges in every level: the level selection must be llvmpipe's to within 3/255) and
    texel noise (level 0 unlike level 1)."""
    rng = np.random.default_rng(7)
    squares = np.kron(rng.integers(0, 256, size=(16, 16, 3)), np.ones((8, 8, 1))).astype(np.uint8)
    if filter != "mipmap":
        return [squares]
    return [squares, np.random.default_rng(7).integers(0, 256, size=(128, 128, 3)).astype(np.uint8)]


@pytest.mark.parametrize("filter", ["nearest", "linear", "mipmap"])
@pytest.mark.parametrize("shading", ["gouraud", "phong"])
def test_a_receding_textured_floor_matches_the_reference(renderer_for, filter, shading):
    for image in floor_textures(filter):
        scene, size = floor_scene(image, filter, shading)
        prepared = prepare_frame(scene, *size)
        gpu = renderer_for(*size).render_prepared(prepared)
        ref = reference.render_prepared(prepared)
        keep = ~ref.edge_mask
        diff = np.abs(gpu.color[..., :3].astype(int) - ref.color[..., :3].astype(int)).max(axis=-1)[keep]
        assert (ref.color[..., :3].max(axis=-1) > 30).mean() > 0.3          # the floor is there
        if filter == "mipmap":
            assert np.percentile(diff, 99.9) <= 3, np.percentile(diff, [50, 99, 99.9, 100])
        else:
            # Within 1/255 everywhere off the mask (which holds the nearest filter's texel ties).
            assert diff.max() <= 1, np.percentile(diff, [50, 99, 99.9, 100])


def test_texture_from_files_arrays_and_pil_alike(renderer_for, tmp_path):
    rgba = checkerboard(8, ((255, 128, 0), (0, 64, 255)))
    path = tmp_path / "check.png"
    Image.fromarray(rgba).save(path)
    images = []
    for texture in (str(path), rgba, Image.fromarray(rgba)):
        scene, size = floor_scene(texture, "mipmap")
        images.append(renderer_for(*size).render(scene).color)
    np.testing.assert_array_equal(images[0], images[1])
    np.testing.assert_array_equal(images[0], images[2])
    assert len(np.unique(images[0].reshape(-1, 4), axis=0)) > 50


def test_texture_alpha_and_vertex_colour_multiply(renderer_for):
    tex = np.zeros((2, 2, 4), np.uint8)
    tex[...] = (200, 100, 50, 128)
    colours = np.tile([0.5, 1.0, 1.0, 1.0], (4, 1))
    prepared = textured(tex, (8, 8), colors=colours, filter="linear")
    assert prepared.draws[0].transparent
    gpu, ref = render_both(renderer_for, prepared)
    # 0.5 * 200 / 255 at alpha 128 / 255 over black: 100 * 128 / 255 = 50
    for image in (gpu, ref):
        assert np.abs(image[4, 4] - [50, 50, 25]).max() <= 1


def test_texture_errors_name_the_field(tmp_path):
    mesh = renderer.Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    scene = Scene.from_dict({"materials": {"m": {"texture": np.zeros((2, 2, 3), np.uint8)}},
                             "objects": [{"mesh": mesh, "material": "m"}]})
    with pytest.raises(SceneError, match=r"objects\[0\]\.material: 'm' has a texture, but the object's mesh "
                                         r"has no texture coordinates"):
        prepare_frame(scene, 8, 8)
    # A Bezier object's tessellation has no uvs either: refused whether or not it is in view.
    for camera in ({"eye": [0, 1, 4]}, {"eye": [0, 1, 4], "target": [0, 1, 40]}):   # the second looks away
        scene = Scene.from_dict({"materials": {"m": {"texture": np.zeros((2, 2, 3), np.uint8)}}, "camera": camera,
                                 "objects": [{"bezier": "teapot", "material": "m"}]})
        with pytest.raises(SceneError, match=r"objects\[0\]\.material: 'm' has a texture, but the object's "
                                             r"mesh has no texture coordinates"):
            prepare_frame(scene, 8, 8)
    with pytest.raises(SceneError, match=r"materials\.m\.texture_filter: unknown value 'cubic'"):
        Scene.from_dict({"materials": {"m": {"texture_filter": "cubic"}}})
    with pytest.raises(SceneError, match=r"materials\.m\.texture: file not found"):
        Scene.from_dict({"materials": {"m": {"texture": str(tmp_path / "missing.png")}}})
    with pytest.raises(SceneError, match=r"texture: expected a uint8 image"):
        Material(texture=np.zeros((2, 2, 3)))
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    scene = Scene.from_dict({"materials": {"m": {"texture": str(broken)}},
                             "objects": [{"mesh": renderer.Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]],
                                                                uvs=np.zeros((3, 2))), "material": "m"}]})
    with pytest.raises(SceneError, match=r"materials\.m\.texture: cannot read the image"):
        prepare_frame(scene, 8, 8)


def test_mipmap_levels_are_the_gpus(renderer_for):
    """A texture minified by exactly 2^k shows level k's texels at the pixel centres."""
    rng = np.random.default_rng(3)
    tex = rng.integers(0, 256, size=(64, 64, 3)).astype(np.uint8)
    chain = sampling.mipmaps(np.concatenate([tex, np.full((64, 64, 1), 255, np.uint8)], axis=-1))
    for k, n in ((1, 32), (2, 16), (3, 8)):
        gpu, ref = render_both(renderer_for, textured(tex, (n, n), filter="mipmap"))
        level = np.rint(chain[k][::-1, :, :3] * 255).astype(int)      # top row first, as the image
        np.testing.assert_array_equal(ref, level)
        np.testing.assert_array_equal(gpu, level)


def test_mirror_wrap_matches_the_gl_formula():
    index = np.arange(-8, 8)
    np.testing.assert_array_equal(sampling.wrap(index, 4, "mirror"),
                                  [0, 1, 2, 3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0])


@pytest.mark.parametrize("n", [36, 45, 51])
def test_mipmap_blend_follows_llvmpipes_log2(renderer_for, n):
    """A 64-texel texture on n pixels: lambda = log2(64 / n) inside level 0..1, where llvmpipe's
    piecewise-linear log2 of rho^2, halved, sets the blend (the exact log2 is 7/255 off at n = 36
    and 51, the piecewise-linear log2 of rho 10/255 at n = 45). Green: one-texel stripes, so
    level 0 and level 1 differ by up to 127."""
    rng = np.random.default_rng(3)
    tex = rng.integers(0, 256, size=(64, 64, 3)).astype(np.uint8)
    tex[:, :, 1] = np.where(np.arange(64)[None, :] % 2, 255, 0)
    gpu, ref = render_both(renderer_for, textured(tex, (n, n), filter="mipmap"))
    assert np.abs(gpu - ref).max() <= 1

"""Vertex colours: ka' = ka c, kd' = kd c, alpha' = alpha c_a (docs/lighting.md), on the GPU and
in the reference alike, for Gouraud (per vertex), Phong (c interpolated) and flat (the provoking
vertex's colour); from Python and from PLY and GLB files."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

import renderer
from helpers import assert_matches_reference, frame, light_towards_viewer, material, window_mvp
from renderer import mesh as meshes
from renderer.prepare import DrawItem, prepare_frame
from renderer.scene import Scene

SIZE = (64, 48)




def coloured_item(colors, shading, size=(24, 24), mat=None):
    positions = np.array([(1.5, 1.5, 0), (22.5, 1.5, 0), (1.5, 22.5, 0), (22.5, 22.5, 0)], float)
    normals = np.tile([0.0, 0.0, 1.0], (4, 1))
    mesh = meshes.MeshArrays(positions, normals, np.array([[0, 1, 2], [2, 1, 3]]), colors=colors)
    if shading == "flat":
        mesh = meshes.flat_mesh(mesh)
    return DrawItem(mesh=mesh, shading=shading, two_sided=False, cull_back=False, mirrored=False,
                    material=mat or material(ambient=(0.2, 0.2, 0.2), diffuse=(0.8, 0.8, 0.8)),
                    model_view=np.eye(4), mvp=window_mvp(*size), normal_matrix=np.eye(3))


COLOURS = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.2, 1.0]])


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_hand_made_colours_match_the_reference(renderer_for, shading):
    prepared = frame([coloured_item(COLOURS, shading)], (24, 24), lights=[light_towards_viewer(ambient=(1, 1, 1))])
    gpu = renderer_for(24, 24).render_prepared(prepared)
    ref = assert_matches_reference(gpu, prepared)
    # lit with n = l: colour = (ka + kd) c = c at every pixel, interpolated or not
    if shading == "flat":       # provoking (last) vertex of each triangle: vertex 2 (blue) and 3
        assert {tuple(ref.color[20, 3, :3]), tuple(ref.color[3, 20, :3])} == {(0, 0, 255), (255, 255, 51)}
    else:
        # GL pixel (6, 4), image row 19: barycentrics (13, 5, 3) / 21 of red, green and blue
        expected = np.array([13, 5, 3]) / 21 * 255
        for image in (gpu.color, ref.color):
            assert np.abs(image[19, 6, :3] - expected).max() <= 1.0
    assert (gpu.color[..., :3].max(axis=(0, 1)) > 200).all()  # not a black image


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_a_uniform_colour_is_the_material_times_c(renderer_for, shading):
    """c on material (ka, kd, alpha) draws byte for byte as material (ka c, kd c, alpha c_a),
    and c = 1 as no colour at all."""
    lights = [light_towards_viewer(ambient=(0.5, 0.5, 0.5))]
    r = renderer_for(24, 24)
    c = np.array([0.5, 0.25, 1.0, 0.75])
    mat = material(ambient=(0.4, 0.4, 0.4), diffuse=(0.8, 0.6, 0.4))
    scaled = material(ambient=0.4 * c[:3], diffuse=np.array([0.8, 0.6, 0.4]) * c[:3], alpha=c[3])
    coloured = r.render_prepared(frame([coloured_item(np.tile(c, (4, 1)), shading, mat=mat)], (24, 24), lights=lights))
    plain = r.render_prepared(frame([coloured_item(None, shading, mat=scaled)], (24, 24), lights=lights))
    np.testing.assert_array_equal(coloured.color, plain.color)
    white = r.render_prepared(frame([coloured_item(np.ones((4, 4)), shading, mat=mat)], (24, 24), lights=lights))
    none = r.render_prepared(frame([coloured_item(None, shading, mat=mat)], (24, 24), lights=lights))
    np.testing.assert_array_equal(white.color, none.color)
    assert (none.color[..., :3] > 0).any()


def test_vertex_alpha_blends(renderer_for):
    lights = [light_towards_viewer()]
    translucent = coloured_item(np.tile([1.0, 1.0, 1.0, 0.5], (4, 1)), "gouraud")
    assert translucent.transparent
    prepared = frame([translucent], (24, 24), lights=lights, background=(0.0, 0.0, 1.0, 1.0))
    gpu = renderer_for(24, 24).render_prepared(prepared)
    assert_matches_reference(gpu, prepared)
    assert 100 <= gpu.color[12, 12, 0] <= 104 and 228 <= gpu.color[12, 12, 2] <= 231   # 0.8 a + (0, 0, 1) (1 - a)


def coloured_sphere() -> trimesh.Trimesh:
    tm = trimesh.creation.icosphere(3)
    colours = np.zeros((len(tm.vertices), 4), np.uint8)
    colours[:, 0] = np.where(tm.vertices[:, 0] > 0, 255, 30)         # red on the +x half
    colours[:, 2] = np.where(tm.vertices[:, 0] > 0, 30, 255)         # blue on the other
    colours[:, 1] = (127 * (tm.vertices[:, 1] + 1)).astype(np.uint8)
    colours[:, 3] = 255
    tm.visual.vertex_colors = colours
    return tm


def scene_of(mesh, shading):
    return Scene.from_dict({
        "camera": {"eye": [0.0, 0.8, 3.2], "target": [0, 0, 0], "fovy": 45},
        "lights": [{"type": "point", "position": [2, 3, 4], "ambient": [0.2, 0.2, 0.2], "specular": [1, 1, 1]}],
        "materials": {"m": {"ambient": [1, 1, 1], "diffuse": [0.9, 0.9, 0.9], "specular": [0.3, 0.3, 0.3]}},
        "objects": [{"mesh": mesh, "material": "m", "shading": shading}],
    })


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("extension", [".ply", ".glb"])
def test_file_colours_render_and_match_the_reference(renderer_for, tmp_path, shading, extension):
    tm = coloured_sphere()
    path = tmp_path / f"ball{extension}"
    tm.export(path)
    prepared = prepare_frame(scene_of(str(path), shading), *SIZE)
    assert prepared.draws[0].mesh.colors is not None
    gpu = renderer_for(*SIZE).render_prepared(prepared)
    assert_matches_reference(gpu, prepared)
    left, right = gpu.color[24, 20].astype(int), gpu.color[24, 44].astype(int)
    assert left[2] > 2 * left[0] and right[0] > 2 * right[2]           # blue half, red half
    # the same colours from Python render byte for byte as the file
    from_python = renderer.Mesh(tm.vertices, tm.faces, colors=tm.visual.vertex_colors)
    again = renderer_for(*SIZE).render(scene_of(from_python, shading))
    np.testing.assert_array_equal(again.color, gpu.color)


def test_colour_seams_keep_their_colours_when_welded():
    """Two quads sharing an edge in position but not in colour: welding for normals must not
    merge vertices whose colours differ."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]] * 2, float)
    positions[4:, 0] += 1.0
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    colours = np.repeat([[1.0, 0, 0, 1], [0, 0, 1.0, 1]], 4, axis=0)
    m = meshes.build_mesh(renderer.Mesh(positions, faces, colors=colours))
    assert len(m.positions) == 8
    for tri, colour in zip(m.indices, ([1, 0, 0, 1], [1, 0, 0, 1], [0, 0, 1, 1], [0, 0, 1, 1])):
        assert np.array_equal(m.colors[tri], np.tile(colour, (3, 1)))

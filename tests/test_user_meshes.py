"""Geometry from Python (renderer.Mesh, trimesh objects) and the normals of meshes without
usable ones: validation, content-keyed caches, file and array alike byte for byte, welding,
crease-aware normals, consistent winding."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

import renderer
from helpers import assert_matches_reference
from renderer import limits
from renderer import mesh as meshes
from renderer import mesh_files
from renderer.errors import SceneError
from renderer.prepare import prepare_frame
from renderer.scene import Scene, SceneObject

SIZE = (64, 48)


def scene_of(mesh, **obj):
    """A lit three-quarter view of one object (a directional light, no specular)."""
    return Scene.from_dict({
        "camera": {"eye": [2.6, 2.0, 3.4], "target": [0, 0, 0], "fovy": 45},
        "lights": [{"type": "directional", "direction": [-0.3, -0.5, -1.0]}],
        "materials": {"m": {"ambient": [0.2, 0.2, 0.2], "diffuse": [0.8, 0.7, 0.6]}},
        "objects": [{"mesh": mesh, "material": "m", **obj}],
    })


def soup(tm: trimesh.Trimesh) -> renderer.Mesh:
    """The triangles of tm with every corner its own vertex, as an STL file stores them."""
    return renderer.Mesh(tm.vertices[tm.faces].reshape(-1, 3), np.arange(3 * len(tm.faces)).reshape(-1, 3))




def covered(image) -> int:
    return int((image[..., :3] != 0).any(axis=-1).sum())


# --- validation -----------------------------------------------------------------------------------
TRI = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])


@pytest.mark.parametrize("kwargs, message", [
    ({"positions": np.zeros((3, 2))}, r"positions: expected shape \(N, 3\)"),
    ({"positions": [[0, 0, 0], [1, 0, np.nan], [0, 1, 0]]}, "positions: row 1 is not finite"),
    ({"positions": np.array([["a", "b", "c"]] * 3)}, "positions: expected numbers"),
    ({"faces": [[0, 1, 3]]}, "faces: index 3 out of range for 3 positions"),
    ({"faces": [[0, -1, 2]]}, "faces: index -1 out of range"),
    ({"faces": [[0.0, 1.0, 2.0]]}, "faces: expected integers"),
    ({"faces": [0, 1, 2]}, r"faces: expected shape \(N, 3\)"),
    ({"normals": np.zeros((2, 3))}, "normals: expected 3 rows"),
    ({"colors": np.full((3, 3), 1.5)}, r"colors: float colours must be finite and in \[0, 1\]"),
    ({"colors": np.zeros((3, 5))}, r"colors: expected shape \(N, 3\) or \(N, 4\)"),
    ({"colors": np.zeros((3, 3), dtype=np.int32)}, "colors: expected floats in"),
    ({"uvs": np.zeros((3, 3))}, r"uvs: expected shape \(N, 2\)"),
])
def test_bad_arrays_are_errors_naming_the_argument(kwargs, message):
    args = {"positions": TRI, "faces": [[0, 1, 2]], **kwargs}
    with pytest.raises(SceneError, match=message) as error:
        renderer.Mesh(**args)
    assert len(str(error.value)) <= 300 and "\n" not in str(error.value)


def test_the_triangle_limit_is_checked(monkeypatch):
    monkeypatch.setattr(limits, "MAX_TRIANGLES", 1)
    with pytest.raises(SceneError, match="faces: 2 triangles exceed the limit of 1 .*MAX_TRIANGLES"):
        renderer.Mesh(TRI, [[0, 1, 2], [0, 2, 1]])


def test_arrays_are_copied_read_only_and_keyed_by_content():
    positions = TRI.copy()
    a = renderer.Mesh(positions, [[0, 1, 2]], colors=np.full((3, 3), 255, dtype=np.uint8))
    assert np.array_equal(a.colors, np.ones((3, 4)))          # uint8 -> [0, 1], alpha 1
    with pytest.raises(ValueError):
        a.positions[0, 0] = 5.0
    with pytest.raises(ValueError):
        a.positions.flags.writeable = True
    with pytest.raises(AttributeError):
        a.positions = positions
    b = renderer.Mesh(positions.astype(np.float32), np.array([[0, 1, 2]], dtype=np.uint16),
                      colors=np.ones((3, 4)))
    assert a == b and hash(a) == hash(b) and a.key == b.key
    positions[0, 0] = 0.5
    assert a.positions[0, 0] == 0.0                            # the copy did not change
    assert renderer.Mesh(positions, [[0, 1, 2]]) != renderer.Mesh(TRI, [[0, 1, 2]])


def test_objects_accept_meshes_from_python_and_name_the_field():
    box = trimesh.creation.box()
    for given in (box, trimesh.Scene(box), renderer.Mesh(box.vertices, box.faces)):
        scene = Scene.from_dict({"objects": [{"mesh": given}]})
        assert isinstance(scene.objects[0].mesh, renderer.Mesh)
        assert scene.objects[0].mesh == renderer.Mesh(box.vertices, box.faces)
        assert SceneObject(mesh=given) == scene.objects[0]
        assert Scene.from_dict(scene.to_dict()) == scene
    with pytest.raises(SceneError, match=r"objects\[0\]\.mesh: the trimesh.Scene has no triangle meshes"):
        Scene.from_dict({"objects": [{"mesh": trimesh.Scene()}]})
    with pytest.raises(SceneError, match=r"objects\[0\]\.crease_angle: must be in \[0, 180\]"):
        Scene.from_dict({"objects": [{"mesh": box, "crease_angle": 181}]})
    with pytest.raises(SceneError, match=r"objects\[0\]\.crease_angle: only for mesh files"):
        Scene.from_dict({"objects": [{"mesh": "cube", "crease_angle": 30}]})
    with pytest.raises(SceneError, match=r"objects\[0\]\.fix_winding: expected true or false"):
        Scene.from_dict({"objects": [{"mesh": box, "fix_winding": 1}]})


def test_scene_nodes_keep_their_transforms():
    box = trimesh.creation.box((1, 1, 1))
    scene = trimesh.Scene()
    scene.add_geometry(box, transform=trimesh.transformations.translation_matrix([3, 0, 0]))
    scene.add_geometry(box, transform=trimesh.transformations.translation_matrix([-3, 0, 0]))
    mesh = renderer.geometry.as_mesh(scene)
    assert len(mesh.faces) == 24
    assert np.allclose(mesh.positions.min(0), [-3.5, -0.5, -0.5]) and np.allclose(mesh.positions.max(0), [3.5, 0.5, 0.5])


# --- the same mesh from a file and from Python ----------------------------------------------------
@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_a_mesh_from_python_renders_as_the_same_file(renderer_for, tmp_path, shading):
    tm = trimesh.creation.icosphere(2)
    stl, obj = tmp_path / "ball.stl", tmp_path / "ball.obj"
    tm.export(stl)
    tm.export(obj)
    r = renderer_for(*SIZE)
    for path in (stl, obj):
        from_file = r.render(scene_of(str(path), shading=shading)).color
        loaded = trimesh.load(path, process=False)
        assert covered(from_file) > 300
        for given in (loaded, trimesh.Scene(loaded), renderer.geometry.from_trimesh(loaded)):
            np.testing.assert_array_equal(r.render(scene_of(given, shading=shading)).color, from_file)
    # an STL's soup of corners is exactly the arrays a user would pass
    loaded = trimesh.load(stl, process=False)
    arrays = renderer.Mesh(np.array(loaded.vertices), np.array(loaded.faces))
    np.testing.assert_array_equal(r.render(scene_of(arrays, shading=shading)).color,
                                  r.render(scene_of(str(stl), shading=shading)).color)


def test_equal_arrays_share_gpu_buffers_and_changed_arrays_are_not_stale(gl_factory, backend):
    r = gl_factory.new_renderer(backend, *SIZE)
    tm = trimesh.creation.icosphere(2)
    positions, faces = np.array(tm.vertices), np.array(tm.faces)
    first = r.render(scene_of(renderer.Mesh(positions, faces))).color
    again = r.render(scene_of(renderer.Mesh(positions.copy(), faces.copy()))).color
    np.testing.assert_array_equal(first, again)
    assert len(r.backend._meshes.objects) == 1                        # one upload for equal content
    positions *= 0.5                                           # the caller's array, in place
    smaller = r.render(scene_of(renderer.Mesh(positions, faces))).color
    assert covered(smaller) < 0.5 * covered(first)
    assert len(r.backend._meshes.objects) == 2
    tm.vertices *= 0.5                                         # a Trimesh changed in place
    np.testing.assert_array_equal(r.render(scene_of(tm)).color, smaller)


# --- normals for meshes without usable ones -------------------------------------------------------
def test_soups_are_welded_into_smooth_normals():
    tm = trimesh.creation.icosphere(3)
    m = meshes.build_mesh(soup(tm))
    assert len(m.positions) == len(tm.vertices) and m.closed
    radial = m.positions / np.linalg.norm(m.positions, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", m.normals, radial).min() > 0.9999


@pytest.mark.parametrize("file_type", ["stl", "stl_ascii"])
@pytest.mark.parametrize("negative_zero", [False, True])
def test_an_stl_file_is_welded_when_read_and_builds_as_its_soup(tmp_path, file_type, negative_zero):
    """An STL file's corners at one position become one vertex when it is read (numbered in order
    of first use); build_mesh gives the same bytes as for the soup itself. A file with a -0.0 is
    kept a soup (build_mesh welds 0.0 and -0.0 alike, and each vertex keeps its corner's bits)."""
    tm = trimesh.creation.icosphere(3)
    tm.vertices[np.abs(tm.vertices) < 1e-12] = -0.0 if negative_zero else 0.0
    data = tm.export(file_type=file_type)
    data = data.encode() if isinstance(data, str) else data
    (tmp_path / "ball.stl").write_bytes(data)
    loaded = mesh_files.load_geometry(tmp_path / "ball.stl")
    # The file's corners, read here on their own: float32 records, or the words of `vertex` lines.
    if file_type == "stl":
        points = np.frombuffer(data, np.dtype([("n", "<f4", 3), ("c", "<f4", (3, 3)), ("a", "<u2")]), offset=84)["c"]
    else:
        points = [[float(w) for w in line.split()[1:]] for line in data.decode().splitlines()
                  if line.split()[:1] == ["vertex"]]
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    corners = renderer.Mesh(points, np.arange(len(points)).reshape(-1, 3))
    assert len(loaded.positions) == (3 * len(tm.faces) if negative_zero else len(tm.vertices))
    np.testing.assert_array_equal(loaded.positions[loaded.faces], corners.positions[corners.faces])
    first_use = np.unique(loaded.faces.reshape(-1), return_index=True)[1]
    assert (np.diff(first_use) > 0).all()
    for options in ({}, {"crease_angle": 10.0}, {"fix_winding": True}):
        built, expected = meshes.build_mesh(loaded, **options), meshes.build_mesh(corners, **options)
        for name in ("positions", "normals", "indices"):
            assert getattr(built, name).tobytes() == getattr(expected, name).tobytes(), (options, name)
        assert built.closed == expected.closed


def test_built_meshes_are_keyed_by_their_source_and_options():
    """build_mesh derives its result's key from the source's content key and its options."""
    tm = trimesh.creation.icosphere(2)
    a, b = renderer.Mesh(tm.vertices, tm.faces), renderer.Mesh(tm.vertices.copy(), tm.faces.astype(np.int32))
    keys = {meshes.build_mesh(a).key, meshes.build_mesh(b).key}
    assert len(keys) == 1
    for options in ({"crease_angle": 10.0}, {"fix_winding": True}):
        keys.add(meshes.build_mesh(a, **options).key)
    keys.add(meshes.build_mesh(renderer.Mesh(tm.vertices * 2.0, tm.faces)).key)
    assert len(keys) == 4


def _same_partition(ids, other):
    """Whether two labellings group the same vertices together (whatever their numbering)."""
    pairs = np.unique(np.column_stack([ids, other]), axis=0)
    return len(pairs) == len(np.unique(ids)) == len(np.unique(other))


@pytest.mark.parametrize("collide", [False, True])
def test_weld_joins_exactly_the_equal_positions(monkeypatch, collide):
    """weld's hash sort against np.unique(axis=0) of the bits: duplicates, -0.0 and 0.0 alike,
    float32-born coordinates (29 zero bits at the bottom); every hash the same (collide) takes
    the path that sorts by the bits themselves, and must give the same grouping."""
    rng = np.random.default_rng(5)
    points = rng.normal(size=(500, 3)).astype(np.float32).astype(np.float64)
    points[:50, 0] = 0.0
    positions = points[rng.integers(0, 500, 4000)]
    positions[::7][positions[::7] == 0.0] = -0.0
    if collide:
        monkeypatch.setattr(meshes, "_mixed", lambda x: np.zeros(len(x), dtype=np.uint64))
    ids = meshes.weld(positions)
    _, expected = np.unique((positions + 0.0).view(np.int64), axis=0, return_inverse=True)
    assert _same_partition(ids, expected.reshape(-1))
    assert sorted(np.unique(ids)) == list(range(len(np.unique(ids))))          # ids 0 .. count - 1


def test_column_cross_norms_and_triangle_of_are_numpys_bit_for_bit():
    """mesh.cross and mesh.norms (by columns) against np.cross and np.linalg.norm, and
    triangle_of (a multiply and a shift) against // 3, on values of every magnitude."""
    rng = np.random.default_rng(9)
    a = rng.normal(size=(5000, 3)) * 10.0 ** rng.integers(-30, 30, (5000, 1))
    b = rng.normal(size=(5000, 3)) * 10.0 ** rng.integers(-30, 30, (5000, 1))
    assert meshes.cross(a, b).tobytes() == np.cross(a, b).tobytes()
    assert meshes.norms(a).tobytes() == np.linalg.norm(a, axis=1).tobytes()
    corners = np.concatenate([np.arange(10 ** 6), rng.integers(0, 1 << 31, 10 ** 6), [(1 << 31) - 1, 1 << 31, 1 << 40]])
    np.testing.assert_array_equal(meshes.triangle_of(corners), corners // 3)


def test_winding_a_moebius_strip_does_not_depend_on_the_weld_numbering(monkeypatch):
    """A piece that cannot be wound one way: consistent_winding's walk visits each triangle's
    neighbours in their own order, so a different numbering of welded vertices (a reversed one
    here) changes nothing."""
    n = 24
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    positions = np.array([[(1 + s * np.cos(a / 2)) * np.cos(a), (1 + s * np.cos(a / 2)) * np.sin(a), s * np.sin(a / 2)]
                          for a in angle for s in (-0.3, 0.3)])
    faces = []
    for k in range(n):
        b0, b1 = (2 * k + 2) % (2 * n), (2 * k + 3) % (2 * n)
        b0, b1 = (b1, b0) if k == n - 1 else (b0, b1)          # the half twist
        faces += [[2 * k, b0, 2 * k + 1], [2 * k + 1, b0, b1]]
    wound = meshes.consistent_winding(positions, np.array(faces))
    weld = meshes.weld
    monkeypatch.setattr(meshes, "weld", lambda p: weld(p).max() - weld(p))
    np.testing.assert_array_equal(meshes.consistent_winding(positions, np.array(faces)), wound)


def test_a_block_keeps_its_edges_sharp_and_180_degrees_smooths_everything(tmp_path):
    box = trimesh.creation.box((2, 2, 2))
    path = tmp_path / "block.stl"
    box.export(path)
    m = mesh_files.load_mesh_file(path)
    faces = meshes.face_normals(m.positions, m.indices)
    assert np.allclose(m.normals[m.indices], faces[:, None, :], atol=1e-6)   # each face flat
    assert len(m.positions) == 24 and m.closed
    smooth = mesh_files.load_mesh_file(path, crease_angle=180.0)
    assert len(smooth.positions) == 8
    assert np.allclose(np.abs(smooth.normals), 1 / np.sqrt(3), atol=1e-6)
    # crease 0: a flat face split into triangles is still one smooth (flat) group
    assert len(mesh_files.load_mesh_file(path, crease_angle=0.0).positions) == 24


def test_a_cylinder_splits_at_its_rims_only():
    cyl = trimesh.creation.cylinder(radius=1.0, height=2.0, sections=24)
    m = meshes.build_mesh(soup(cyl))                    # 15 degrees between side facets: smooth
    side = np.abs(m.normals[:, 2]) < 1e-6
    assert side.sum() == 48                                    # 24 around, top and bottom ring
    assert np.allclose(np.linalg.norm(m.normals[side][:, :2], axis=1), 1.0, atol=1e-6)
    assert np.allclose(np.abs(m.normals[~side][:, 2]), 1.0)   # caps point along the axis
    faceted = meshes.build_mesh(soup(cyl), crease_angle=10.0)
    assert len(faceted.positions) > len(m.positions)


def test_file_normals_are_kept_unless_a_crease_angle_is_given(tmp_path):
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0.6 0 0.8\nvn 0 0.6 0.8\nvn 0 0 1\nf 1//1 2//2 3//3\n")
    kept = mesh_files.load_mesh_file(path)
    assert not np.allclose(kept.normals, [0, 0, 1])
    assert np.allclose(mesh_files.load_mesh_file(path, crease_angle=30.0).normals, [0, 0, 1])


def test_fix_winding_turns_faces_and_inside_out_meshes_outwards():
    box = trimesh.creation.box((2, 2, 2))
    faces = np.array(box.faces)
    faces[[0, 5, 7]] = faces[[0, 5, 7]][:, [0, 2, 1]]         # three triangles inside out
    broken = renderer.Mesh(box.vertices, faces)
    assert not meshes.build_mesh(broken).closed
    for given in (broken, renderer.Mesh(box.vertices, box.faces[:, [0, 2, 1]])):
        fixed = meshes.build_mesh(given, fix_winding=True)
        assert fixed.closed
        centres = fixed.positions[fixed.indices].astype(float).mean(1)
        normals = meshes.face_normals(fixed.positions, fixed.indices)
        assert (np.einsum("ij,ij->i", normals, centres) > 0).all()


def _render_pair(renderer_for, mesh, **obj):
    scene = scene_of(mesh, **obj)
    prepared = prepare_frame(scene, *SIZE)
    return renderer_for(*SIZE).render_prepared(prepared).color, prepared


def test_stl_under_phong_is_smooth_and_a_block_is_flat(renderer_for, tmp_path):
    ball, block = tmp_path / "ball.stl", tmp_path / "block.stl"
    trimesh.creation.icosphere(2).export(ball)
    trimesh.creation.box((1.6, 1.6, 1.6)).export(block)
    smooth, prepared = _render_pair(renderer_for, str(ball))
    assert_matches_reference(renderer_for(*SIZE).render_prepared(prepared), prepared)
    faceted, _ = _render_pair(renderer_for, str(ball), shading="flat")
    # faceted: few distinct shades (one a face); smooth: a gradient of many
    assert len(np.unique(smooth[..., 0])) > 2 * len(np.unique(faceted[..., 0]))
    flat_faces, prepared = _render_pair(renderer_for, str(block))
    assert_matches_reference(renderer_for(*SIZE).render_prepared(prepared), prepared)
    # a directional light and no specular: each face of the block is one colour, as flat shading gives
    flat, _ = _render_pair(renderer_for, str(block), shading="flat")
    assert np.abs(flat_faces.astype(int) - flat.astype(int)).max() <= 1
    assert len(np.unique(flat_faces.reshape(-1, 4), axis=0)) <= 4   # background and three faces
    rounded, _ = _render_pair(renderer_for, str(block), crease_angle=180)
    assert len(np.unique(rounded.reshape(-1, 4), axis=0)) > 20      # creases smeared


def test_sorted_with_order_is_a_stable_argsort_for_small_and_large_keys():
    """mesh.sorted_with_order packs key and index into one int64 where they fit, and sorts stably
    where they do not: the same (order, sorted keys) as np.argsort(kind="stable") either way."""
    rng = np.random.default_rng(11)
    for high in (2, 1000, 1 << 40, 1 << 62):
        key = rng.integers(0, high, 5000, dtype=np.int64)
        order, ordered = meshes.sorted_with_order(key)
        expected = np.argsort(key, kind="stable")
        np.testing.assert_array_equal(order, expected)
        np.testing.assert_array_equal(ordered, key[expected])
    assert [a.tolist() for a in meshes.sorted_with_order(np.zeros(0, dtype=np.int64))] == [[], []]

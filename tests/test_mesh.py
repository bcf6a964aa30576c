"""Built-in primitives and mesh files: winding, normals from the file or Gouraud's average."""
from __future__ import annotations

import numpy as np
import pytest

from renderer import mesh as meshes
from renderer import mesh_files
from renderer.errors import SceneError


@pytest.mark.parametrize("build", [meshes.plane, meshes.cube, lambda: meshes.sphere(12)])
def test_builtins_wind_counter_clockwise_outwards(build):
    m = build()
    faces = meshes.face_normals(m.positions, m.indices)
    centres = m.positions[m.indices].astype(float).mean(1)
    outwards = centres if m.closed else np.array([[0.0, 1.0, 0.0]])
    assert (np.einsum("ij,ij->i", faces, np.broadcast_to(outwards, faces.shape)) > 0).all()
    # the stored vertex normals agree with the faces they belong to
    assert (np.einsum("ijk,ik->ij", m.normals[m.indices].astype(float), faces) > 0).all()


def test_sphere_normals_are_analytic():
    m = meshes.sphere(24)
    assert np.allclose(np.linalg.norm(m.positions, axis=1), 1.0, atol=1e-6)
    assert np.allclose(m.normals, m.positions, atol=1e-6)


def test_file_normals_are_used_when_present(tmp_path):
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0.6 0 0.8\nvn 0 0.6 0.8\nvn 0 0 1\nf 1//1 2//2 3//3\n")
    m = mesh_files.load_mesh_file(path)
    order = np.lexsort(m.positions.T)               # trimesh may reorder vertices
    expected = {(0, 0, 0): (0.6, 0, 0.8), (1, 0, 0): (0, 0.6, 0.8), (0, 1, 0): (0, 0, 1)}
    for p, n in zip(m.positions[order], m.normals[order]):
        assert np.allclose(n, expected[tuple(np.round(p).astype(int))], atol=1e-6)


def test_missing_normals_are_the_angle_weighted_face_average(tmp_path):
    # a unit cube corner: three faces meet at the origin with equal (90 degree) angles; with
    # crease_angle 180 nothing is a crease (the default, 30, keeps these 90 degree edges sharp)
    path = tmp_path / "corner.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n")
    assert len(mesh_files.load_mesh_file(path).positions) == 9       # split at the creases: 3 x 3
    m = mesh_files.load_mesh_file(path, crease_angle=180.0)
    origin = np.flatnonzero((m.positions == 0).all(1))[0]
    assert np.allclose(m.normals[origin], -np.ones(3) / np.sqrt(3), atol=1e-6)
    # weighted (not a plain average): splitting one face into two triangles does not tilt the normal
    split = tmp_path / "split.obj"
    split.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 0.5 0.5\n"
                     "f 1 3 2\nf 1 2 4\nf 1 4 5\nf 1 5 3\n")
    s = mesh_files.load_mesh_file(split, crease_angle=180.0)
    origin = np.flatnonzero((s.positions == 0).all(1))[0]
    assert np.allclose(s.normals[origin], -np.ones(3) / np.sqrt(3), atol=1e-6)


def test_unreadable_mesh_file_is_a_scene_error(tmp_path):
    path = tmp_path / "broken.stl"
    path.write_bytes(b"solid nothing\nendsolid\n")
    with pytest.raises(SceneError, match="objects\\[0\\].mesh"):
        mesh_files.load_mesh_file(path, "objects[0].mesh")


def test_flat_mesh_carries_face_normals():
    flat = meshes.flat_mesh(meshes.sphere(8))
    faces = meshes.face_normals(flat.positions, flat.indices)
    assert np.allclose(flat.normals[flat.indices[:, 2]], faces, atol=1e-6)

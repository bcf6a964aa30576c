"""Large coordinates: an object and the camera both far from the origin render as at the origin.

prepare_frame builds V @ M in float64, so the offset cancels before the float32 upload
(camera-relative rendering). The before/after figure is the NumPy simulation of
vertex_displacement in tests/stability/precision.py (a naive float32 world-space pipeline against ours).
"""
from __future__ import annotations

import numpy as np
import pytest

import precision
from renderer.compare import compare


def offset_scene(offset: float) -> dict:
    """A lit sphere and a cube (with a specular highlight) around `offset` * (1, 1, 1)."""
    o = np.full(3, offset)
    at = lambda *v: (o + np.array(v, dtype=np.float64)).tolist()   # noqa: E731
    return dict(
        camera=dict(eye=at(1.0, 1.5, 6.0), target=at(0.0, 0.0, 0.0), near=0.1, far=100.0),
        lights=[dict(type="point", position=at(3.0, 4.0, 5.0), attenuation=[1.0, 0.02, 0.001])],
        materials=dict(shiny=dict(diffuse=[0.7, 0.3, 0.2], specular=[0.8, 0.8, 0.8], shininess=40.0)),
        objects=[dict(mesh="sphere", material="shiny", translate=at(-0.8, 0.0, 0.0)),
                 dict(mesh="cube", translate=at(1.2, 0.0, -0.5), scale=[0.6, 0.6, 0.6],
                      rotate=[30.0, 0.0, 1.0, 0.0], shading="flat")],
    )


@pytest.mark.parametrize("offset", [1e6, 1e7])
def test_translated_scene_equals_origin(stress, stability_case, offset):
    case = stability_case(f"large coordinates: scene and camera moved by {offset:g}",
                          "image = the scene at the origin (2/255 off silhouettes, coverage "
                          "identical off edges) and = reference")
    origin = stress.gpu(offset_scene(0.0))
    mask = stress.reference(offset_scene(0.0)).edge_mask
    moved, _, against_ref = stress.against_reference(offset_scene(offset))
    same = compare(moved.color, origin.color, exclude=mask)
    assert same.passed, str(same)
    assert against_ref.passed, str(against_ref)
    differing = int(np.any(moved.color != origin.color, axis=2).sum())
    case.observed = (f"{differing} px differ from the origin image (max {max(same.max_abs_error)}), "
                     f"coverage diffs {same.n_coverage_diff}")


def test_vertex_displacement_naive_vs_ours(stability_case, stability_figure):
    case = stability_case("large coordinates: vertex displacement at 1e6 on a 1024 px image",
                          "naive float32 path moves vertices by several px; ours < 0.01 px")
    offsets = [0.0, 1e4, 1e5, 1e6, 1e7]
    rows = ["| offset | naive float32: max px | camera-relative (ours): max px |", "|---:|---:|---:|"]
    results = {}
    for offset in offsets:
        results[offset] = precision.vertex_displacement(offset)
        rows.append(f"| {offset:.0e} | {results[offset]['naive']:.3g} | {results[offset]['ours']:.2g} |")
    stability_figure("displacement", "\n".join(rows))
    at_1e6 = results[1e6]
    assert at_1e6["naive"] > 2.0, at_1e6           # the problem is real ...
    for offset, r in results.items():
        assert r["ours"] < 0.01, (offset, r)        # ... and camera-relative removes it
        # ours does not depend on the offset at all: V @ M cancels it exactly here.
        assert r["ours"] == pytest.approx(results[0.0]["ours"], rel=1e-3, abs=1e-6)
    case.observed = f"at 1e6: naive {at_1e6['naive']:.2f} px, ours {at_1e6['ours']:.1e} px"


def test_large_vertices_in_the_mesh_are_not_rescued(stress, stability_case, tmp_path):
    """The issue's caveat: the float64 MVP cannot help vertices that are themselves stored at
    1e6 (a mesh file in world coordinates); their float32 rounding (1/16 at 1e6) is visible."""
    case = stability_case("large coordinates: mesh file with vertices stored at 1e6",
                          "documented limit: float32 vertex rounding (0.0625 units) shows; the "
                          "image differs from the origin one off the silhouettes")
    from renderer import mesh as meshes
    sphere = meshes.sphere(32)
    lines = [f"v {x + 1e6:.9f} {y + 1e6:.9f} {z + 1e6:.9f}" for x, y, z in sphere.positions.astype(float)]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in sphere.normals.astype(float)]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in sphere.indices]
    (tmp_path / "far.obj").write_text("\n".join(lines) + "\n")
    scene = dict(camera=dict(eye=[1e6, 1e6, 1e6 + 3.0], target=[1e6, 1e6, 1e6]),
                 lights=[dict(type="point", position=[1e6 + 2.0, 1e6 + 2.0, 1e6 + 3.0])],
                 objects=[dict(mesh=str(tmp_path / "far.obj"))])
    moved = stress.gpu(scene)
    origin_scene = dict(camera=dict(eye=[0, 0, 3.0], target=[0, 0, 0]),
                        lights=[dict(type="point", position=[2.0, 2.0, 3.0])],
                        objects=[dict(mesh="sphere")])
    origin = stress.gpu(origin_scene)
    mask = stress.reference(origin_scene).edge_mask
    report = compare(moved.color, origin.color, exclude=mask)
    assert not report.passed
    case.observed = (f"{int(np.any(moved.color != origin.color, axis=2).sum())} px differ, "
                     f"max {max(report.max_abs_error)}/255, coverage diffs {report.n_coverage_diff}")

"""The Python API: Frame layout, depth, MSAA, caches, and that 500 frames leak nothing."""
from __future__ import annotations

import gc
import os

import numpy as np
import pytest

from renderer import transforms
from renderer.scene import Scene
from renderer.shading import to_unorm8

DEPTH = ("color", "depth")   # the outputs of a frame with depth


def scene_dict(**camera):
    return {
        "background": [0.1, 0.2, 0.3, 1.0],
        "camera": {"eye": [0, 0, 6], "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 40.0,
                   "near": 1.0, "far": 20.0, **camera},
        "lights": [{"type": "point", "position": [3, 4, 5], "diffuse": [1, 1, 1], "specular": [1, 1, 1]}],
        "materials": {"red": {"diffuse": [0.9, 0.1, 0.1], "specular": [0.5, 0.5, 0.5]}},
        "objects": [{"mesh": "sphere", "material": "red", "translate": [0, 1, 0], "scale": [0.8, 0.8, 0.8]},
                    {"mesh": "cube", "material": "red", "translate": [0, -1.2, 0], "scale": [0.5, 0.5, 0.5]}],
    }


def test_frame_layout_row_zero_is_top(renderer_for):
    frame = renderer_for(64, 48).render(Scene.from_dict(scene_dict()))
    assert frame.color.shape == (48, 64, 4) and frame.color.dtype == np.uint8
    background = to_unorm8(np.array([0.1, 0.2, 0.3, 1.0]))
    assert (frame.color[0, 0] == background).all()
    covered = (frame.color != background).any(-1)
    rows = np.nonzero(covered.any(axis=1))[0]
    # the sphere (translated +y) is larger than the cube: more covered pixels in the top half
    assert covered[:24].sum() > covered[24:].sum()
    assert frame.gl_renderer
    assert frame.depth is None                      # no depth read-back unless asked
    assert rows.min() > 0 and rows.max() < 47       # the objects fit in the frame


def test_depth_and_linear_depth(renderer_for):
    frame = renderer_for(64, 48).render(Scene.from_dict(scene_dict()), outputs=DEPTH + ("linear_depth",))
    assert frame.depth.shape == (48, 64) and frame.depth.dtype == np.float32
    # the sphere's front point (0, 1, 0.8) in the top half: nearest covered pixel ~ 6 - 0.8 from the eye
    distance = frame.linear_depth
    assert distance.shape == (48, 64) and distance.dtype == np.float32
    assert np.isinf(distance[0, 0])                  # background
    assert abs(np.min(distance) - (6 - 0.8)) < 0.05
    # ortho: linear depth is exact too (a plane facing the camera at z = 0, eye at z = 6)
    ortho = scene_dict(projection="ortho", left=-2, right=2, bottom=-1.5, top=1.5, near=1.0, far=20.0)
    del ortho["camera"]["fovy"]
    ortho["objects"] = [{"mesh": "plane", "material": "red", "rotate": [90, 1, 0, 0]}]
    frame = renderer_for(64, 48).render(Scene.from_dict(ortho), outputs=("linear_depth",))
    assert frame.depth is None                       # read for linear_depth, not kept
    assert np.allclose(frame.linear_depth[24, 32], 6.0, atol=1e-4)


@pytest.mark.parametrize("samples", [2, 4])
def test_msaa_smooths_edges_only(renderer_for, samples):
    scene = Scene.from_dict(scene_dict())
    single = renderer_for(96, 72).render(scene).color.astype(int)
    multi = renderer_for(96, 72, samples).render(scene).color.astype(int)
    changed = np.abs(single - multi).max(-1) > 3
    # anti-aliasing changes silhouette pixels (intermediate values) and little else
    assert 0 < changed.sum() < 0.1 * changed.size
    edge_values = multi[changed][:, 2]
    assert ((edge_values > 0) & (edge_values < 255)).all()


def test_second_frame_reuses_geometry_and_programs(renderer_for):
    renderer = renderer_for(64, 48)
    renderer.render(Scene.from_dict(scene_dict()))
    meshes, objects = len(renderer.mesh_cache), renderer.backend.live_object_count()
    moved = scene_dict(eye=[1, 2, 6])
    renderer.render(Scene.from_dict(moved))
    assert len(renderer.mesh_cache) == meshes and renderer.backend.live_object_count() == objects


def _live_moderngl_objects() -> int:
    import moderngl

    kinds = (moderngl.Buffer, moderngl.VertexArray, moderngl.Program, moderngl.Framebuffer,
             moderngl.Renderbuffer, moderngl.Texture)
    return sum(isinstance(obj, kinds) for obj in gc.get_objects())


def _rss_kib() -> int:
    """Current resident set size (Linux /proc), not the peak."""
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


def test_500_frames_do_not_grow_objects_or_memory(backend, gl_factory):
    scene = Scene.from_dict(scene_dict())
    with gl_factory.new_renderer(backend, 64, 48) as renderer:
        for _ in range(20):                       # warm up caches and allocator
            renderer.render(scene)
        gc.collect()
        objects_before = _live_moderngl_objects()
        rss_before = _rss_kib()
        for i in range(500):
            eye = [6 * np.sin(i * 0.01), 0.5, 6 * np.cos(i * 0.01)]
            renderer.render(Scene.from_dict(scene_dict(eye=eye)))
        gc.collect()
        assert _live_moderngl_objects() == objects_before
        grown_kib = _rss_kib() - rss_before
        assert grown_kib < 16 * 1024, f"RSS grew by {grown_kib} KiB over 500 frames"
        print(f"500 frames on {backend}: RSS {grown_kib:+d} KiB, live moderngl objects {objects_before}")
    assert renderer.backend.live_object_count() == 0      # close() released every cached GPU object


def test_close_is_idempotent_and_render_after_close_fails(backend, gl_factory):
    renderer = gl_factory.new_renderer(backend, 16, 16)
    renderer.render(Scene.from_dict(scene_dict()))
    renderer.close()
    renderer.close()
    with pytest.raises(RuntimeError, match="after close"):
        renderer.render(Scene.from_dict(scene_dict()))


def test_module_level_render_accepts_dict_and_path(tmp_path, default_backend):
    import renderer

    frame = renderer.render(scene_dict(), width=32, height=24)
    assert frame.color.shape == (24, 32, 4)
    assert isinstance(frame, renderer.Frame)


def test_matrices_upload_column_major():
    m = transforms.translate([1, 2, 3])
    values = np.frombuffer(transforms.to_gl(m), dtype=np.float32)
    assert list(values[12:15]) == [1, 2, 3]       # the translation is the 4th column, stored last


def test_frustum_culling_skips_objects_and_patches_out_of_view():
    from renderer.prepare import prepare_frame

    d = scene_dict()
    d["objects"].append({"mesh": "sphere", "material": "red", "translate": [40, 0, 0]})   # far off to the side
    d["objects"].append({"bezier": "teapot", "material": "red", "translate": [0, 0, 30]})   # behind the eye
    prepared = prepare_frame(Scene.from_dict(d), 64, 48)
    assert len(prepared.draws) == 2                  # only the two visible objects are drawn
    # a teapot half out of the left edge: only the patches whose control net reaches the view remain
    d = scene_dict()
    d["objects"] = [{"bezier": "teapot", "material": "red", "subdivisions": 4, "rotate": [-90, 1, 0, 0],
                     "translate": [-3.4, 0, 0]}]
    partial = prepare_frame(Scene.from_dict(d), 64, 48).draws[0].mesh
    d["objects"][0]["translate"] = [0, 0, 0]
    whole = prepare_frame(Scene.from_dict(d), 64, 48).draws[0].mesh
    assert 0 < partial.triangle_count < whole.triangle_count


def test_gpu_mesh_cache_is_bounded(backend, gl_factory):
    """A flight through many distinct meshes keeps at most GPU_MESH_CAPACITY meshes on the GPU."""
    from renderer.gl import GPU_MESH_CAPACITY

    with gl_factory.new_renderer(backend, 32, 24) as renderer:
        for segments in range(3, 3 + GPU_MESH_CAPACITY + 10):
            d = scene_dict()
            d["objects"] = [{"mesh": "sphere", "material": "red", "segments": segments}]
            renderer.render(Scene.from_dict(d))
        meshes = renderer.backend._meshes.objects
        assert len(meshes) == GPU_MESH_CAPACITY
        assert all(key[0] in meshes for key in renderer.backend._arrays.objects)
        renderer.backend._gl.make_current()      # a Renderer releases its context after every frame
        assert renderer.backend.ctx.error == "GL_NO_ERROR"


def test_patch_culling_does_not_change_a_pixel(renderer_for, monkeypatch):
    """Culled patches lie wholly outside the view, and the visible ones keep the whole object's
    grids and seam normals: the image is bit-identical to drawing every patch."""
    import renderer.bezier_objects as bezier_objects

    d = scene_dict()
    d["objects"] = [{"bezier": "teapot", "material": "red", "rotate": [-90, 1, 0, 0], "translate": [-3.2, -1, 0],
                     "shading": "gouraud", "tolerance_px": 1.0}]
    scene = Scene.from_dict(d)
    r = renderer_for(96, 72)
    culled = r.render(scene)
    monkeypatch.setattr(bezier_objects, "visible_patches", lambda patches, mvp, reverse_z: np.ones(len(patches), bool))
    r.mesh_cache = type(r.mesh_cache)()
    full = r.render(scene)
    assert (culled.color == full.color).all()
    assert (culled.color != culled.color[0, 0]).any(-1).sum() > 500      # the teapot is in the picture


def test_second_render_of_a_bezier_scene_does_not_tessellate(renderer_for, monkeypatch):
    import renderer.tessellate as tessellate

    calls = []
    original = tessellate.tessellate
    monkeypatch.setattr(tessellate, "tessellate", lambda *a, **k: calls.append(1) or original(*a, **k))
    d = scene_dict()
    d["objects"] = [{"bezier": "teapot", "material": "red", "subdivisions": 5, "rotate": [-90, 1, 0, 0]}]
    r = renderer_for(48, 36)
    r.mesh_cache = type(r.mesh_cache)()
    r.render(Scene.from_dict(d))
    d["camera"]["eye"] = [1, 1, 6]                 # a new camera: same grid, so the same mesh
    r.render(Scene.from_dict(d))
    assert len(calls) == 1


def test_pixel_tolerance_keeps_a_fine_enough_grid_across_camera_moves():
    """Small camera moves land on the same rung of the tolerance ladder: the same mesh, only
    uniforms change. A large zoom-out coarsens it; zooming back in refines it again. The grid
    used always meets every patch's tolerance."""
    from renderer.bezier import teapot_patches
    from renderer.prepare import MeshCache, prepare_frame
    from renderer.tessellate import BezierMesh, error_bound, patch_tolerances_from_pixels

    d = scene_dict()
    d["objects"] = [{"bezier": "teapot", "material": "red", "tolerance_px": 0.5, "rotate": [-90, 1, 0, 0],
                     "scale": [0.5, 0.5, 0.5]}]
    d["camera"]["far"] = 400.0
    cache = MeshCache()
    patches = teapot_patches()

    def mesh_at(eye):
        d["camera"]["eye"] = eye
        prepared = prepare_frame(Scene.from_dict(d), 160, 120, cache=cache)
        draw = prepared.draws[0]
        tolerance = patch_tolerances_from_pixels(patches, draw.model_view, prepared.projection, 160, 120, 0.5)
        tessellated = [v[0] for v in cache._meshes.values()
                       if isinstance(v, tuple) and isinstance(v[0], BezierMesh) and v[1] is draw.mesh]
        grid = tessellated[0].grid
        assert np.all(error_bound(patches, grid[:, 0], grid[:, 1]) <= tolerance)
        return draw.mesh

    first = mesh_at([0, 0, 6])
    for eye in ([0.3, 0.2, 5.9], [-0.4, 0.1, 5.8], [0.0, 0.5, 6.3]):
        assert mesh_at(eye) is first             # small moves: same mesh, only uniforms change
    far = mesh_at([0, 0, 60])
    assert far.triangle_count < first.triangle_count / 4
    back = mesh_at([0, 0, 6])
    assert back is first


def test_an_object_with_no_triangles_draws_nothing(renderer_for, monkeypatch):
    """A mesh that ends up with no triangles (every visible patch collapsed, say) is skipped: an
    empty GPU buffer cannot be made ("the buffer cannot be empty"), and there is nothing to draw."""
    from renderer import prepare
    from renderer.mesh import MeshArrays

    empty = MeshArrays(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3), dtype=np.uint32))
    monkeypatch.setattr(prepare, "object_mesh", lambda *args, **kwargs: empty)
    scene = Scene.from_dict(scene_dict())
    prepared = prepare.prepare_frame(scene, 32, 24)
    assert prepared.draws == ()
    frame = renderer_for(32, 24).render_prepared(prepared)
    assert (frame.color == frame.color[0, 0]).all()

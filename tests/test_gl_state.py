"""The GL backend sets a context state (blend, depth writes, winding, culling, depth function,
clip mode: one RasterState record) only when a draw needs it changed: scenes that flip each of
them, in shuffled order on one Renderer, equal fresh Renderers byte for byte (colour and depth);
and the GL calls of a new camera's frame, counted."""
from __future__ import annotations

import dataclasses
import itertools
import random

import numpy as np

from renderer.scene import Camera, Material, Scene, SceneObject, load_scene
from renderer.resources import scenes_dir

WIDTH, HEIGHT = 80, 60


def state_scene(transparent: bool, mirrored: bool, culled: bool, reverse_z: bool) -> Scene:
    """Two opaque spheres, the nearer first (depth writes decide which shows) and cut by the near
    plane (culling decides whether its inside shows); scale x = -1 mirrors them; optionally a
    translucent sphere in front (blending, no depth writes)."""
    sx = -1.0 if mirrored else 1.0
    materials = {"red": Material(diffuse=(0.9, 0.2, 0.2)), "blue": Material(diffuse=(0.2, 0.3, 0.9)),
                 "glass": Material(diffuse=(0.2, 0.9, 0.4), specular=(0.5, 0.5, 0.5), alpha=0.5)}
    objects = [SceneObject(mesh="sphere", translate=(0.3, 0.0, 0.6), scale=(sx, 1.0, 1.0), rotate=(20.0, 0.0, 1.0, 0.0),
                           material="red", two_sided=not culled),
               SceneObject(mesh="sphere", translate=(-0.6, 0.2, -1.5), scale=(sx * 1.2, 1.2, 1.2), material="blue",
                           two_sided=not culled)]
    if transparent:
        objects.append(SceneObject(mesh="sphere", translate=(-0.4, -0.3, 1.0), scale=(0.4, 0.4, 0.4),
                                   material="glass"))
    camera = Camera(eye=(0.0, 0.0, 3.0), near=1.7, far=12.0, reverse_z=reverse_z)
    return Scene(camera=camera, lights=load_scene(scenes_dir() / "teapot.toml").lights, materials=materials,
                 objects=tuple(objects))


def test_state_changes_in_any_order_match_fresh_renders(gl_factory, backend):
    scenes = [state_scene(*flags) for flags in itertools.product((False, True), repeat=4)]
    truth = []
    for scene in scenes:
        with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
            frame = fresh.render(scene, outputs=("color", "depth"))
            truth.append((frame.color, frame.depth))
    # Each flag changes the image: a state left over from the frame before would show.
    for a, b in itertools.combinations(range(len(scenes)), 2):
        assert not (np.array_equal(truth[a][0], truth[b][0]) and np.array_equal(truth[a][1], truth[b][1])), (a, b)
    order = list(range(len(scenes))) * 3
    random.Random(13).shuffle(order)
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as shared:
        differing = []
        for i in order:
            frame = shared.render(scenes[i], outputs=("color", "depth"))
            if not (np.array_equal(frame.color, truth[i][0]) and np.array_equal(frame.depth, truth[i][1])):
                differing.append(i)
        # the views of render_views share the state too
        views = list(shared.render_views(scenes[5], [s.camera for s in scenes[::-1]], outputs=("color", "depth")))
    assert differing == [], f"frames that differ from a fresh render: scenes {sorted(set(differing))}"
    assert len(views) == len(scenes)


def test_a_new_camera_frame_of_one_object_makes_six_gl_calls(renderer_for):
    """A one-object frame whose camera is new (its compiled frame made by the camera before):
    the framebuffer's use and clear, one write of the uniform buffer (the Frame block's and the
    draw's camera parts; both blocks are bound already), one draw call, the flush that starts it
    before the Renderer checks the scene's files, and the read-back. No state is set (the one in
    force is the draw's), no uniform is written on its own. The same frame again: no write."""
    import os

    from helpers import counted_gl_calls
    from renderer.views import orbit

    renderer = renderer_for(64, 64)
    scene = Scene(camera=Camera(eye=(0.0, 0.6, 3.2)), lights=load_scene(scenes_dir() / "teapot.toml").lights,
                  materials={"m": Material(diffuse=(0.8, 0.25, 0.2), specular=(0.6, 0.6, 0.6), shininess=40.0)},
                  objects=(SceneObject(mesh="sphere", material="m"),))
    views = [dataclasses.replace(scene, camera=camera) for camera in orbit(scene, 8)]
    for view in views[:2]:
        renderer.render(view)
    calls_of = {}
    for name, view in (("new camera", views[2]), ("same Scene", views[2])):
        with counted_gl_calls(renderer.backend) as calls:
            frame = renderer.render(view)
        calls_of[name] = dict(calls)
        assert frame.color[..., :3].max() > 0
    each = {"Framebuffer.use": 1, "Framebuffer.clear": 1, "VertexArray.render": 1, "raw GL flush": 1,
            "Framebuffer.read_into": 1}
    if renderer.info.software and (os.cpu_count() or 1) < 2:    # one 64x64 bin: the file stamps first, no flush
        del each["raw GL flush"]
    assert calls_of == {"new camera": {**each, "Buffer.write": 1}, "same Scene": each}


def test_cpu_work_overlaps_the_rasterizing_only_where_that_leaves_it_a_core(renderer_for):
    """`meanwhile` (the scene's file stamps, the next view's prepare) runs after the draws are
    sent, with a flush to start them, on a GPU and on a software rasterizer whose frame has fewer
    64x64 bins than there are CPUs (llvmpipe runs a thread per CPU); otherwise before the draws.
    The frame is the same either way."""
    import os

    from helpers import counted_gl_calls

    scene = load_scene(scenes_dir() / "teapot.toml")
    for width, height in ((64, 64), (640, 480)):
        renderer = renderer_for(width, height)
        bins = -(-width // 64) * -(-height // 64)
        overlaps = not renderer.info.software or bins < (os.cpu_count() or 1)
        expected = renderer.render(scene).color
        draws_before = []
        with counted_gl_calls(renderer.backend) as calls:
            frame = renderer.backend.render_prepared(renderer.prepare(scene),
                                                     meanwhile=lambda: draws_before.append(calls["VertexArray.render"]))
        assert draws_before == [1 if overlaps else 0], (width, height, bins, os.cpu_count())
        assert calls["raw GL flush"] == (1 if overlaps else 0)
        assert np.array_equal(frame.color, expected) and expected[..., :3].max() > 0


def test_counting_gl_calls_leaves_moderngl_as_it_was(renderer_for):
    """renderer.gl_calls patches ModernGL's classes (and the backend's raw functions) inside its
    block only: afterwards every attribute is the one from before, and nothing more is counted."""
    import _moderngl
    import moderngl

    from renderer.gl_calls import counted_gl_calls

    renderer = renderer_for(16, 16)
    classes = (moderngl.Context, moderngl.Buffer, moderngl.Framebuffer, moderngl.VertexArray, moderngl.Texture,
               moderngl.Program, moderngl.Renderbuffer, _moderngl.Uniform, _moderngl.UniformBlock)
    before = [dict(vars(cls)) for cls in classes], dict(vars(renderer.backend._raw))
    with counted_gl_calls(renderer.backend._raw) as counts:
        renderer.render(Scene(objects=(SceneObject(mesh="sphere"),)))
    assert counts["VertexArray.render"] >= 1 and counts["Framebuffer.read_into"] == 1
    assert ([dict(vars(cls)) for cls in classes], dict(vars(renderer.backend._raw))) == before
    total = sum(counts.values())
    renderer.render(Scene(objects=(SceneObject(mesh="sphere"),)))
    assert sum(counts.values()) == total

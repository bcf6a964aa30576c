"""Shadows (issue 30, docs/shadows.md): the scene fields, byte-identical frames without them, the
GPU's shadow maps against the reference's exact ray-cast shadows for every light kind, acne,
peter-panning, the closed room, and the maps kept across cameras."""
from __future__ import annotations

import functools
import random

import numpy as np
import pytest

from renderer import Renderer
from renderer.errors import SceneError
from renderer.masks import dilate3x3
from renderer.scene import Light, Scene, SceneObject

LIGHTS = {
    "directional": {"type": "directional", "direction": [-0.5, -1.0, -0.3]},
    "spot": {"type": "spot", "position": [1.0, 4.0, 1.0], "direction": [-0.25, -1.0, -0.25], "cutoff": 35.0,
             "exponent": 0.0},
    "point": {"type": "point", "position": [1.0, 3.0, 1.0]},
}
SIZE = 128


def sphere_over_plane(kind: str, shadows: bool = True, shading: str = "phong", eye=(0.0, 4.0, 6.0), **light) -> dict:
    return {"camera": {"eye": list(eye), "target": [0.0, -0.5, 0.0]}, "ambient": [0.1, 0.1, 0.1],
            "lights": [{**LIGHTS[kind], "shadows": shadows, **light}],
            "objects": [{"mesh": "plane", "scale": [5.0, 1.0, 5.0], "translate": [0.0, -1.0, 0.0], "shading": shading},
                        {"mesh": "sphere", "scale": [0.6] * 3, "translate": [0.0, 0.2, 0.0], "shading": shading}]}


# Shadows do not depend on how the context was made: these tests run on the default backend only
# (EGL, else OSMesa; the conftest's `backend` would run each on both), to keep the default run short.
@pytest.fixture
def backend():
    from gl_helpers import require_backend

    require_backend(None)


@pytest.fixture
def renderer_for(backend, gl_factory):
    return functools.partial(gl_factory.renderer, None)


@pytest.fixture(scope="module")
def reference():
    with Renderer(SIZE, SIZE, backend="reference") as r:
        yield r


def shadowed(on: np.ndarray, off: np.ndarray) -> np.ndarray:
    """Pixels a shadow darkened: the frame with shadows differs from the one without."""
    return (on[..., :3] != off[..., :3]).any(axis=2)


# --- the scene format ------------------------------------------------------------------------------

def test_shadow_fields_default_off_and_round_trip():
    light = Light(type="point", position=(0, 1, 0))
    assert (light.shadows, light.shadow_map_size, light.shadow_bias, light.shadow_filter,
            light.shadow_pcf_radius) == (False, 2048, 1.0, "hard", 1)
    assert "shadows" not in light.to_dict()
    obj = SceneObject(mesh="cube")
    assert obj.casts_shadows is None and obj.receives_shadows
    scene = Scene.from_dict({"lights": [{**LIGHTS["spot"], "shadows": True, "shadow_map_size": 512,
                                         "shadow_filter": "pcf", "shadow_pcf_radius": 2, "shadow_bias": 0.5}],
                             "objects": [{"mesh": "cube", "casts_shadows": False, "receives_shadows": False}]})
    assert Scene.from_dict(scene.to_dict()) == scene
    assert scene.lights[0].to_dict()["shadow_map_size"] == 512


@pytest.mark.parametrize("field, value, message", [
    ("shadow_map_size", 1000, "lights[0].shadow_map_size: must be a power of two in [256, 16384], got 1000"),
    ("shadow_map_size", 128, "lights[0].shadow_map_size: must be a power of two in [256, 16384], got 128"),
    ("shadow_map_size", 32768, "lights[0].shadow_map_size: must be a power of two in [256, 16384], got 32768"),
    ("shadow_bias", -0.5, "lights[0].shadow_bias: must be in [0, 64] (texels of normal offset), got -0.5"),
    ("shadow_filter", "soft", "lights[0].shadow_filter: unknown value 'soft' (allowed: hard, pcf)"),
    ("shadows", 1, "lights[0].shadows: expected true or false, got 1"),
    ("shadow_pcf_radius", 0, "lights[0].shadow_pcf_radius: must be >= 1, got 0"),
    ("shadow_pcf_radius", 2, 'lights[0].shadow_pcf_radius: only with shadow_filter = "pcf", got 2'),
    ("shadow_pcf_radius", 9, "lights[0].shadow_pcf_radius: 9"),
    ("shadow_sizes", 2, "lights[0]: unknown key 'shadow_sizes'"),
])
def test_bad_shadow_fields_are_one_line_errors(field, value, message):
    light = {**LIGHTS["point"], field: value}
    if field == "shadow_pcf_radius" and "only with" not in message:
        light["shadow_filter"] = "pcf"
    with pytest.raises(SceneError) as error:
        Scene.from_dict({"lights": [light], "objects": [{"mesh": "cube"}]})
    assert str(error.value).startswith(message) and "\n" not in str(error.value) and len(str(error.value)) <= 300


def test_bad_object_shadow_fields_name_the_field():
    with pytest.raises(SceneError, match=r"^objects\[0\]\.receives_shadows: expected true or false, got 'no'$"):
        Scene.from_dict({"objects": [{"mesh": "cube", "receives_shadows": "no"}]})


def test_shadows_without_a_caster_warn(renderer_for):
    scene = sphere_over_plane("point")
    for obj in scene["objects"]:
        obj["casts_shadows"] = False
    with pytest.warns(Warning, match="no object casts a shadow"):
        frame = renderer_for(64, 64).render(scene)
    assert frame.color.any()


def test_maps_beyond_the_memory_limits_are_refused_before_allocating(renderer_for):
    """A cube map above one texture's bytes (8192: 1.5 GiB), and maps above the frame's total."""
    with pytest.raises(SceneError, match=r"^lights\[0\]\.shadow_map_size: a cube map \(6 faces\) of 8192 takes 1536 MiB"):
        renderer_for(64, 64).render(sphere_over_plane("point", shadow_map_size=8192))
    scene = sphere_over_plane("directional", shadow_map_size=16384)
    scene["lights"] *= 3                         # 3 GiB of maps
    with pytest.raises(SceneError, match=r"^lights\[0\]\.shadow_map_size: the frame's shadow maps would take 3072 MiB"):
        renderer_for(64, 64).render(scene)


# --- without shadows nothing changes ---------------------------------------------------------------

def test_shadows_off_or_not_received_render_byte_identical(renderer_for):
    """A light with shadows = false, and shadows on where no object receives them (the maps are
    rendered, the draws compile the variant without them), give the frame of a scene without
    the fields, in every output."""
    renderer = renderer_for(96, 96)
    outputs = ("color", "depth", "normal", "object_id")
    for kind in LIGHTS:
        plain = sphere_over_plane(kind)
        del plain["lights"][0]["shadows"]
        truth = renderer.render(plain, outputs=outputs)
        off = renderer.render(sphere_over_plane(kind, shadows=False), outputs=outputs)
        unreceived = sphere_over_plane(kind)
        for obj in unreceived["objects"]:
            obj["receives_shadows"] = False
        none_received = renderer.render(unreceived, outputs=outputs)
        on = renderer.render(sphere_over_plane(kind), outputs=outputs)
        for name in outputs:
            assert np.array_equal(getattr(off, name), getattr(truth, name)), (kind, name)
            assert np.array_equal(getattr(none_received, name), getattr(truth, name)), (kind, name)
            if name != "color":      # only colour is shadowed
                assert np.array_equal(getattr(on, name), getattr(truth, name)), (kind, name)
        assert shadowed(on.color, truth.color).sum() > 100, kind


# --- accuracy against the exact reference ---------------------------------------------------------

@pytest.mark.parametrize("kind", list(LIGHTS))
def test_the_plane_s_shadow_agrees_with_the_exact_one(renderer_for, reference, kind):
    """The plane's shadowed/lit pixels on the GPU (default map) against the reference's exact
    ray-cast shadows: at least 99.9 % agree outside a 2-pixel band around the exact boundary."""
    gpu = renderer_for(SIZE, SIZE)
    on = gpu.render(sphere_over_plane(kind), outputs=("color", "object_id"))
    off = gpu.render(sphere_over_plane(kind, shadows=False)).color
    exact_on = reference.render(sphere_over_plane(kind)).color
    exact_off = reference.render(sphere_over_plane(kind, shadows=False)).color
    exact = shadowed(exact_on, exact_off)
    plane = on.object_id == 1
    band = exact & dilate3x3(~exact) | ~exact & dilate3x3(exact)      # the boundary itself
    band = dilate3x3(dilate3x3(band))
    judged = plane & ~band
    assert exact[judged].sum() > 50                                    # a shadow is there to judge
    agree = (shadowed(on.color, off) == exact)[judged].mean()
    assert agree >= 0.999, f"{kind}: {agree:.5f}"


@pytest.mark.parametrize("kind", list(LIGHTS))
@pytest.mark.parametrize("shading, light", [("phong", {}), ("gouraud", {}), ("flat", {}),
                                            ("phong", {"shadow_filter": "pcf"})])
def test_the_gpu_matches_the_reference_outside_its_mask(renderer_for, reference, kind, shading, light):
    """As `renderer check` compares: outside the reference's exclusion mask (which holds the
    band a map of this size cannot decide) the shadowed frames agree within 2 levels."""
    scene = sphere_over_plane(kind, shading=shading, **light)
    gpu = renderer_for(SIZE, SIZE).render(scene).color
    exact = reference.render(scene)
    difference = np.abs(gpu.astype(int) - exact.color.astype(int)).max(axis=2)
    assert difference[~exact.edge_mask].max() <= 2
    assert exact.edge_mask.mean() < 0.25


def test_no_acne_under_a_grazing_light(renderer_for):
    """A plane under a light 80 degrees from its normal and a lit sphere: the same pixels with
    shadows on and off wherever n.l > 0.1."""
    renderer = renderer_for(SIZE, SIZE)
    angle = np.radians(80.0)
    light = {"type": "directional", "direction": [float(np.sin(angle)), -float(np.cos(angle)), 0.0]}
    plane = {"camera": {"eye": [0.0, 5.0, 5.0], "target": [0.0, 0.0, 0.0]}, "lights": [light],
             "objects": [{"mesh": "plane", "scale": [4.0, 1.0, 4.0]}]}
    sphere = {"camera": {"eye": [0.0, 0.0, 5.0], "target": [0.0, 0.0, 0.0]},
              "lights": [{"type": "directional", "direction": [-1.0, -0.5, -1.0]}], "objects": [{"mesh": "sphere"}]}
    for scene in (plane, sphere):
        off = renderer.render(scene, outputs=("color", "normal"))
        scene["lights"][0]["shadows"] = True
        on = renderer.render(scene).color
        travel = np.array(scene["lights"][0]["direction"], float)
        n_dot_l = off.normal @ (-travel / np.linalg.norm(travel))
        lit = n_dot_l > 0.1
        assert lit.sum() > 1000
        assert np.array_equal(on[lit], off.color[lit])


def test_no_peter_panning(renderer_for, reference):
    """A box resting on a plane: its shadow on the GPU touches its base within 1 pixel: every
    plane pixel next to the box that the exact shadow darkens is within a pixel of the GPU's."""
    scene = {"camera": {"eye": [3.0, 3.0, 5.0], "target": [0.0, 0.0, 0.0]},
             "lights": [{"type": "directional", "direction": [-1.0, -1.0, 0.3], "shadows": True}],
             "objects": [{"mesh": "plane", "scale": [4.0, 1.0, 4.0]},
                         {"mesh": "cube", "scale": [0.5] * 3, "translate": [0.0, 0.5, 0.0]}]}
    off_scene = {**scene, "lights": [{**scene["lights"][0], "shadows": False}]}
    gpu = renderer_for(SIZE, SIZE)
    on = gpu.render(scene, outputs=("color", "object_id"))
    gpu_shadow = shadowed(on.color, gpu.render(off_scene).color)
    exact = shadowed(reference.render(scene).color, reference.render(off_scene).color)
    plane, box = on.object_id == 1, on.object_id == 2
    contact = plane & dilate3x3(dilate3x3(box)) & exact
    assert contact.sum() > 10
    assert dilate3x3(gpu_shadow)[contact].all()


def test_a_point_light_in_a_closed_room_shadows_all_six_walls(renderer_for, reference):
    """A point light at the centre of a closed box room, a small sphere towards each wall: each
    wall, seen from inside, has a shadow, and the GPU's agrees with the exact one."""
    axes = np.vstack([np.eye(3), -np.eye(3)])
    objects = [{"mesh": "cube", "scale": [2.0] * 3, "two_sided": True}]
    objects += [{"mesh": "sphere", "scale": [0.25] * 3, "translate": (0.9 * axis).tolist(), "segments": 16}
                for axis in axes]
    light = {"type": "point", "position": [0.0, 0.0, 0.0], "attenuation": [1.0, 0.0, 0.0]}
    gpu = renderer_for(64, 64)
    with Renderer(64, 64, backend="reference") as exact_renderer:
        for axis in axes:
            side = np.roll(axis, 1)
            eye = (-1.5 * axis + 1.2 * side).tolist()
            scenes = [{"camera": {"eye": eye, "target": (2.0 * axis).tolist(), "up": np.roll(axis, 2).tolist(),
                                  "fovy": 70.0},
                       "ambient": [0.2, 0.2, 0.2], "lights": [{**light, "shadows": shadows}], "objects": objects}
                      for shadows in (True, False)]
            on = gpu.render(scenes[0], outputs=("color", "object_id"))
            room = on.object_id == 1
            gpu_shadow = shadowed(on.color, gpu.render(scenes[1]).color) & room
            exact = shadowed(exact_renderer.render(scenes[0]).color, exact_renderer.render(scenes[1]).color) & room
            assert gpu_shadow.sum() > 30, axis
            band = dilate3x3(dilate3x3(exact & dilate3x3(~exact) | ~exact & dilate3x3(exact)))
            assert (gpu_shadow == exact)[room & ~band].mean() >= 0.995, axis


# --- the maps are kept while the light and casters stay put -----------------------------------------

@pytest.mark.parametrize("shrunk", [False, True])
def test_shadow_maps_are_kept_across_cameras_and_frames_match_fresh_renders(renderer_for, gl_factory, backend,
                                                                          monkeypatch, shrunk):
    """A new camera keeps the map (none is rendered again); every frame of a shuffled sequence
    with repeats (cameras, lights, casters, filters, shadows off) equals a fresh Renderer's, with
    the caches as shipped and with one map and one compiled frame kept (every frame evicts)."""
    scenes = [sphere_over_plane(kind, eye=eye, **light)
              for kind in LIGHTS for eye in ((0.0, 4.0, 6.0), (3.0, 3.0, 4.0))
              for light in ({}, {"shadow_filter": "pcf", "shadow_map_size": 512})]
    moved = sphere_over_plane("spot")
    moved["objects"][1]["translate"] = [0.5, 0.2, 0.0]
    scenes += [moved, sphere_over_plane("point", shadows=False)]
    truth = []
    for scene in scenes:
        with gl_factory.new_renderer(backend, 64, 64) as fresh:
            truth.append(fresh.render(scene).color)
    if shrunk:
        import renderer.gl

        monkeypatch.setattr(renderer.gl, "SHADOW_MAP_CAPACITY", 1)
        monkeypatch.setattr(renderer.gl, "COMPILED_FRAME_CAPACITY", 1)
        shared = gl_factory.new_renderer(backend, 64, 64)
    else:
        shared = renderer_for(64, 64)
    shared.render(scenes[0])
    kept = dict(shared.backend._shadow_maps.objects)
    shared.render(scenes[2])                     # the same light and casters, another camera
    assert dict(shared.backend._shadow_maps.objects) == kept
    order = [i for i in range(len(scenes)) for _ in range(1 + i % 2)]
    random.Random(30).shuffle(order)
    differing = [i for i in order if not np.array_equal(shared.render(scenes[i]).color, truth[i])]
    assert differing == []
    assert len(shared.backend._shadow_maps.objects) == 1 if shrunk else len(shared.backend._shadow_maps.objects) > 1


# --- every output, MSAA, reverse-Z and the infinite far plane ---------------------------------------

@pytest.mark.parametrize("camera", [{"reverse_z": True, "far": float("inf")}, {"far": float("inf")},
                                    {"reverse_z": True}])
def test_shadows_with_reverse_z_and_the_infinite_far_plane_match_the_reference(renderer_for, reference, camera):
    scene = sphere_over_plane("spot")
    scene["camera"].update(camera)
    gpu = renderer_for(SIZE, SIZE).render(scene).color
    exact = reference.render(scene)
    assert np.abs(gpu.astype(int) - exact.color.astype(int)).max(axis=2)[~exact.edge_mask].max() <= 2
    assert shadowed(exact.color, reference.render(sphere_over_plane("spot", shadows=False)).color).sum() > 100


def test_msaa_shadows_the_colour_as_one_sample_does(renderer_for):
    """With 4 samples the shadow falls where it falls at one sample: the interior of each side
    of its boundary is the same class; the other outputs are those of the frame without shadows."""
    outputs = ("color", "depth", "normal", "object_id")
    one = renderer_for(SIZE, SIZE)
    four = renderer_for(SIZE, SIZE, 4)
    on1, off1 = (one.render(sphere_over_plane("point", shadows=s)).color for s in (True, False))
    on4 = four.render(sphere_over_plane("point"), outputs=outputs)
    off4 = four.render(sphere_over_plane("point", shadows=False), outputs=outputs)
    for name in outputs[1:]:
        assert np.array_equal(getattr(on4, name), getattr(off4, name))
    single, multi = shadowed(on1, off1), shadowed(on4.color, off4.color)
    inside = ~dilate3x3(dilate3x3(single & dilate3x3(~single) | ~single & dilate3x3(single)))
    plane = on4.object_id == 1
    assert single[plane & inside].sum() > 100
    assert np.array_equal(single[plane & inside], multi[plane & inside])


# --- work skipped ------------------------------------------------------------------------------------

def test_no_map_without_shadows_without_casters_or_for_casters_outside_it(renderer_for):
    """A light without shadows and a scene without casters get no map (and no pass); a spot's
    map draws only the casters in its cone."""
    renderer = renderer_for(64, 64)
    assert renderer.prepare(sphere_over_plane("spot", shadows=False)).shadows == ()
    uncast = sphere_over_plane("spot")
    for obj in uncast["objects"]:
        obj["casts_shadows"] = False
    with pytest.warns(Warning):
        assert renderer.prepare(uncast).shadows == ()
    aside = sphere_over_plane("spot")
    aside["objects"].append({"mesh": "cube", "scale": [0.3] * 3, "translate": [-4.0, 0.0, 4.0]})
    shadow, = renderer.prepare(aside).shadows
    (_, meeting), = shadow.faces
    assert meeting == (0, 1)                 # the plane and the sphere, not the cube far outside the cone
    before = len(renderer.backend._shadow_maps.objects)
    renderer.render(sphere_over_plane("spot", shadows=False))
    assert len(renderer.backend._shadow_maps.objects) == before


def test_a_transparent_object_casts_only_when_asked(renderer_for):
    renderer = renderer_for(64, 64)
    glass = sphere_over_plane("directional")
    glass["materials"] = {"glass": {"alpha": 0.5}}
    glass["objects"][1]["material"] = "glass"
    assert [c.object_index for c in renderer.prepare(glass).casters] == [0]
    glass["objects"][1]["casts_shadows"] = True
    assert [c.object_index for c in renderer.prepare(glass).casters] == [0, 1]


def test_pbr_materials_cast_by_their_alpha_mode(renderer_for):
    """A PBR material casts unless its alpha mode is "blend" (the draw's own rule, prepare.is_transparent),
    whatever its alphas: a mask or opaque material whose base colour has alpha below 1 casts, a
    blend one with alpha 1 does not."""
    renderer = renderer_for(64, 64)
    casting = {"opaque": [0.8, 0.8, 0.8, 0.4], "mask": [0.8, 0.8, 0.8, 0.6], "blend": [0.8, 0.8, 0.8, 1.0]}
    for mode, base in casting.items():
        scene = sphere_over_plane("directional")
        scene["materials"] = {"m": {"model": "pbr", "base_color": base, "alpha_mode": mode}}
        scene["objects"][1]["material"] = "m"
        expected = [0] if mode == "blend" else [0, 1]
        assert [c.object_index for c in renderer.prepare(scene).casters] == expected, mode


# --- the command ---------------------------------------------------------------------------------------

def test_the_command_s_shadows_and_ground(tmp_path, capsys):
    from helpers import run_command

    import trimesh

    model = tmp_path / "box.stl"
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(model)
    code, out, _ = run_command(["render", "--help"], capsys)
    assert code == 0 and "--shadows" in out and "--ground" in out
    images = {}
    for name, extra in (("plain", []), ("ground", ["--ground"]), ("both", ["--ground", "--shadows"])):
        path = tmp_path / f"{name}.png"
        code, _, err = run_command(["render", model, "-o", path, "--width", 96, "--height", 72, *extra], capsys)
        assert code == 0, err
        from PIL import Image
        images[name] = np.asarray(Image.open(path))
    assert not np.array_equal(images["plain"], images["ground"])
    assert shadowed(images["both"], images["ground"]).sum() > 50           # the box's shadow on the ground
    code, _, err = run_command(["render", "teapot", "-o", tmp_path / "no.png", "--ground"], capsys)
    assert code == 2 and "--ground: only for a mesh file" in err and not (tmp_path / "no.png").exists()


def test_several_shadowed_lights_of_every_kind_and_a_texture_match_the_reference(renderer_for, reference):
    """A directional, a spot and a point light, each with its map (2D and cube maps in one
    variant), over a textured plane of 32 x 32 quads (Phong, and Gouraud's modulated and added
    parts: per vertex, so the plane needs vertices inside the shadows)."""
    from renderer import Mesh

    texture = np.random.default_rng(30).integers(0, 255, (8, 8, 3), dtype=np.uint8)
    n = 32
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    positions = np.stack([2 * u - 1, np.zeros_like(u), 1 - 2 * v], axis=-1).reshape(-1, 3)
    index = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    quad = Mesh(positions, faces, uvs=np.stack([u, v], axis=-1).reshape(-1, 2))
    for shading in ("phong", "gouraud"):
        scene = sphere_over_plane("directional", shading=shading)
        scene["lights"] = [{**LIGHTS[kind], "shadows": True, "diffuse": [0.4, 0.4, 0.4], "specular": [0.3] * 3}
                           for kind in LIGHTS]
        scene["materials"] = {"checks": {"texture": texture, "texture_filter": "nearest", "specular": [0.5] * 3}}
        scene["objects"][0].update(mesh=quad, material="checks")
        gpu = renderer_for(SIZE, SIZE).render(scene).color
        exact = reference.render(scene)
        off = reference.render({**scene, "lights": [{**light, "shadows": False} for light in scene["lights"]]}).color
        assert shadowed(exact.color, off).sum() > 300
        assert np.abs(gpu.astype(int) - exact.color.astype(int)).max(axis=2)[~exact.edge_mask].max() <= 2, shading


def test_a_map_above_the_gpu_s_largest_texture_is_an_error(gl_factory, backend):
    with gl_factory.new_renderer(backend, 64, 64) as renderer:
        renderer.backend.ctx.info["GL_MAX_TEXTURE_SIZE"] = 1024      # as a GPU with smaller textures reports
        with pytest.raises(SceneError, match=r"^lights\[0\]\.shadow_map_size: 2048 is above the GPU's largest "
                                             r"texture \(1024, "):
            renderer.render(sphere_over_plane("spot"))
        renderer.backend.ctx.info["GL_MAX_CUBE_MAP_TEXTURE_SIZE"] = 512   # a point light's map is a cube map
        objects = len(renderer.backend._targets.objects)
        with pytest.raises(SceneError, match=r"^lights\[0\]\.shadow_map_size: 1024 is above the GPU's largest "
                                             r"cube map \(512, "):
            renderer.render(sphere_over_plane("point", shadow_map_size=1024))
        assert len(renderer.backend._targets.objects) == objects          # refused before the frame's target


def test_a_bad_shadow_field_in_a_scene_file_exits_2_and_writes_nothing(tmp_path, capsys):
    from helpers import run_command

    scene = tmp_path / "bad.toml"
    scene.write_text('[[lights]]\ntype = "point"\nposition = [0, 2, 0]\nshadows = true\nshadow_map_size = 3000\n\n'
                     '[[objects]]\nmesh = "cube"\n')
    code, _, err = run_command(["render", scene, "-o", tmp_path / "out.png"], capsys)
    assert code == 2 and "lights[0].shadow_map_size: must be a power of two in [256, 16384], got 3000" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out.png").exists()


def test_an_orbit_keeps_one_map_and_equals_each_view_rendered_alone(gl_factory, backend):
    """render_views of an orbit renders the light's map once, and each view equals a fresh render."""
    import dataclasses

    from renderer import orbit
    from renderer.scene import Scene

    scene = Scene.from_dict(sphere_over_plane("directional"))
    cameras = orbit(scene, 3, 30.0)
    with gl_factory.new_renderer(backend, 64, 64) as renderer:
        views = [frame.color for frame in renderer.render_views(scene, cameras)]
        assert len(renderer.backend._shadow_maps.objects) == 1
    for camera, view in zip(cameras, views):
        with gl_factory.new_renderer(backend, 64, 64) as fresh:
            assert np.array_equal(fresh.render(dataclasses.replace(scene, camera=camera)).color, view)
    assert not np.array_equal(views[0], views[1])


@pytest.mark.parametrize("kind", list(LIGHTS))
def test_renderer_check_passes_on_shadowed_scenes(tmp_path, capsys, kind):
    """`renderer check` (the GPU against the reference, its tolerances and exclusion mask) at the
    default shadow settings, the scene written as a file."""
    from helpers import run_command

    light = "\n".join(f"{key} = {value!r}".replace("'", '"') for key, value in LIGHTS[kind].items())
    scene = tmp_path / "shadowed.toml"
    scene.write_text(f"ambient = [0.1, 0.1, 0.1]\n[camera]\neye = [0.0, 4.0, 6.0]\ntarget = [0.0, -0.5, 0.0]\n\n"
                     f"[[lights]]\n{light}\nshadows = true\n\n"
                     f"[[objects]]\nmesh = \"plane\"\nscale = [5.0, 1.0, 5.0]\ntranslate = [0.0, -1.0, 0.0]\n\n"
                     f"[[objects]]\nmesh = \"sphere\"\nscale = [0.6, 0.6, 0.6]\ntranslate = [0.0, 0.2, 0.0]\n")
    code, out, err = run_command(["check", scene, "--width", 128, "--height", 96], capsys)
    assert code == 0 and "result: PASS" in out, out + err

"""Image-based lighting (renderer/environment.py): the GPU's split-sum approximation against the
reference's numerical integration of the same BRDF (a white furnace within 1 %, a sky), the
environment's rotation and intensity, its cache, and bad environment files."""
from __future__ import annotations

import math

import numpy as np
import pytest

from renderer import reference
from renderer.environment import Environment, prefilter, sky
from renderer.errors import SceneError
from renderer.hdr import write_hdr
from renderer.prepare import prepare_frame
from renderer.scene import Scene


def spheres(environment, materials, size, **scene) -> Scene:
    """Spheres in a row, one per (metallic, roughness), lit by the environment alone."""
    count = len(materials)
    table = {f"m{k}": {"model": "pbr", "base_color": [0.9, 0.6, 0.3], "metallic": m, "roughness": r}
             for k, (m, r) in enumerate(materials)}
    objects = [{"mesh": "sphere", "segments": 48, "material": f"m{k}", "translate": [2.2 * k - 1.1 * (count - 1), 0, 0]}
               for k in range(count)]
    half = 1.1 * count
    return Scene(**{**Scene.from_dict({
        "camera": {"projection": "ortho", "eye": [0, 0, 4], "target": [0, 0, 0], "left": -half, "right": half,
                   "bottom": -half * size[1] / size[0], "top": half * size[1] / size[0]},
        "lights": [], "materials": table, "objects": objects}).__dict__, "environment": environment, **scene})


def per_sphere_errors(renderer_for, scene, size):
    prepared = prepare_frame(scene, *size)
    gpu, ref = renderer_for(*size).render_prepared(prepared), reference.render_prepared(prepared)
    frame = renderer_for(*size).render_prepared(prepared, ("color", "object_id"))
    keep = ~ref.edge_mask & (frame.object_id > 0)
    g, r = gpu.color[..., :3].astype(int), ref.color[..., :3].astype(int)
    return [(g[keep & (frame.object_id == k + 1)], r[keep & (frame.object_id == k + 1)])
            for k in range(len(scene.objects))]


def test_a_white_furnace_agrees_within_one_percent(default_backend, gl_factory):
    """Base colour 1 in a uniform environment of radiance 1: what the BRDF keeps of the light
    (nearly all of it for a smooth metal, about 0.3 for a metal of roughness 1 at normal incidence),
    split-summed on the GPU and integrated by the reference, within 1 % (and 1 level for 8 bits)."""
    materials = [(0.0, 0.3), (0.0, 1.0), (1.0, 0.2), (1.0, 0.6), (1.0, 1.0)]
    size = (70, 14)                # one GL backend: the reference's integration is the cost here
    scene = spheres(Environment(np.ones((16, 32, 3))), materials, size)
    scene = Scene(**{**scene.__dict__, "materials": {k: Scene.from_dict({"materials": {k: {**v.to_dict(), "base_color": [1, 1, 1]}}}).materials[k]
                                                     for k, v in scene.materials.items() if k != "default"}})
    for gpu, ref in per_sphere_errors(lambda w, h: gl_factory.renderer(None, w, h), scene, size):
        assert len(ref) > 30 and ref.min() > 40
        assert (np.abs(gpu - ref) <= 0.01 * ref + 1).all()


@pytest.mark.slow
def test_a_sky_against_the_integral(renderer_for):
    """A sky with a ground (no sun): dielectrics within 3/255 at the 99th percentile for roughness
    0.3 and up; metals, where the split sum is furthest from the integral at grazing angles,
    within 7/255 (docs/materials.md has the table, with a sun too)."""
    materials = [(0.0, 0.3), (0.0, 0.6), (0.0, 1.0), (1.0, 0.3), (1.0, 0.6), (1.0, 1.0)]
    scene = spheres(Environment(sky(32, sun=0.0)), materials, (192, 32))
    for (metallic, _), (gpu, ref) in zip(materials, per_sphere_errors(renderer_for, scene, (192, 32))):
        error = np.abs(gpu - ref).max(axis=1)
        assert np.percentile(error, 99) <= (3 if metallic == 0.0 else 7), (metallic, np.percentile(error, 99))


@pytest.mark.parametrize("samples", [0, 32])
def test_rotation_and_intensity_turn_and_scale_the_environment(renderer_for, samples):
    """environment_rotation 90 (about +y, right-handed: what was down -z, u = 0, is then along
    -x, u = 0.75) draws as the map rolled a quarter turn towards -u, and environment_intensity 0.5
    as the map halved, within one level, by the split sum and with environment_samples."""
    env = sky(16, sun=1.0)
    size = (48, 24)
    base = spheres(Environment(env), [(1.0, 0.5), (0.0, 0.5)], size, environment_samples=samples)
    turned = Scene(**{**base.__dict__, "environment_rotation": 90.0, "environment_intensity": 0.5})
    rolled = Scene(**{**base.__dict__, "environment": Environment(np.roll(env, -env.shape[1] // 4, axis=1) * 0.5)})
    a, b = (renderer_for(*size).render(s).color.astype(int) for s in (turned, rolled))
    assert np.abs(a - b).max() <= 1
    assert np.abs(a - renderer_for(*size).render(base).color.astype(int)).max() > 20


def test_the_prefiltered_environment_is_cached_by_content_and_changes_no_pixel(gl_factory, backend, tmp_path,
                                                                              monkeypatch):
    """Renders of two environments (one a file) and none, in a shuffled order by one Renderer,
    equal fresh renders byte for byte; the file's precomputation is made once."""
    write_hdr(tmp_path / "sky.hdr", sky(16, sun=2.0))
    size = (32, 16)
    scenes = [spheres(str(tmp_path / "sky.hdr"), [(1.0, 0.4)], size),
              spheres(Environment(sky(16, sun=0.0)), [(0.5, 0.7)], size),
              Scene(**{**spheres(None, [(0.0, 0.5)], size).__dict__, "lights": None})]
    fresh = [gl_factory.new_renderer(backend, *size).render(s).color for s in scenes]
    from renderer import environment
    made = []
    monkeypatch.setattr(environment, "prefilter", lambda env, made_by=environment.prefilter: made.append(env.key)
                        or made_by(env))
    shared = gl_factory.new_renderer(backend, *size)
    for k in [0, 1, 2, 0, 2, 1, 1, 0]:
        np.testing.assert_array_equal(shared.render(scenes[k]).color, fresh[k])
    assert len(made) == 2 == len(set(made))


@pytest.mark.parametrize("write, message", [
    (lambda p: p.write_bytes(b"P6 not a radiance file"), "is not a readable Radiance .hdr file: it does not start with"),
    (lambda p: p.write_bytes(open(p.with_name("good.hdr"), "rb").read()[:-100]), "is not a readable Radiance .hdr file"),
    (lambda p: write_hdr(p, np.ones((16, 16, 3))), "expected a 2:1 equirectangular RGB image (width = 2 x height, "
                                                   "3 channels), got 16 x 16 with 3 channels"),
])
def test_bad_environment_files_are_one_line_errors_naming_the_file(tmp_path, write, message):
    write_hdr(tmp_path / "good.hdr", sky(8, sun=0.0))
    path = tmp_path / "bad.hdr"
    write(path)
    scene = Scene.from_dict({"environment": str(path), "objects": [{"mesh": "sphere"}]})
    with pytest.raises(SceneError) as error:
        prepare_frame(scene, 16, 16)
    text = str(error.value)
    assert text.startswith("environment: ") and message in text and "bad.hdr" in text
    assert "\n" not in text and len(text) <= 300


@pytest.mark.parametrize("values, message", [(np.full((4, 8, 3), np.nan), "not finite"),
                                             (-np.ones((4, 8, 3)), "negative texels")])
def test_nan_and_negative_texels_are_refused(values, message):
    with pytest.raises(SceneError, match=f"^environment: environment: has .*{message}"):
        Environment(values)


def test_environment_keys_are_checked():
    with pytest.raises(SceneError, match=r"^environment_rotation: only with an environment \(the scene has none\)"):
        Scene.from_dict({"environment_rotation": 30})
    with pytest.raises(SceneError, match=r"^environment_intensity: must be >= 0, got -1"):
        Scene.from_dict({"environment_intensity": -1})
    with pytest.raises(SceneError, match=r"^environment: "):
        Scene.from_dict({"environment": "/nonexistent/studio.hdr"})


def test_prefiltering_keeps_a_uniform_environment_uniform():
    """Irradiance pi and every prefiltered layer 1 for radiance 1 (the quadrature's weights sum right)."""
    inputs = prefilter(Environment(np.ones((16, 32, 3))))
    assert np.allclose(inputs.irradiance, math.pi, rtol=1e-3) and np.allclose(inputs.specular, 1.0, rtol=1e-5)


@pytest.mark.parametrize("camera", [{"eye": [0, 0.5, 3], "target": [0, 0, 0], "fovy": 70},
                                    {"eye": [0, 0.5, 3], "target": [0, 0, 0], "fovy": 70, "reverse_z": True,
                                     "far": math.inf},
                                    {"projection": "ortho", "eye": [0, 0.5, 3], "target": [0, 0, 0], "left": -2,
                                     "right": 2, "bottom": -1.5, "top": 1.5}])
@pytest.mark.parametrize("samples", [1, 4])
def test_the_environment_as_the_background(gl_factory, default_backend, camera, samples):
    """background = "environment": every pixel the objects leave shows the environment along its
    eye ray (sRGB-encoded here, turned 30 degrees), GPU as the reference within 2 levels, with the
    normal and object ID outputs as on the background."""
    env = np.random.default_rng(1).random((16, 32, 3))
    scene = Scene(**{**Scene.from_dict({
        "camera": camera, "lights": [], "output_encoding": "srgb",
        "materials": {"m": {"model": "pbr", "base_color": [1, 1, 1], "metallic": 1.0, "roughness": 0.6}},
        "objects": [{"mesh": "sphere", "material": "m"}]}).__dict__,
        "environment": Environment(env), "environment_rotation": 30.0, "background": "environment"})
    prepared = prepare_frame(scene, 48, 36)
    outputs = ("color", "normal", "object_id")
    gpu = gl_factory.renderer(None, 48, 36, samples=samples).render_prepared(prepared, outputs)
    ref = reference.render_prepared(prepared, outputs)
    seen = (ref.object_id == 0) & ~ref.edge_mask
    shades = len(np.unique(ref.color[seen][:, 0]))
    assert seen.mean() > 0.3 and (shades == 1 if "projection" in camera else shades > 20)   # ortho: one ray direction
    assert np.abs(gpu.color.astype(int) - ref.color.astype(int))[seen].max() <= 2
    assert (gpu.object_id[seen] == 0).all() and (gpu.normal[seen] == 0).all()


def test_the_environment_background_needs_an_environment():
    with pytest.raises(SceneError, match=r"^background: 'environment' only with an environment"):
        Scene.from_dict({"background": "environment"})
    scene = Scene(environment=Environment(np.ones((4, 8, 3))), background="environment")
    assert scene.to_dict()["background"] == "environment"


def test_the_brdf_table_is_made_once_and_meets_its_closed_forms():
    """The process-wide BRDF table (docs/architecture.md, caches): made once; at roughness 0 the
    specular lobe is a mirror, so A + B (the lobe's albedo with F = 1) is 1 and B (Schlick's
    (1 - v.h)^5 at v.h = 1) is 0 at normal incidence; the diffuse Fresnel term G at n.v = 1 is
    the integral of (1 - cos(theta / 2))^5 2 cos(theta) sin(theta) over [0, pi / 2], by quadrature."""
    from renderer.environment import brdf_lut

    table = brdf_lut()
    assert brdf_lut() is table
    assert np.isfinite(table).all() and table.min() >= 0.0
    np.testing.assert_allclose(table[0, 1:, 0] + table[0, 1:, 1], 1.0, atol=5e-4)
    assert table[0, -1, 1] < 1e-9
    theta = np.linspace(0.0, math.pi / 2, 200_001)
    closed = np.trapezoid((1 - np.cos(theta / 2)) ** 5 * 2 * np.cos(theta) * np.sin(theta), theta)
    np.testing.assert_allclose(table[:, -1, 2], closed, rtol=1e-3)


@pytest.mark.parametrize("values, got", [(np.ones((4, 8, 4)), "got 8 x 4 with 4 channels"),
                                         (np.ones((4, 8)), "got an array of shape (4, 8)"),
                                         (np.ones((4, 4, 3)), "got 4 x 4 with 3 channels")])
def test_an_environment_of_the_wrong_shape_says_what_it_got(values, got):
    """A 2:1 image of 4 channels or none is named as such, not as the 2:1 size it has."""
    with pytest.raises(SceneError) as error:
        Environment(values)
    assert str(error.value).endswith(got)


# --- environment_samples: the specular term by GGX importance sampling ---------------------------
# The power of two docs/materials.md chose: 3/255 at the 99th percentile on the grid below (64 is not).
SAMPLES = 128


def with_furnace_materials(scene: Scene) -> Scene:
    """The scene with every material's base colour 1."""
    return Scene(**{**scene.__dict__, "materials": {
        k: Scene.from_dict({"materials": {k: {**v.to_dict(), "base_color": [1, 1, 1]}}}).materials[k]
        for k, v in scene.materials.items() if k != "default"}})


def test_a_white_furnace_is_exact_with_environment_samples(default_backend, gl_factory):
    """Base colour 1 in a uniform environment of radiance 1 with as few as 16 samples: the
    estimate is normalised by the BRDF table's albedo, so within 1 % of the reference's integral
    (and 1 level) as the split sum is."""
    materials = [(0.0, 0.3), (0.0, 1.0), (1.0, 0.2), (1.0, 0.6), (1.0, 1.0)]
    size = (70, 14)
    scene = with_furnace_materials(spheres(Environment(np.ones((16, 32, 3))), materials, size, environment_samples=16))
    for gpu, ref in per_sphere_errors(lambda w, h: gl_factory.renderer(None, w, h), scene, size):
        assert len(ref) > 30 and ref.min() > 40
        assert (np.abs(gpu - ref) <= 0.01 * ref + 1).all()


def test_environment_samples_meet_the_integral_on_metals_under_a_sun(renderer_for):
    """Metals of roughness 0.3 and 0.75 under sky(sun = 6), where the split sum is 16/255 off at
    the 99th percentile: within 3/255 there with SAMPLES samples (and visibly lit, not black)."""
    size = (64, 32)
    scene = spheres(Environment(sky(32, sun=6.0)), [(1.0, 0.3), (1.0, 0.75)], size, environment_samples=SAMPLES)
    for gpu, ref in per_sphere_errors(renderer_for, scene, size):
        error = np.abs(gpu - ref).max(axis=1)
        assert len(ref) > 200 and ref.mean() > 25 and gpu.mean() > 25
        assert np.percentile(error, 99) <= 3, np.percentile(error, 99)


def sphere_in_sky(sun: float, metallic: float, roughness: float, samples: int) -> Scene:
    """docs/make_images.py environment_table's scene: one sphere (64 segments, base colour (0.9, 0.6,
    0.3)) in sky(64, sun) alone, a perspective camera at +3 z."""
    scene = Scene.from_dict({"camera": {"eye": [0, 0, 3], "target": [0, 0, 0]}, "lights": [],
                             "materials": {"m": {"model": "pbr", "base_color": [0.9, 0.6, 0.3],
                                                 "metallic": metallic, "roughness": roughness}},
                             "objects": [{"mesh": "sphere", "segments": 64, "material": "m"}]})
    return Scene(**{**scene.__dict__, "environment": Environment(sky(64, sun=sun)), "environment_samples": samples})


@pytest.mark.slow
@pytest.mark.parametrize("sun", [0.0, 6.0])
def test_environment_samples_meet_the_target_on_the_grid(renderer_for, sun):
    """The issue's target with SAMPLES samples: within 3/255 at the 99th percentile off the
    reference's edge mask, metallic 0, 0.5, 1 by roughness 0.3, 0.5, 0.75, 1, 40x40, in the sky with
    and without a sun (docs/materials.md's tables)."""
    worst = {}
    for metallic in (0.0, 0.5, 1.0):
        for roughness in (0.3, 0.5, 0.75, 1.0):
            prepared = prepare_frame(sphere_in_sky(sun, metallic, roughness, SAMPLES), 40, 40)
            ref = reference.render_prepared(prepared)
            gpu = renderer_for(40, 40).render_prepared(prepared)
            keep = ~ref.edge_mask & (ref.color[..., 3] > 0)
            error = np.abs(gpu.color.astype(int) - ref.color.astype(int))[..., :3].max(-1)[keep]
            assert keep.sum() > 500 and ref.color[keep][:, :3].mean() > 10 and gpu.color[keep][:, :3].mean() > 10
            worst[metallic, roughness] = np.percentile(error, 99)
    assert max(worst.values()) <= 3, worst


def test_environment_samples_zero_is_the_split_sum_byte_for_byte(renderer_for):
    """environment_samples = 0 (given) renders the bytes of a scene without the key, with the
    environment behind too; N > 0 differs; the key round-trips through to_dict (absent at 0)."""
    size = (48, 24)
    base = spheres(Environment(sky(16, sun=2.0)), [(1.0, 0.4), (0.0, 0.6)], size, background="environment")
    zero, sampled = (Scene(**{**base.__dict__, "environment_samples": n}) for n in (0, 32))
    render = renderer_for(*size).render
    np.testing.assert_array_equal(render(zero).color, render(base).color)
    assert np.abs(render(sampled).color.astype(int) - render(base).color.astype(int)).max() > 0
    assert "environment_samples" not in zero.to_dict() and sampled.to_dict()["environment_samples"] == 32
    assert Scene.from_dict(sampled.to_dict()) == sampled and Scene.from_dict(zero.to_dict()) == zero


@pytest.mark.parametrize("value, message", [
    (True, "expected an integer, got true"), (16.0, "expected an integer, got 16.0"),
    (-1, "must be >= 0, got -1"), (1025, "1025 exceeds the limit of 1024 samples (ENVIRONMENT_SAMPLES_MAX)"),
    ("16", "expected an integer, got '16'"), (2 ** 70, "more than 2**70 exceeds the limit of 1024")])
def test_bad_environment_samples_are_one_line_errors(tmp_path, value, message):
    """Not an integer in 0..1024, from Python and from a scene's table: one line naming the field and the value."""
    write_hdr(tmp_path / "sky.hdr", sky(8, sun=0.0))
    for make in (lambda: Scene(environment=Environment(np.ones((4, 8, 3))), environment_samples=value),
                 lambda: Scene.from_dict({"environment": str(tmp_path / "sky.hdr"), "environment_samples": value})):
        with pytest.raises(SceneError) as error:
            make()
        text = str(error.value)
        assert text.startswith("environment_samples: ") and message in text
        assert "\n" not in text and len(text) <= 300


def test_environment_samples_need_an_environment(tmp_path):
    with pytest.raises(SceneError, match=r"^environment_samples: only with an environment \(the scene has none\), "
                                         r"got 64$"):
        Scene.from_dict({"environment_samples": 64})
    write_hdr(tmp_path / "sky.hdr", sky(8, sun=0.0))
    scene = Scene.from_dict({"environment": str(tmp_path / "sky.hdr"), "environment_samples": 64})
    assert scene.environment_samples == 64
    with pytest.raises(SceneError, match=r"^environment_samples: must be >= 0, got -3"):
        Scene.from_dict({"environment": str(tmp_path / "sky.hdr"), "environment_samples": -3})


def test_the_command_takes_environment_samples(tmp_path, capsys):
    """render --environment-samples N draws the scene with environment_samples = N; a scene
    without an environment, or N out of range, exits 2 with the scene's one-line error."""
    from PIL import Image

    import renderer
    from helpers import run_command

    write_hdr(tmp_path / "sky.hdr", sky(16, sun=2.0))
    (tmp_path / "s.toml").write_text('environment = "sky.hdr"\nlights = []\n[camera]\neye = [0, 0, 3]\n'
                                     'target = [0, 0, 0]\n[materials.m]\nmodel = "pbr"\nmetallic = 1.0\n'
                                     'roughness = 0.4\n[[objects]]\nmesh = "sphere"\nmaterial = "m"\n')
    code, _, _ = run_command(["render", str(tmp_path / "s.toml"), "-o", str(tmp_path / "a.png"), "--width", "32",
                              "--height", "32", "--environment-samples", "16"], capsys)
    assert code == 0
    scene = renderer.load_scene(tmp_path / "s.toml")
    expected = renderer.render(Scene(**{**scene.__dict__, "environment_samples": 16}), 32, 32).color
    split = renderer.render(scene, 32, 32).color
    got = np.asarray(Image.open(tmp_path / "a.png").convert("RGBA"))
    assert (got == expected).all() and (got != split).any()
    for argv, message in ((["render", "teapot", "--environment-samples", "16"],
                           "environment_samples: only with an environment"),
                          (["render", str(tmp_path / "s.toml"), "--environment-samples", "2000"],
                           "environment_samples: 2000 exceeds the limit of 1024")):
        code, _, err = run_command(argv + ["-o", str(tmp_path / "b.png"), "--width", "16", "--height", "16"], capsys)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("samples", [1, 4])
def test_environment_samples_are_cached_by_value_and_change_no_pixel(gl_factory, backend, monkeypatch, tmp_path,
                                                                     samples):
    """Scenes with environment_samples 0, 16 and 32 (one with the environment behind, one from a
    file), one of 16 in another environment and one without an environment, in a shuffled order
    with repeats on one Renderer with the caches as shipped and on one whose caches evict at every
    frame, equal fresh Renderers' frames byte for byte; 0, 16 and 32 are three different images."""
    import random

    from renderer import gl

    write_hdr(tmp_path / "sky.hdr", sky(16, sun=2.0))
    size = (32, 16)
    lit = Environment(sky(16, sun=2.0))
    base = spheres(lit, [(1.0, 0.4), (0.5, 0.7)], size)
    scenes = [Scene(**{**base.__dict__, "environment_samples": n}) for n in (0, 16, 32)]
    scenes += [Scene(**{**scenes[1].__dict__, "background": "environment", "output_encoding": "srgb"}),
               Scene(**{**scenes[2].__dict__, "environment": str(tmp_path / "sky.hdr")}),
               Scene(**{**scenes[1].__dict__, "environment": Environment(sky(16, sun=0.0))}),
               Scene(**{**spheres(None, [(0.0, 0.5)], size).__dict__, "lights": None})]
    fresh = []
    for scene in scenes:
        with gl_factory.new_renderer(backend, *size, samples) as renderer:
            fresh.append(renderer.render(scene).color)
    assert len({fresh[k].tobytes() for k in (0, 1, 2)}) == 3
    shipped = gl_factory.new_renderer(backend, *size, samples)
    for name in ("GPU_TEXTURE_CAPACITY", "PROGRAM_CAPACITY", "COMPILED_FRAME_CAPACITY"):
        monkeypatch.setattr(gl, name, 1)
    tiny = gl_factory.new_renderer(backend, *size, samples)
    order = [k for k in range(len(scenes)) for _ in range(2)]
    random.Random(31 + samples).shuffle(order)
    for k in order:
        for shared in (shipped, tiny):
            np.testing.assert_array_equal(shared.render(scenes[k]).color, fresh[k], err_msg=f"scene {k}")


def test_the_procedural_sky_is_its_formula_and_refuses_bad_arguments():
    """sky(height, sun): at each texel centre (theta, phi) the gradient 0.15 + 0.6 max(cos theta, 0)
    times (0.6, 0.75, 1), the ground's (0.25, 0.2, 0.15) below the horizon, and the sun's lobe
    sun exp((cos - 1) / 0.02) about (0.5, 0.6, 0.62), written out here on its own."""
    radiance = sky(16, sun=3.0)
    assert radiance.shape == (16, 32, 3)
    for row, column in ((0, 0), (3, 7), (7, 20), (8, 5), (15, 31)):
        theta, phi = (row + 0.5) / 16 * math.pi, (column + 0.5) / 32 * 2 * math.pi
        d = np.array([math.sin(theta) * math.sin(phi), math.cos(theta), -math.sin(theta) * math.cos(phi)])
        sun_at = np.array([0.5, 0.6, 0.62]) / math.sqrt(0.5 ** 2 + 0.6 ** 2 + 0.62 ** 2)
        expected = ((0.15 + 0.6 * max(d[1], 0.0)) * np.array([0.6, 0.75, 1.0])
                    + (d[1] < 0) * np.array([0.25, 0.2, 0.15]) + 3.0 * math.exp((d @ sun_at - 1.0) / 0.02))
        np.testing.assert_allclose(radiance[row, column], expected, rtol=1e-12)
    for arguments, message in (((0,), "height"), ((True,), "height"), ((8, -1.0), "sun"), ((8, math.nan), "sun")):
        with pytest.raises(SceneError, match=f"^sky: {message}: "):
            sky(*arguments)

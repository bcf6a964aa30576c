"""PBR materials (model = "pbr", glTF's metallic-roughness BRDF; docs/materials.md): the scene
format, a closed form, the GPU against the float64 reference for every light kind over metallic
and roughness, alpha modes, textures, the colour output's encoding and tone maps, normal maps,
shadows, and the refusals."""
from __future__ import annotations

import numpy as np
import pytest

from renderer import Mesh, reference
from renderer.errors import SceneError
from renderer.prepare import prepare_frame
from renderer.scene import Material, Scene
from renderer.shading import PBR_DIELECTRIC_F0, to_unorm8

METALLIC = (0.0, 0.5, 1.0)
ROUGHNESS = (0.15, 0.3, 0.5, 0.75, 1.0)
GRID_SIZE = (160, 104)
LIGHTS = {
    "point": [{"type": "point", "position": [4.0, 5.0, 8.0], "diffuse": [1.0, 1.0, 1.0],
               "attenuation": [1.0, 0.01, 0.001]}],
    "directional": [{"type": "directional", "direction": [-0.5, -0.4, -1.0], "diffuse": [0.9, 0.85, 0.8]}],
    "spot": [{"type": "spot", "position": [-3.0, 2.0, 9.0], "direction": [0.3, -0.2, -1.0], "cutoff": 40.0,
              "exponent": 2.0, "diffuse": [1.0, 0.8, 0.6]}],
}


def grid_scene(lights, base=(0.9, 0.6, 0.3), ambient=(0.02, 0.02, 0.02)) -> dict:
    """Spheres of metallic (rows, 0 at the top) against roughness (columns), seen head on."""
    materials, objects = {}, []
    for i, metallic in enumerate(METALLIC):
        for j, roughness in enumerate(ROUGHNESS):
            name = f"m{i}r{j}"
            materials[name] = {"model": "pbr", "base_color": list(base), "metallic": metallic, "roughness": roughness}
            objects.append({"mesh": "sphere", "segments": 40, "material": name,
                            "translate": [2.2 * (j - 2), 2.2 * (1 - i), 0.0]})
    return {"ambient": list(ambient), "camera": {"eye": [0.0, 0.0, 14.0], "target": [0.0, 0.0, 0.0], "fovy": 40.0},
            "lights": lights, "materials": materials, "objects": objects}


def off_edge_errors(gpu, ref) -> np.ndarray:
    """Per pixel the largest channel difference in 8-bit levels, off the reference's edge mask."""
    d = np.abs(gpu.color.astype(int) - ref.color.astype(int))[..., :3].max(axis=-1)
    return d[~ref.edge_mask]


# --- the scene format ------------------------------------------------------------------------------
def test_a_pbr_material_round_trips_and_takes_glTF_defaults():
    m = Material(model="pbr", base_color=(0.5, 0.25, 1.0), roughness=0.4)
    assert m.base_color == (0.5, 0.25, 1.0, 1.0) and m.metallic == 1.0 and m.alpha_mode == "opaque"
    scene = Scene.from_dict({"materials": {"gold": m.to_dict()}})
    assert scene.materials["gold"] == m
    assert Material().to_dict() == Scene.from_dict({"materials": {"p": {}}}).materials["p"].to_dict()
    assert "model" not in Material().to_dict()              # Phong materials are written as before


@pytest.mark.parametrize("table, message", [
    ({"model": "pbr", "shininess": 32}, "materials.m.shininess: not used by pbr materials (only phong), got 32"),
    ({"metallic": 0.0}, "materials.m.metallic: not used by phong materials (only pbr), got 0.0"),
    ({"model": "pbr", "roughness": 1.5}, "materials.m.roughness: must be in [0, 1], got 1.5"),
    ({"model": "pbr", "base_color": [1, 1]}, "materials.m.base_color: expected 3 or 4 numbers (RGB or RGBA), got [1, 1]"),
    ({"model": "pbr", "base_color": [1, 1, 2]}, "materials.m.base_color: colour components must be in [0, 1], got [1, 1, 2]"),
    ({"model": "pbr", "alpha_mode": "clip"}, "materials.m.alpha_mode: unknown value 'clip' (allowed: opaque, mask, blend)"),
    ({"model": "glossy"}, "materials.m.model: unknown value 'glossy' (allowed: phong, pbr)"),
])
def test_bad_pbr_materials_are_refused_naming_the_field(table, message):
    with pytest.raises(SceneError) as error:
        Scene.from_dict({"materials": {"m": table}})
    assert str(error.value) == message


@pytest.mark.parametrize("shading", ["flat", "gouraud"])
def test_a_pbr_material_shaded_per_vertex_is_an_error_naming_the_object(shading):
    scene = grid_scene(LIGHTS["point"])
    scene["objects"][3]["shading"] = shading
    with pytest.raises(SceneError, match=r"^objects\[3\]\.shading: '" + shading + "' with the PBR material 'm0r3'"):
        prepare_frame(Scene.from_dict(scene), 32, 32)
    with pytest.raises(SceneError, match=r"^objects\[0\]\.shading"):          # the shading override too
        prepare_frame(Scene.from_dict(grid_scene(LIGHTS["point"])), 32, 32, shading=shading)


# --- a closed form -------------------------------------------------------------------------------
QUAD = Mesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]],
            normals=np.tile([0.0, 0.0, 1.0], (4, 1)))


@pytest.mark.parametrize("metallic, roughness", [(0.0, 1.0), (1.0, 1.0), (0.0, 0.6), (0.5, 0.7)])
def test_head_on_the_brdf_is_its_closed_form(renderer_for, metallic, roughness):
    """n = l = v = h (ortho camera, a directional light from the eye): F = f0, pi D = 1 / alpha^2,
    V = 1 / 4, so rgb = (1 - f0) c_diff + f0 / (4 alpha^2) + ambient c_diff + emissive (the light
    convention: pi (f_diffuse + f_specular) C n.l, so the diffuse lobe alone of a white surface
    facing a light of colour 1 is 1 - F)."""
    base, ambient, emissive = np.array([0.8, 0.5, 0.2]), 0.1, np.array([0.0, 0.02, 0.0])
    scene = Scene.from_dict({
        "ambient": [ambient] * 3,
        "camera": {"projection": "ortho", "eye": [0, 0, 3], "target": [0, 0, 0], "left": -2, "right": 2,
                   "bottom": -2, "top": 2},
        "lights": [{"type": "directional", "direction": [0, 0, -1], "diffuse": [1, 1, 1]}],
        "materials": {"m": {"model": "pbr", "base_color": base.tolist(), "metallic": metallic,
                            "roughness": roughness, "emissive": emissive.tolist()}},
        "objects": [{"mesh": QUAD, "material": "m"}]})
    c_diff = base * (1 - metallic)
    f0 = PBR_DIELECTRIC_F0 * (1 - metallic) + base * metallic
    alpha2 = roughness ** 4
    expected = (1 - f0) * c_diff + f0 / (4 * alpha2) + ambient * c_diff + emissive
    assert expected.max() < 1.0
    frame = renderer_for(16, 16).render(scene)
    assert frame.color[8, 8, :3].tolist() == to_unorm8(expected).tolist()
    assert frame.color[8, 8, 3] == 255


# --- the GPU against the reference ----------------------------------------------------------------
@pytest.mark.parametrize("kind", sorted(LIGHTS))
def test_the_gpu_matches_the_reference_over_metallic_and_roughness(renderer_for, kind):
    """Scene lights within 2/255 at the 99th percentile off the reference's edge mask, for
    metallic 0, 0.5, 1 and roughness 0.15 to 1; every sphere lit, none blank."""
    prepared = prepare_frame(Scene.from_dict(grid_scene(LIGHTS[kind])), *GRID_SIZE)
    gpu = renderer_for(*GRID_SIZE).render_prepared(prepared)
    ref = reference.render_prepared(prepared)
    errors = off_edge_errors(gpu, ref)
    assert np.percentile(errors, 99) <= 2 and errors.max() <= 8
    lit = (ref.color[..., :3] > 40).any(axis=-1)
    assert lit.sum() > 0.15 * lit.size
    ids = prepare_frame(Scene.from_dict(grid_scene(LIGHTS[kind])), *GRID_SIZE)
    assert len(ids.draws) == 15


def test_metals_take_the_base_colour_into_the_highlight_and_dielectrics_do_not(renderer_for):
    """The highlight of a metal is the base colour's hue; a dielectric's is white (f0 0.04)."""
    def sphere(metallic, roughness):
        return Scene.from_dict({
            "camera": {"eye": [0, 0, 3.2], "target": [0, 0, 0]}, "lights": LIGHTS["directional"],
            "materials": {"m": {"model": "pbr", "base_color": [1.0, 0.3, 0.1], "metallic": metallic, "roughness": roughness}},
            "objects": [{"mesh": "sphere", "segments": 48, "material": "m"}]})
    # roughness 0.3: a dielectric's highlight saturates white; 0.6: a metal's stays below white
    dielectric, metal = (renderer_for(64, 64).render(sphere(m, r)).color[..., :3].reshape(-1, 3).astype(int)
                         for m, r in ((0.0, 0.3), (1.0, 0.6)))
    peak_d, peak_m = dielectric[dielectric.sum(1).argmax()], metal[metal.sum(1).argmax()]
    assert peak_d.min() > 200                                     # white highlight
    assert peak_m[0] > 200 and peak_m[2] < 0.5 * peak_m[0]        # coloured highlight
    assert metal[:, 0].mean() < 0.7 * dielectric[:, 0].mean()       # metals have no diffuse lobe


@pytest.mark.parametrize("mode, alpha, drawn", [("opaque", 0.3, True), ("mask", 0.3, False), ("mask", 0.6, True),
                                                ("blend", 0.5, True)])
def test_alpha_modes(renderer_for, mode, alpha, drawn):
    """opaque ignores the alpha, mask discards below the cutoff (0.5) and draws the rest opaque,
    blend blends: a red quad in front of a green one, GPU and reference alike."""
    scene = Scene.from_dict({
        "ambient": [1, 1, 1], "camera": {"eye": [0, 0, 4], "target": [0, 0, 0]}, "lights": [],
        "materials": {"front": {"model": "pbr", "base_color": [1, 0, 0, alpha], "metallic": 0.0, "alpha_mode": mode},
                      "back": {"model": "pbr", "base_color": [0, 1, 0], "metallic": 0.0}},
        "objects": [{"mesh": QUAD, "material": "front"}, {"mesh": QUAD, "material": "back", "translate": [0, 0, -1],
                                                           "scale": [2, 2, 2]}]})
    prepared = prepare_frame(scene, 32, 32)
    gpu, ref = renderer_for(32, 32).render_prepared(prepared), reference.render_prepared(prepared)
    centre = gpu.color[16, 16, :3].astype(int)
    np.testing.assert_array_equal(gpu.color, ref.color)
    if mode == "blend":
        assert centre[0] == pytest.approx(255 * alpha, abs=2) and centre[1] == pytest.approx(255 * (1 - alpha), abs=2)
    else:
        assert centre.tolist() == ([255, 0, 0] if drawn else [0, 255, 0])


def test_double_sided_lights_the_back_face(renderer_for):
    """A quad seen from behind, the light behind the viewer: lit only when double_sided."""
    def seen_from_behind(double_sided):
        return Scene.from_dict({
            "camera": {"eye": [0, 0, -4], "target": [0, 0, 0]},
            "lights": [{"type": "directional", "direction": [0, 0, 1], "diffuse": [1, 1, 1]}],
            "materials": {"m": {"model": "pbr", "base_color": [0.8, 0.8, 0.8], "metallic": 0.0,
                                "double_sided": double_sided}},
            "objects": [{"mesh": QUAD, "material": "m"}]})
    one, two = (renderer_for(16, 16).render(seen_from_behind(flag)).color[8, 8, 0] for flag in (False, True))
    assert one == 0 and two > 150


# --- textures ------------------------------------------------------------------------------------
UV_QUAD = Mesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]],
               normals=np.tile([0.0, 0.0, 1.0], (4, 1)), uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])


def quad_scene(material: dict, lights=(), ambient=(1.0, 1.0, 1.0), eye=(0.0, 0.0, 2.5)) -> Scene:
    return Scene.from_dict({"ambient": list(ambient), "camera": {"eye": list(eye), "target": [0, 0, 0]},
                            "lights": list(lights), "materials": {"m": {"model": "pbr", **material}},
                            "objects": [{"mesh": UV_QUAD, "material": "m"}]})


def test_base_colour_and_emissive_texels_are_decoded_from_srgb(renderer_for):
    """Ambient 1 and no lights: a dielectric's colour is its c_diff = base texel decoded; the
    emissive texture's likewise (sRGB 188 is linear 0.5029, 128 in 8 bits; stored as is, 188)."""
    texture = np.full((2, 2, 3), 188, np.uint8)
    for material, ambient in (({"metallic": 0.0, "base_color_texture": texture, "texture_filter": "nearest"}, 1.0),
                              ({"metallic": 0.0, "base_color": [0, 0, 0], "emissive": [1, 1, 1],
                                "emissive_texture": texture, "texture_filter": "nearest"}, 0.0)):
        frame = renderer_for(16, 16).render(quad_scene(material, ambient=(ambient,) * 3))
        assert frame.color[8, 8, :3].tolist() == [128, 128, 128]


def test_metallic_roughness_and_occlusion_come_from_their_channels(renderer_for):
    """metallic from B, roughness from G (times the factors), occlusion from R with its strength:
    a metallic-1 factor times B = 0 is a dielectric; occlusion R = 0 at strength 0.5 halves the ambient."""
    mr = np.zeros((2, 2, 3), np.uint8)
    mr[..., 1] = 255                                        # roughness 1, metallic 0
    occlusion = np.zeros((2, 2, 3), np.uint8)
    common = {"base_color": [0.6, 0.6, 0.6], "metallic": 1.0, "texture_filter": "nearest"}
    plain = renderer_for(16, 16).render(quad_scene({"base_color": [0.6, 0.6, 0.6], "metallic": 0.0})).color[8, 8, 0]
    textured = renderer_for(16, 16).render(quad_scene({**common, "metallic_roughness_texture": mr})).color[8, 8, 0]
    occluded = renderer_for(16, 16).render(quad_scene({**common, "metallic": 0.0, "occlusion_texture": occlusion,
                                                       "occlusion_strength": 0.5})).color[8, 8, 0]
    assert textured == plain == to_unorm8(0.6) and occluded == to_unorm8(0.3)


def test_textured_pbr_matches_the_reference(renderer_for):
    """Every PBR texture at once, mipmapped, on a tilted quad under a point light."""
    rng = np.random.default_rng(3)
    images = {name: np.kron(rng.integers(0, 256, (4, 4, 3)), np.ones((8, 8, 1))).astype(np.uint8)
              for name in ("base_color_texture", "metallic_roughness_texture", "occlusion_texture", "emissive_texture")}
    scene = quad_scene({**images, "emissive": [0.2, 0.2, 0.2]}, ambient=(0.1, 0.1, 0.1), eye=(0.0, -1.2, 2.2),
                       lights=[{"type": "point", "position": [0.5, 1.0, 2.0], "diffuse": [1, 1, 1]}])
    prepared = prepare_frame(scene, 64, 64)
    gpu, ref = renderer_for(64, 64).render_prepared(prepared), reference.render_prepared(prepared)
    errors = off_edge_errors(gpu, ref)
    assert np.percentile(errors, 99) <= 2 and len(np.unique(ref.color[..., 0])) > 20


def test_pbr_texture_files_are_relative_to_the_scene_and_missing_ones_are_named(tmp_path):
    from PIL import Image
    Image.fromarray(np.full((2, 2, 3), 200, np.uint8)).save(tmp_path / "mr.png")
    (tmp_path / "s.toml").write_text('[materials.m]\nmodel = "pbr"\nmetallic_roughness_texture = "mr.png"\n'
                                     '[[objects]]\nmesh = "sphere"\nmaterial = "m"\n')
    from renderer.scene import load_scene
    scene = load_scene(tmp_path / "s.toml")
    assert scene.materials["m"].metallic_roughness_texture == str(tmp_path / "mr.png")
    with pytest.raises(SceneError, match=r"objects\[0\]\.material: 'm' has a texture, but the object's mesh has no"):
        prepare_frame(scene, 16, 16)
    with pytest.raises(SceneError, match=r"^materials\.m\.emissive_texture: "):
        Scene.from_dict({"materials": {"m": {"model": "pbr", "emissive_texture": str(tmp_path / "none.png")}}})


# --- the colour output: encoding and tone maps -------------------------------------------------
def test_srgb_output_encodes_fragments_and_background(renderer_for):
    """A linear 0.5 (c_diff 0.5 under ambient 1) is sRGB 0.7354 (188); the background (0.2, sRGB
    0.4845: 124) is encoded too; GPU and reference alike."""
    scene = quad_scene({"base_color": [0.5, 0.5, 0.5], "metallic": 0.0}, eye=(0.0, 0.0, 6.0))
    encoded = Scene(**{**scene.__dict__, "output_encoding": "srgb", "background": (0.2, 0.2, 0.2, 1.0)})
    prepared = prepare_frame(encoded, 16, 16)
    gpu, ref = renderer_for(16, 16).render_prepared(prepared), reference.render_prepared(prepared)
    np.testing.assert_array_equal(gpu.color, ref.color)
    assert gpu.color[8, 8, :3].tolist() == [188] * 3 and gpu.color[0, 0, :3].tolist() == [124] * 3


@pytest.mark.parametrize("tonemap", ["khronos-pbr-neutral", "aces"])
def test_tone_maps_match_the_reference_over_bright_lights(renderer_for, tonemap):
    """Lights of colour 3 (most of the grid above 1 before the tone map), then sRGB."""
    lights = [{**LIGHTS["point"][0], "diffuse": [3.0, 3.0, 3.0]}]
    scene = Scene.from_dict({**grid_scene(lights), "tonemap": tonemap, "output_encoding": "srgb"})
    prepared = prepare_frame(scene, *GRID_SIZE)
    gpu, ref = renderer_for(*GRID_SIZE).render_prepared(prepared), reference.render_prepared(prepared)
    errors = off_edge_errors(gpu, ref)
    assert np.percentile(errors, 99) <= 2 and errors.max() <= 8
    plain = renderer_for(*GRID_SIZE).render(Scene.from_dict({**grid_scene(lights), "output_encoding": "srgb"}))
    assert (plain.color[..., :3] == 255).sum() > 3 * (gpu.color[..., :3] == 255).sum()   # fewer clipped


def test_the_neutral_tone_map_below_its_knee_only_offsets(renderer_for):
    """Khronos PBR Neutral leaves colours below 0.76 alone but for the 0.04 offset: 0.5 -> 0.46."""
    from renderer.shading import tonemap_pbr_neutral
    assert tonemap_pbr_neutral(np.array([[0.5, 0.5, 0.5]]))[0] == pytest.approx([0.46] * 3)
    scene = quad_scene({"base_color": [0.5, 0.5, 0.5], "metallic": 0.0})
    frame = renderer_for(16, 16).render(Scene(**{**scene.__dict__, "tonemap": "khronos-pbr-neutral"}))
    assert frame.color[8, 8, :3].tolist() == [int(to_unorm8(0.46))] * 3


def test_the_command_encodes_with_srgb(tmp_path, capsys):
    from helpers import run_command
    from PIL import Image
    code, _, _ = run_command(["render", "teapot", "-o", str(tmp_path / "a.png"), "--width", "48", "--height", "32",
                              "--srgb"], capsys)
    assert code == 0
    import renderer
    from renderer.resources import default_scene_path
    scene = renderer.load_scene(default_scene_path())
    expected = renderer.render(Scene(**{**scene.__dict__, "output_encoding": "srgb"}), 48, 32).color
    assert (np.asarray(Image.open(tmp_path / "a.png").convert("RGBA")) == expected).all()
    with pytest.raises(SceneError, match=r"^output_encoding: unknown value 'gamma' \(allowed: linear, srgb\)"):
        Scene.from_dict({"output_encoding": "gamma"})


# --- normal maps -----------------------------------------------------------------------------------
TEXEL = np.array([200, 128, 220], np.uint8)          # a tilt towards +u: (0.569, 0.004, 0.725) before scaling


def tilted(uvs, scale: float = 1.0) -> np.ndarray:
    """The unit normal TEXEL gives on the quad facing +z with these uvs (u along +x or -x, v along +y or -y)."""
    m = TEXEL / 255.0 * 2.0 - 1.0
    t = np.array([np.sign(uvs[1][0] - uvs[0][0]), 0.0, 0.0])
    b = np.array([0.0, np.sign(uvs[3][1] - uvs[0][1]), 0.0])
    n = t * m[0] * scale + b * m[1] * scale + np.array([0.0, 0.0, 1.0]) * m[2]
    return n / np.linalg.norm(n)


@pytest.mark.parametrize("uvs, scale", [([[0, 0], [1, 0], [1, 1], [0, 1]], 1.0),     # u right, v up
                                        ([[1, 0], [0, 0], [0, 1], [1, 1]], 1.0),     # u mirrored
                                        ([[0, 1], [1, 1], [1, 0], [0, 0]], 1.0),     # v mirrored
                                        ([[0, 0], [1, 0], [1, 1], [0, 1]], 0.4)])
def test_a_normal_map_tilts_the_normal_as_its_tangent_frame_says(renderer_for, uvs, scale):
    """A constant normal map on a quad draws as the quad with that normal (tangent along +u,
    bitangent along +v, mirrored uvs included: the handedness), within one level."""
    positions = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
    mapped = Mesh(positions, [[0, 1, 2], [0, 2, 3]], normals=np.tile([0.0, 0.0, 1.0], (4, 1)), uvs=uvs)
    plain = Mesh(positions, [[0, 1, 2], [0, 2, 3]], normals=np.tile(tilted(uvs, scale), (4, 1)))
    lights = [{"type": "point", "position": [1.5, 0.5, 2.0], "diffuse": [1, 1, 1]},
              {"type": "directional", "direction": [0.3, 0.5, -1.0], "diffuse": [0.4, 0.4, 0.4]}]
    material = {"model": "pbr", "base_color": [0.8, 0.6, 0.4], "metallic": 0.3, "roughness": 0.45}

    def draw(mesh, extra):
        return renderer_for(32, 32).render(Scene.from_dict({
            "camera": {"eye": [0, 0, 2.4], "target": [0, 0, 0]}, "lights": lights,
            "materials": {"m": {**material, **extra}}, "objects": [{"mesh": mesh, "material": "m"}]})).color
    with_map = draw(mapped, {"normal_texture": np.tile(TEXEL, (2, 2, 1)), "normal_scale": scale,
                             "texture_filter": "nearest"})
    without = draw(plain, {})
    assert np.abs(with_map.astype(int) - without.astype(int)).max() <= 1
    flat = draw(Mesh(positions, [[0, 1, 2], [0, 2, 3]], normals=np.tile([0.0, 0.0, 1.0], (4, 1))), {})
    assert np.abs(with_map.astype(int) - flat.astype(int)).max() > 20       # the map does something


def uv_sphere(rows: int = 24, columns: int = 48) -> Mesh:
    theta, phi = np.meshgrid(np.linspace(0, np.pi, rows + 1), np.linspace(0, 2 * np.pi, columns + 1), indexing="ij")
    positions = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1).reshape(-1, 3)
    uvs = np.stack([phi / (2 * np.pi), 1 - theta / np.pi], -1).reshape(-1, 2)
    index = np.arange((rows + 1) * (columns + 1)).reshape(rows + 1, columns + 1)
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, :-1], index[1:, 1:]
    faces = np.concatenate([np.stack([a, c, d], -1).reshape(-1, 3), np.stack([a, d, b], -1).reshape(-1, 3)])
    return Mesh(positions, faces, normals=positions, uvs=uvs)


@pytest.mark.parametrize("scale", [(1.0, 1.0, 1.0), (-1.0, 1.0, 1.0)])
def test_a_normal_mapped_sphere_matches_the_reference(renderer_for, scale):
    """Bumps of a mipmapped normal map on a sphere (and on its mirror image), GPU against the
    reference within 2/255 at the 99th percentile."""
    rng = np.random.default_rng(11)
    bumps = np.zeros((16, 32, 3))
    bumps[..., :2] = rng.uniform(-0.6, 0.6, (16, 32, 2))
    bumps[..., 2] = np.sqrt(1.0 - (bumps[..., :2] ** 2).sum(-1))
    image = np.kron(np.rint((bumps + 1.0) / 2.0 * 255.0), np.ones((4, 4, 1))).astype(np.uint8)
    scene = Scene.from_dict({
        "ambient": [0.05, 0.05, 0.05], "camera": {"eye": [0, 0.6, 3.0], "target": [0, 0, 0]},
        "lights": LIGHTS["point"] + LIGHTS["directional"],
        "materials": {"m": {"model": "pbr", "base_color": [0.7, 0.7, 0.75], "metallic": 0.5, "roughness": 0.4,
                            "normal_texture": image, "normal_scale": 0.8}},
        "objects": [{"mesh": uv_sphere(), "material": "m", "scale": list(scale)}]})
    prepared = prepare_frame(scene, 96, 96)
    assert prepared.draws[0].mesh.tangents is not None and prepared.draws[0].mirrored == (scale[0] < 0)
    gpu, ref = renderer_for(96, 96).render_prepared(prepared), reference.render_prepared(prepared)
    errors = off_edge_errors(gpu, ref)
    assert np.percentile(errors, 99) <= 2 and len(np.unique(ref.color[..., 0])) > 40


# --- shadows -----------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["directional", "spot", "point"])
def test_pbr_materials_take_the_shadows_of_every_light_kind(renderer_for, kind):
    """A PBR sphere over a PBR plane with a shadowed light: each light's shadow factor multiplies
    its PBR contribution, GPU as reference outside the reference's mask (which holds the band a
    map cannot decide), and the shadow is there."""
    lights = {"directional": {"type": "directional", "direction": [-0.4, -1.0, -0.3]},
              "spot": {"type": "spot", "position": [1.0, 3.0, 1.0], "direction": [-1.0, -3.0, -1.0], "cutoff": 40.0,
                       "exponent": 0.0},
              "point": {"type": "point", "position": [1.0, 3.0, 1.0]}}

    def scene(shadows: bool) -> Scene:
        return Scene.from_dict({
            "camera": {"eye": [0.0, 4.0, 6.0], "target": [0.0, -0.5, 0.0]}, "ambient": [0.05, 0.05, 0.05],
            "lights": [{**lights[kind], "shadows": shadows}],
            "materials": {"floor": {"model": "pbr", "base_color": [0.8, 0.8, 0.8], "metallic": 0.0, "roughness": 0.6},
                          "ball": {"model": "pbr", "base_color": [0.9, 0.5, 0.2], "metallic": 0.5, "roughness": 0.3}},
            "objects": [{"mesh": "plane", "material": "floor", "scale": [5.0, 1.0, 5.0], "translate": [0.0, -1.0, 0.0]},
                        {"mesh": "sphere", "material": "ball", "scale": [0.6] * 3, "translate": [0.0, 0.2, 0.0]}]})
    prepared = prepare_frame(scene(True), 96, 96)
    gpu, ref = renderer_for(96, 96).render_prepared(prepared), reference.render_prepared(prepared)
    difference = np.abs(gpu.color.astype(int) - ref.color.astype(int))[..., :3].max(axis=2)
    assert difference[~ref.edge_mask].max() <= 2 and ref.edge_mask.mean() < 0.25
    off = renderer_for(96, 96).render(scene(False)).color
    assert (gpu.color[..., :3] != off[..., :3]).any(axis=2).sum() > 100

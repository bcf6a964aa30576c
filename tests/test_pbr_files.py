"""glTF files draw their metallic-roughness materials as PBR ones (the Blinn-Phong mapping on
request, materials = "phong"), with their textures, alpha modes, double-sidedness and
KHR_materials_unlit; the glTFs are written here (GltfBuilder)."""
from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from helpers import GltfBuilder
from renderer import reference
from renderer.errors import SceneError
from renderer.prepare import prepare_frame
from renderer.scene import Scene
from renderer.shading import srgb_to_linear, to_unorm8

SIZE = (48, 48)
QUAD = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
UVS = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)       # glTF's v runs down the image


def png(array) -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.asarray(array, np.uint8)).save(out, format="PNG")
    return out.getvalue()


def quad_file(tmp_path, name="quad.glb", textures=None, **material) -> str:
    """A glb of one quad facing +z with one material; textures: {glTF slot: image array}."""
    gltf = GltfBuilder()
    pbr = dict(material.pop("pbr", {}))
    for slot, image in (textures or {}).items():
        index = gltf.texture({"bufferView": gltf.view(png(image)), "mimeType": "image/png"})
        if slot in ("baseColorTexture", "metallicRoughnessTexture"):
            pbr[slot] = {"index": index}
        else:
            material[slot] = {"index": index}
    gltf.node(gltf.mesh(QUAD, [0, 1, 2, 0, 2, 3], normals=np.tile([0, 0, 1], (4, 1)).astype(np.float32), uvs=UVS,
                        material=gltf.material(pbrMetallicRoughness=pbr, **material)))
    return str(gltf.write(tmp_path / name))


def view(path, ambient=1.0, lights=(), **obj) -> Scene:
    return Scene.from_dict({"ambient": [ambient] * 3, "camera": {"eye": [0, 0, 3], "target": [0, 0, 0]},
                            "lights": list(lights), "objects": [{"mesh": path, **obj}]})


def test_gltf_materials_are_pbr_by_default_and_phong_on_request(tmp_path):
    path = quad_file(tmp_path, pbr={"baseColorFactor": [0.2, 0.9, 0.3, 1.0], "metallicFactor": 0.25,
                                    "roughnessFactor": 0.5}, emissiveFactor=[0.1, 0, 0], doubleSided=True)
    material = prepare_frame(view(path), *SIZE).draws[0].material
    assert material.model == "pbr" and material.base_color == pytest.approx((0.2, 0.9, 0.3, 1.0))
    assert (material.metallic, material.roughness, material.double_sided) == (0.25, 0.5, True)
    assert material.emissive.tolist() == pytest.approx([0.1, 0, 0])
    phong = prepare_frame(view(path, materials="phong"), *SIZE).draws[0].material
    assert phong.model == "phong" and phong.specular.tolist() == pytest.approx([0.04 * 0.75 + 0.25 * c for c in
                                                                                (0.2, 0.9, 0.3)])
    assert Scene.from_dict(view(path, materials="phong").to_dict()).objects[0].materials == "phong"
    with pytest.raises(SceneError, match=r"^objects\[0\]\.materials: only for mesh files and meshes from Python"):
        Scene.from_dict({"objects": [{"mesh": "sphere", "materials": "phong"}]})


def test_gltf_base_colour_texture_is_srgb_and_the_factors_multiply(renderer_for, tmp_path):
    """Ambient 1, no lights, metallic 0: the colour is base factor times the decoded texel."""
    texel = np.array([188, 100, 30], np.uint8)
    path = quad_file(tmp_path, textures={"baseColorTexture": np.tile(texel, (2, 2, 1))},
                     pbr={"baseColorFactor": [1.0, 0.5, 1.0, 1.0], "metallicFactor": 0.0})
    frame = renderer_for(*SIZE).render(view(path))
    expected = to_unorm8(srgb_to_linear(texel / 255.0) * [1.0, 0.5, 1.0])
    assert frame.color[24, 24, :3].tolist() == expected.tolist()


def test_khr_materials_unlit_gives_the_base_colour_exactly(renderer_for, tmp_path):
    path = quad_file(tmp_path, pbr={"baseColorFactor": [0.25, 0.5, 0.75, 1.0]},
                     extensions={"KHR_materials_unlit": {}})
    lights = [{"type": "point", "position": [0, 0, 2], "diffuse": [1, 1, 1]}]
    for ambient, light in ((0.0, lights), (1.0, [])):
        frame = renderer_for(*SIZE).render(view(path, ambient=ambient, lights=light))
        assert frame.color[24, 24, :3].tolist() == to_unorm8([0.25, 0.5, 0.75]).tolist()


@pytest.mark.parametrize("mode, cutoff, seen", [("MASK", 0.5, False), ("MASK", 0.2, True), ("BLEND", None, "mixed"),
                                                ("OPAQUE", None, True)])
def test_gltf_alpha_modes(renderer_for, tmp_path, mode, cutoff, seen):
    """A red quad of alpha 0.4 over the background: gone (mask, cutoff 0.5), opaque (mask 0.2 or
    opaque), or blended; the GPU as the reference."""
    fields = {"alphaMode": mode, **({"alphaCutoff": cutoff} if cutoff is not None else {})}
    path = quad_file(tmp_path, pbr={"baseColorFactor": [1, 0, 0, 0.4], "metallicFactor": 0.0}, **fields)
    prepared = prepare_frame(view(path), *SIZE)
    gpu, ref = renderer_for(*SIZE).render_prepared(prepared), reference.render_prepared(prepared)
    np.testing.assert_array_equal(gpu.color, ref.color)
    red = int(gpu.color[24, 24, 0])
    assert red == {False: 0, True: 255, "mixed": int(to_unorm8(0.4))}[seen] or (seen == "mixed" and abs(red - 102) <= 1)


def test_a_gltf_with_every_texture_matches_the_reference(renderer_for, tmp_path):
    rng = np.random.default_rng(7)
    textures = {slot: np.kron(rng.integers(0, 256, (4, 4, 3)), np.ones((4, 4, 1))).astype(np.uint8)
                for slot in ("baseColorTexture", "metallicRoughnessTexture", "occlusionTexture", "emissiveTexture",
                             "normalTexture")}
    path = quad_file(tmp_path, textures=textures, emissiveFactor=[0.3, 0.3, 0.3])
    material = prepare_frame(view(path), *SIZE).draws[0].material
    assert all(t is not None for t in material.pbr_textures())
    scene = view(path, ambient=0.2, lights=[{"type": "point", "position": [0.5, 0.8, 2.0], "diffuse": [1, 1, 1]}],
                 rotate=[-35, 1, 0, 0])
    prepared = prepare_frame(scene, 64, 64)
    gpu, ref = renderer_for(64, 64).render_prepared(prepared), reference.render_prepared(prepared)
    d = np.abs(gpu.color.astype(int) - ref.color.astype(int))[..., :3].max(-1)[~ref.edge_mask]
    assert np.percentile(d, 99) <= 2 and len(np.unique(ref.color[..., 1])) > 20


def test_the_command_renders_a_glb_with_the_default_rig(tmp_path):
    """`renderer render model.glb`: framed and lit by the default rig, the PBR material visible."""
    import renderer
    path = quad_file(tmp_path, pbr={"baseColorFactor": [0.8, 0.5, 0.2, 1.0], "metallicFactor": 0.0,
                                    "roughnessFactor": 0.5})
    frame = renderer.render(path, 64, 48, outputs=("color", "object_id"))
    covered = frame.object_id > 0
    rgb = frame.color[covered][:, :3].astype(int)
    assert covered.mean() > 0.1 and rgb[:, 0].mean() > 2 * rgb[:, 2].mean() and rgb[:, 0].mean() > 60


def lit_quad_file(tmp_path, lights, light_nodes) -> str:
    """The quad (a rough dielectric) with KHR_lights_punctual lights at nodes given as (light, fields)."""
    gltf = GltfBuilder()
    gltf.node(gltf.mesh(QUAD, [0, 1, 2, 0, 2, 3], normals=np.tile([0, 0, 1], (4, 1)).astype(np.float32),
                        material=gltf.material(pbrMetallicRoughness={"baseColorFactor": [0.8, 0.8, 0.8, 1],
                                                                     "metallicFactor": 0.0, "roughnessFactor": 0.6})))
    for light, fields in light_nodes:
        gltf.node(extensions={"KHR_lights_punctual": {"light": light}}, **fields)
    gltf.doc["extensions"] = {"KHR_lights_punctual": {"lights": lights}}
    gltf.doc["extensionsUsed"] = ["KHR_lights_punctual"]
    return str(gltf.write(tmp_path / "lit.glb"))


def test_khr_lights_punctual_become_the_scene_lights_when_it_has_none(renderer_for, tmp_path):
    """A point light 1.5 above the quad (intensity 6, a red colour) and a directional light down
    -z (the node rotated): the same frame as the scene lights they map to, C = I c / pi, 1 / d^2;
    a scene with lights of its own ignores them."""
    import math
    s = math.sqrt(0.5)
    lights = [{"type": "point", "color": [1.0, 0.5, 0.5], "intensity": 6.0},
              {"type": "directional", "intensity": 2.0}]
    path = lit_quad_file(tmp_path, lights, [(0, {"translation": [0.3, 0.2, 1.5]}),
                                            (1, {"rotation": [s, 0.0, 0.0, s]})])
    base = {"camera": {"eye": [0, 0, 3], "target": [0, 0, 0]}, "objects": [{"mesh": path}]}
    prepared = prepare_frame(Scene.from_dict(base), *SIZE)
    assert len(prepared.lights) == 2
    # 90 degrees about +x takes the node's -z to +y: the directional light travels up, behind the quad
    expected = Scene.from_dict({**base, "lights": [
        {"type": "point", "position": [0.3, 0.2, 1.5], "diffuse": [6 / math.pi, 3 / math.pi, 3 / math.pi],
         "specular": [0, 0, 0], "attenuation": [1e-20, 0, 1]},
        {"type": "directional", "direction": [0, 1, 0], "diffuse": [2 / math.pi] * 3, "specular": [0, 0, 0]}]})
    gpu = renderer_for(*SIZE).render(Scene.from_dict(base))
    np.testing.assert_array_equal(gpu.color, renderer_for(*SIZE).render(expected).color)
    assert gpu.color[24, 24, 0] > gpu.color[24, 24, 1] > 20                   # the red point light
    from renderer.errors import RendererWarning
    with pytest.warns(RendererWarning, match="nothing lights"):
        own = renderer_for(*SIZE).render(Scene.from_dict({**base, "lights": []}))
    assert own.color[24, 24, :3].max() == 0


def test_a_punctual_light_the_file_cannot_give_is_a_warning(tmp_path):
    path = lit_quad_file(tmp_path, [{"type": "area"}], [(0, {}), (5, {})])
    prepared = prepare_frame(Scene.from_dict({"objects": [{"mesh": path}]}), *SIZE)
    assert len(prepared.warnings) == 2 and "type 'area' is not point, directional or spot" in prepared.warnings[0]
    assert "light 5 is not one of its 1 lights" in prepared.warnings[1]
    assert len(prepared.lights) == 2                                          # the default rig


def test_a_completed_glTF_scene_keeps_its_lights_to_be_found_when_prepared(tmp_path):
    """complete_scene (orbits, camera overrides) fills in the camera; the lights of a scene with
    a glTF object stay unset, so each view is lit by the file's KHR_lights_punctual lights."""
    from renderer.prepare import complete_scene
    path = lit_quad_file(tmp_path, [{"type": "directional"}], [(0, {})])
    completed = complete_scene(Scene.from_dict({"objects": [{"mesh": path}]}), *SIZE)
    assert completed.camera is not None and completed.lights is None
    assert len(prepare_frame(completed, *SIZE).lights) == 1

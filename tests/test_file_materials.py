"""Materials that files carry: OBJ/MTL (Ka Kd Ks Ns Ke, d or Tr, map_Kd) and glTF (base colour
factor and texture, emissive, metallic-roughness), one piece per material, each drawn with its
own shader variant; a material the object names overrides them."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from renderer import reference
from renderer.gl import shader_variant
from renderer.compare import compare
from renderer.prepare import prepare_frame
from renderer.scene import Scene
from renderer.shading import to_unorm8

SIZE = (64, 32)
OBJ = """mtllib two.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
v 2 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
usemtl red
f 1/1 2/2 3/3
f 1/1 3/3 4/4
usemtl tex
f 2/1 5/2 6/3
f 2/1 6/3 3/4
"""
MTL = """newmtl red
Ka 0.2 0.0 0.0
Kd 0.8 0.1 0.1
Ks 0.5 0.5 0.5
Ns 20
Ke 0.1 0.0 0.0
d 0.5
newmtl tex
Ka 1 1 1
Kd 0 0 0
map_Kd check.png
Tr 0.25
"""


def write_obj(tmp_path):
    (tmp_path / "two.obj").write_text(OBJ)
    (tmp_path / "two.mtl").write_text(MTL)
    check = (np.indices((4, 4)).sum(0) % 2 * 255).astype(np.uint8)
    Image.fromarray(check).convert("RGB").save(tmp_path / "check.png")
    return tmp_path / "two.obj"


def front_view(mesh, scene_materials=None, **obj):
    return Scene.from_dict({
        "materials": scene_materials or {},
        "background": [0, 0, 0.3, 1],
        "camera": {"projection": "ortho", "eye": [1, 0.5, 3], "target": [1, 0.5, 0], "left": -1.05,
                   "right": 1.05, "bottom": -0.525, "top": 0.525, "near": 0.1, "far": 10},
        "lights": [{"type": "directional", "direction": [0, 0, -1], "ambient": [1, 1, 1], "diffuse": [0, 0, 0],
                    "specular": [0, 0, 0]}],
        "objects": [{"mesh": mesh, **obj}],
    })


def test_obj_mtl_fields_become_one_piece_each(tmp_path):
    prepared = prepare_frame(front_view(str(write_obj(tmp_path))), *SIZE)
    assert len(prepared.draws) == 2
    by_texture = {d.material.texture is not None: d.material for d in prepared.draws}
    red, tex = by_texture[False], by_texture[True]
    assert np.allclose(red.ambient, [0.2, 0, 0]) and np.allclose(red.diffuse, [0.8, 0.1, 0.1])
    assert np.allclose(red.specular, 0.5) and red.shininess == 20 and np.allclose(red.emissive, [0.1, 0, 0])
    assert red.alpha == 0.5 and tex.alpha == 0.75                    # d, and 1 - Tr
    assert tex.texture.rgba.shape == (4, 4, 4)
    assert all(d.transparent for d in prepared.draws)
    defines = [shader_variant(prepared, d, {}) for d in prepared.draws]
    assert sum("HAS_TEXTURE" in d for d in defines) == 1             # each piece its own variant


def test_obj_pieces_render_and_match_the_reference(renderer_for, tmp_path):
    prepared = prepare_frame(front_view(str(write_obj(tmp_path))), *SIZE)
    gpu = renderer_for(*SIZE).render_prepared(prepared)
    ref = reference.render_prepared(prepared)
    report = compare(gpu.color, ref.color, max_abs=2, max_coverage_fraction=0.001, exclude=ref.edge_mask,
                     background=tuple(int(v) for v in to_unorm8(prepared.background)))
    assert report.passed, str(report)
    left, right = gpu.color[16, 10].astype(int), gpu.color[:, 34:62]
    # red: ambient light only, (ke + ka) = 0.3 at alpha 0.5 over the background (0, 0, 0.3)
    assert abs(left[0] - 0.3 * 255 * 0.5) <= 1 and left[1] <= 1 and abs(left[2] - 0.3 * 255 * 0.5) <= 1
    # the checkerboard on the right (magnified, bilinear): ka t at alpha 0.75 over blue, red 0 to 191
    assert right[..., 0].min() <= 5 and 185 <= right[..., 0].max() <= 192


def test_a_named_material_overrides_the_files(tmp_path):
    scene = front_view(str(write_obj(tmp_path)), {"plain": {"diffuse": [0, 1, 0]}}, material="plain")
    prepared = prepare_frame(scene, *SIZE)
    assert len(prepared.draws) == 1 and prepared.draws[0].material.texture is None
    assert np.allclose(prepared.draws[0].material.diffuse, [0, 1, 0])


def test_glb_with_two_materials_and_a_texture(renderer_for, tmp_path):
    left = trimesh.creation.box((1, 1, 0.2))
    left.apply_translation([0.5, 0.5, 0])
    right = left.copy()
    right.apply_translation([1.05, 0, 0])
    left.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
        baseColorFactor=[0.2, 0.9, 0.3, 1.0], metallicFactor=0.0, roughnessFactor=0.5,
        emissiveFactor=[0.1, 0.0, 0.0]))
    uv = np.array(right.vertices[:, :2]) - [1.05, 0]
    image = Image.fromarray(np.kron((np.indices((4, 4)).sum(0) % 2 * 255), np.ones((4, 4))).astype(np.uint8)).convert("RGB")
    right.visual = trimesh.visual.TextureVisuals(uv=uv, material=trimesh.visual.material.PBRMaterial(
        baseColorTexture=image, metallicFactor=0.0, roughnessFactor=1.0))
    path = tmp_path / "two.glb"
    trimesh.Scene([left, right]).export(path)
    # the mapping onto Blinn-Phong, on request (glTF materials draw as PBR ones by default: test_pbr_files.py)
    prepared = prepare_frame(front_view(str(path), materials="phong"), *SIZE)
    assert len(prepared.draws) == 2
    materials = sorted((d.material for d in prepared.draws), key=lambda m: m.texture is not None)
    assert np.allclose(materials[0].diffuse, [0.2, 0.9, 0.3], atol=1 / 255)
    assert np.allclose(materials[0].emissive, [0.1, 0, 0], atol=1e-6)
    assert np.allclose(materials[0].specular, 0.04) and materials[0].shininess == pytest.approx(30.0)
    assert materials[1].texture is not None and materials[1].shininess == 0.0
    gpu = renderer_for(*SIZE).render_prepared(prepared)
    ref = reference.render_prepared(prepared)
    report = compare(gpu.color, ref.color, max_abs=2, max_coverage_fraction=0.001, exclude=ref.edge_mask,
                     background=tuple(int(v) for v in to_unorm8(prepared.background)))
    assert report.passed, str(report)
    assert gpu.color[16, 12, 1] > 2 * gpu.color[16, 12, 2]                 # green on the left
    assert len(np.unique(gpu.color[4:28, 36:60, 0])) >= 2                  # texture on the right


@pytest.mark.parametrize("texture", ["missing.png", "../outside.png"])
def test_a_texture_the_file_names_that_is_not_there_is_a_warning(tmp_path, texture):
    """A missing texture (or one outside the mesh's directory tree, never opened) is a warning
    naming the object, the mesh file and the texture; the material is drawn without it (its own
    colours kept); strict makes it the error."""
    import warnings

    from renderer.errors import RendererWarning, SceneError
    from renderer.pipeline import _warned

    directory = tmp_path / "model"
    directory.mkdir()
    (tmp_path / "outside.png").write_bytes(b"")
    path = write_obj(directory)
    (directory / "two.mtl").write_text(MTL.replace("map_Kd check.png", f"map_Kd {texture}"))
    prepared = prepare_frame(front_view(str(path)), 32, 16)
    assert len(prepared.draws) == 2 and all(d.material.texture is None for d in prepared.draws)
    assert sorted(d.material.alpha for d in prepared.draws) == [0.5, 0.75]     # both MTL materials kept
    message, = prepared.warnings
    assert message.startswith("objects[0].mesh: ") and f"refers to {texture!r}" in message
    assert "two.mtl" not in message and "two.obj" in message and "untextured" in message
    assert "\n" not in message and len(message) <= 300
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _warned(prepared, strict=False)
    assert [str(w.message) for w in caught] == [message] and caught[0].category is RendererWarning
    with pytest.raises(SceneError, match=f"refers to {texture!r}"):
        _warned(prepared, strict=True)

"""The Phong family draws byte for byte as it did before PBR materials came (their shader code,
uniforms and switches are compiled in only for PBR draws): colour frames of every shading, light
kind, texture, transparency, MSAA and reverse-Z, against tests/baselines/phong_frames.npz, which
the code before that change rendered on llvmpipe (LLVM 15). Elsewhere the baseline does not apply."""
from __future__ import annotations

import numpy as np
import pytest

import renderer
from renderer.resources import scenes_dir

BASELINE = np.load(__file__.rsplit("/", 1)[0] + "/baselines/phong_frames.npz")
SIZE = (96, 72)
LIGHTS = {"point": [{"type": "point", "position": [2, 3, 3], "diffuse": [1, 1, 1], "specular": [1, 1, 1],
                     "attenuation": [1, 0.1, 0.01]}],
          "dir": [{"type": "directional", "direction": [-1, -1, -1], "diffuse": [0.8, 0.8, 0.8],
                   "specular": [1, 1, 1], "ambient": [0.1, 0, 0]}],
          "spot": [{"type": "spot", "position": [0, 3, 2], "direction": [0, -1, -0.5], "cutoff": 30, "exponent": 4,
                    "diffuse": [1, 1, 1], "specular": [1, 1, 1]}]}
QUAD = renderer.Mesh(np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], float), [[0, 1, 2], [0, 2, 3]],
                     normals=np.tile([0, 1, 0], (4, 1)), uvs=np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float))
CHECKER = np.kron((np.indices((4, 4)).sum(0) % 2 * 255), np.ones((8, 8))).astype(np.uint8)
CHECKER = np.dstack([CHECKER, 255 - CHECKER, np.full_like(CHECKER, 128)])


def scene(shading, lights, lighting="phong", reverse_z=False, texture=False, alpha=1.0, two_sided=False):
    materials = {"m": {"diffuse": [0.7, 0.5, 0.3], "specular": [0.5, 0.5, 0.5], "shininess": 20,
                       "ambient": [0.1, 0.1, 0.1], "alpha": alpha}}
    if texture:
        materials["m"]["texture"] = CHECKER
        return {"lighting": lighting, "ambient": [0.1, 0.1, 0.1], "camera": {"eye": [0, 1, 4], "target": [0, 0, 0]},
                "lights": lights, "materials": materials,
                "objects": [{"mesh": QUAD, "material": "m", "shading": shading, "rotate": [60, 1, 0, 0],
                             "scale": [2, 2, 2]}]}
    return {"lighting": lighting, "ambient": [0.1, 0.1, 0.1],
            "camera": {"eye": [0, 1, 4], "target": [0, 0, 0], "near": 0.5, "far": 20, "reverse_z": reverse_z},
            "lights": lights, "materials": materials,
            "objects": [{"mesh": "sphere", "material": "m", "shading": shading, "two_sided": two_sided},
                        {"mesh": "cube", "material": "m", "shading": shading, "translate": [1.2, 0, -1]},
                        {"mesh": "plane", "material": "m", "shading": shading, "translate": [0, -1, 0],
                         "scale": [3, 3, 3]}]}


def cases():
    jobs = [(f"{shading}-{name}", scene(shading, lights), 1) for shading in ("flat", "gouraud", "phong")
            for name, lights in LIGHTS.items()]
    jobs += [("blinn-rz", scene("phong", LIGHTS["point"] + LIGHTS["spot"], "blinn", True), 1),
             ("tex-phong", scene("phong", LIGHTS["dir"], texture=True), 1),
             ("tex-gouraud", scene("gouraud", LIGHTS["dir"], texture=True), 1),
             ("alpha", scene("phong", LIGHTS["point"], alpha=0.5, two_sided=True), 1),
             ("msaa", scene("phong", LIGHTS["point"]), 4),
             ("default-rig", {k: v for k, v in scene("phong", []).items() if k != "lights"}, 1),
             ("teapots.toml", str(scenes_dir() / "teapots.toml"), 1)]
    return jobs


@pytest.mark.parametrize("name, source, samples", cases(), ids=[job[0] for job in cases()])
def test_phong_frames_are_the_bytes_they_were(gl_factory, backend, name, source, samples):
    frame = gl_factory.renderer(backend, *SIZE, samples=samples).render(source)
    check(frame, name)


def test_a_glb_drawn_with_the_phong_mapping_is_the_bytes_it_was(gl_factory, backend, tmp_path):
    """materials = "phong": a glTF's metallic-roughness material mapped onto Blinn-Phong, as every
    glTF material was drawn before PBR materials came (the default rig and framing of a mesh file)."""
    import dataclasses

    import trimesh
    from renderer.framing import mesh_file_scene

    box = trimesh.creation.box((1, 1, 1))
    box.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
        baseColorFactor=[0.8, 0.3, 0.2, 1], metallicFactor=0.5, roughnessFactor=0.4))
    trimesh.Scene([box]).export(tmp_path / "box.glb")
    scene = mesh_file_scene(str(tmp_path / "box.glb"))
    scene = dataclasses.replace(scene, objects=(dataclasses.replace(scene.objects[0], materials="phong"),))
    check(gl_factory.renderer(backend, *SIZE).render(scene), "glb-phong")


def check(frame, name):
    if "llvmpipe (LLVM 15" not in frame.gl_renderer:
        pytest.skip(f"the baseline is llvmpipe's (LLVM 15), not {frame.gl_renderer}'s")
    np.testing.assert_array_equal(frame.color, BASELINE[name])

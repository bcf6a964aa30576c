"""The benchmark's scenes (and one with another eye), and the floor's inputs taken from them
(`floor_spec`, the one place they come from the renderer, once, before anything is timed)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from benchmarks.floor import FloorSpec


def teapot_scene(**object_options):
    """The default scene (scenes/teapot.toml) with its teapot's tessellation options replaced."""
    from renderer.resources import default_scene_path
    from renderer.scene import as_scene

    scene = as_scene(default_scene_path())
    if not object_options:
        return scene
    options = {"subdivisions": None, "tolerance": None, "tolerance_px": None, **object_options}
    return dataclasses.replace(scene, objects=(dataclasses.replace(scene.objects[0], **options),))


def mesh_scene(path: str):
    """One Phong-lit closed mesh (a unit icosphere file) filling most of the view."""
    from renderer.scene import Scene

    return Scene.from_dict({
        "background": [0.08, 0.09, 0.11, 1.0], "ambient": [0.06, 0.06, 0.07],
        "camera": {"eye": [0.0, 0.6, 3.2], "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 45.0, "near": 0.5, "far": 20.0},
        "lights": [{"type": "point", "position": [3.0, 4.0, 5.0], "specular": [1, 1, 1]}],
        "materials": {"m": {"ambient": [0.3, 0.1, 0.1], "diffuse": [0.8, 0.25, 0.2], "specular": [0.6, 0.6, 0.6],
                            "shininess": 40.0}},
        "objects": [{"mesh": path, "material": "m", "shading": "phong"}],
    })


def icosphere_file(directory: Path, subdivisions: int) -> tuple[str, int]:
    """A trimesh icosphere written as binary PLY; returns (path, triangle count)."""
    import trimesh

    path = directory / f"icosphere{subdivisions}.ply"
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    if not path.exists():
        sphere.export(path)
    return str(path), len(sphere.faces)


def with_eye(scene, eye):
    return dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, eye=tuple(eye)))


def floor_spec(scene, prepared) -> FloorSpec:
    """The floor's inputs: the prepared frame's one draw and the scene's camera, light and material
    numbers; a scene the floor cannot draw is refused."""
    from renderer.prepare import model_matrix

    if len(scene.objects) != 1 or len(prepared.draws) != 1 or len(scene.lights) != 1:
        raise ValueError("the floor draws one object lit by one light")
    obj, draw, light = scene.objects[0], prepared.draws[0], scene.lights[0]
    camera, material = scene.camera, scene.materials[obj.material]
    if (light.type != "point" or light.space != "world" or tuple(light.attenuation) != (1.0, 0.0, 0.0)
            or scene.lighting != "phong" or draw.shading != "phong" or draw.two_sided or draw.mirrored or material.alpha != 1.0
            or camera.projection != "perspective" or camera.reverse_z or camera.aspect is not None):
        raise ValueError("the floor draws a Phong-shaded and -lit opaque object, one world point light "
                         "without attenuation, a plain perspective camera")
    constants = {"u_global_ambient": scene.ambient, "u_light_ambient": light.ambient, "u_light_diffuse": light.diffuse,
                 "u_light_specular": light.specular, "u_ka": material.ambient, "u_kd": material.diffuse,
                 "u_ks": material.specular, "u_ke": material.emissive, "u_shininess": material.shininess}
    return FloorSpec(positions=draw.mesh.positions, normals=draw.mesh.normals, indices=draw.mesh.indices,
                     cull_back=draw.cull_back, model=model_matrix(obj),
                     camera=(camera.eye, camera.target, camera.up, camera.fovy, camera.near, camera.far),
                     background=tuple(float(c) for c in scene.background), light_position=tuple(light.position),
                     constants=constants)

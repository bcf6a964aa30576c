"""PBR against Phong: frame time of one scene, a grid of spheres, drawn with glTF metallic-
roughness materials and with their Blinn-Phong mapping (the materials = "phong" mapping of a
glTF file: ks = 0.04 (1 - m) + base m, shininess = 2 / r^4 - 2), at the warm frames' sizes."""
from __future__ import annotations

import dataclasses

import numpy as np

from benchmarks.timing import f, medians, rendering, table
from renderer import environment
from renderer.prepare import prepare_frame
from renderer.scene import Scene

METALLIC = (0.0, 0.5, 1.0)
ROUGHNESS = (0.15, 0.3, 0.5, 0.75, 1.0)
BASE = (0.9, 0.6, 0.3)
# docs/materials.md's sample count for image-based lighting within 3/255 (environment_samples).
ENVIRONMENT_SAMPLES = 128


def _material(model: str, metallic: float, roughness: float) -> dict:
    if model == "pbr":
        return {"model": "pbr", "base_color": list(BASE), "metallic": metallic, "roughness": roughness}
    specular = [0.04 * (1 - metallic) + b * metallic for b in BASE]
    return {"ambient": list(BASE), "diffuse": list(BASE), "specular": specular,
            "shininess": min(2.0 / max(roughness, 1e-3) ** 4 - 2.0, 1e6)}


def grid_scene(model: str):
    """15 spheres of 64 segments (metallic rows, roughness columns), two lights, filling the view."""
    materials, objects = {}, []
    for i, metallic in enumerate(METALLIC):
        for j, roughness in enumerate(ROUGHNESS):
            name = f"m{i}{j}"
            materials[name] = _material(model, metallic, roughness)
            objects.append({"mesh": "sphere", "segments": 64, "material": name,
                            "translate": [2.2 * (j - 2), 2.2 * (1 - i), 0.0]})
    return Scene.from_dict({
        "ambient": [0.03, 0.03, 0.03], "camera": {"eye": [0, 0, 9.5], "target": [0, 0, 0], "fovy": 45.0},
        "lights": [{"type": "point", "position": [4.0, 5.0, 8.0], "diffuse": [1, 1, 1], "specular": [1, 1, 1]},
                   {"type": "directional", "direction": [1.0, 0.3, -1.0], "diffuse": [0.5, 0.5, 0.6],
                    "specular": [0.5, 0.5, 0.6]}],
        "materials": materials, "objects": objects})


def pbr_vs_phong(bench) -> str:
    config = bench.config
    env_height = 512 if config.name == "full" else 64
    lit_by = environment.Environment(environment.sky(env_height))
    pbr_scene = grid_scene("pbr")
    ibl_scene = dataclasses.replace(pbr_scene, environment=lit_by)
    scenes = {"phong": grid_scene("phong"), "pbr": pbr_scene, "pbr + environment": ibl_scene,
              "pbr + sampled environment": dataclasses.replace(ibl_scene, environment_samples=ENVIRONMENT_SAMPLES)}
    rows = []
    for width, height in config.warm_sizes:
        with bench.renderer(width, height) as r:
            frames = {name: prepare_frame(scene, width, height, cache=r.mesh_cache) for name, scene in scenes.items()}
            phong, pbr, ibl, sampled = medians(rendering(r, frames), config.repeats).values()
        rows.append([f"{width}x{height}", f(phong), f(pbr), f(pbr / phong), f(ibl), f(sampled)])
    runs = max(3, config.repeats // 3)
    precompute = medians({"prefilter": lambda: environment.prefilter(lit_by)}, runs, warmup=0)["prefilter"]
    return f"""15 spheres (64 segments; metallic 0, 0.5, 1 by roughness 0.15 to 1) under a point and a directional
light, drawn per fragment with glTF metallic-roughness materials (`model = "pbr"`), with their Blinn-Phong
mapping (a glTF file's `materials = "phong"`), and in PBR lit by an environment too ({2 * env_height}x{env_height}
`sky`: by the split sum, and by `environment_samples = {ENVIRONMENT_SAMPLES}`, GGX importance sampling).
Frame = `render_prepared` (draw and read-back), median of {config.repeats}, the four alternating.

{table(["size", "Phong frame ms", "PBR frame ms", "PBR / Phong", "PBR + environment frame ms",
        f"PBR + environment, {ENVIRONMENT_SAMPLES} samples, frame ms"], rows)}

Image-based lighting's precomputation of that environment (`environment.prefilter`: irradiance and the
prefiltered layers, once per environment, cached by content; the BRDF table, once per process, only in the
first): {f(precompute)} ms, median of {runs}."""

"""PBR against Phong: frame time of one scene, a grid of spheres, drawn with glTF metallic-
roughness materials and with their Blinn-Phong mapping (the materials = "phong" mapping of a
glTF file: ks = 0.04 (1 - m) + base m, shininess = 2 / r^4 - 2), at the warm frames' sizes."""
from __future__ import annotations

from benchmarks.timing import alternate, f, median_ms, table

METALLIC = (0.0, 0.5, 1.0)
ROUGHNESS = (0.15, 0.3, 0.5, 0.75, 1.0)
BASE = (0.9, 0.6, 0.3)


def _material(model: str, metallic: float, roughness: float) -> dict:
    if model == "pbr":
        return {"model": "pbr", "base_color": list(BASE), "metallic": metallic, "roughness": roughness}
    specular = [0.04 * (1 - metallic) + b * metallic for b in BASE]
    return {"ambient": list(BASE), "diffuse": list(BASE), "specular": specular,
            "shininess": min(2.0 / max(roughness, 1e-3) ** 4 - 2.0, 1e6)}


def grid_scene(model: str, segments: int = 64):
    """15 spheres (metallic rows, roughness columns), two lights, filling the view."""
    from renderer.scene import Scene

    materials, objects = {}, []
    for i, metallic in enumerate(METALLIC):
        for j, roughness in enumerate(ROUGHNESS):
            name = f"m{i}{j}"
            materials[name] = _material(model, metallic, roughness)
            objects.append({"mesh": "sphere", "segments": segments, "material": name,
                            "translate": [2.2 * (j - 2), 2.2 * (1 - i), 0.0]})
    return Scene.from_dict({
        "ambient": [0.03, 0.03, 0.03], "camera": {"eye": [0, 0, 9.5], "target": [0, 0, 0], "fovy": 45.0},
        "lights": [{"type": "point", "position": [4.0, 5.0, 8.0], "diffuse": [1, 1, 1], "specular": [1, 1, 1]},
                   {"type": "directional", "direction": [1.0, 0.3, -1.0], "diffuse": [0.5, 0.5, 0.6],
                    "specular": [0.5, 0.5, 0.6]}],
        "materials": materials, "objects": objects})


def pbr_vs_phong(bench) -> str:
    from renderer.prepare import prepare_frame

    config = bench.config
    rows = []
    for width, height in config.warm_sizes:
        with bench.renderer(width, height) as r:
            frames = {model: prepare_frame(grid_scene(model), width, height, cache=r.mesh_cache)
                      for model in ("phong", "pbr")}
            times = alternate({model: (lambda p: lambda: r.render_prepared(p))(p) for model, p in frames.items()},
                              config.repeats)
        phong, pbr = median_ms(times["phong"]), median_ms(times["pbr"])
        rows.append([f"{width}x{height}", f(phong), f(pbr), f(pbr / phong)])
    bench.results["pbr"] = rows
    return f"""One scene of 15 spheres (64 segments each; metallic 0, 0.5, 1 against roughness 0.15 to 1)
under a point and a directional light, filling most of the view, drawn with glTF metallic-roughness
materials (`model = "pbr"`) and with their Blinn-Phong mapping (the `materials = "phong"` numbers of
a glTF file), per fragment both. Frame = `render_prepared` (draw and read-back), median of
{config.repeats}, the two alternating. Image-based lighting is not implemented, so there is no
precomputation to time.

{table(["size", "Phong frame ms", "PBR frame ms", "PBR / Phong"], rows)}"""

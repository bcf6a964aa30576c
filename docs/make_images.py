"""Render the images shown in README.md and docs/: `python docs/make_images.py`; `--tables` prints
docs/materials.md's image-based lighting tables alone."""
import os
import sys
from pathlib import Path

import numpy as np
from PIL import Image
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))    # the checkout's benchmarks: their scenes

import renderer  # noqa: E402
from benchmarks.shadows import LIGHTS as SHADOW_LIGHTS, teapot_on_ground  # noqa: E402
from renderer.cli import main as command  # noqa: E402
from renderer.files import save_png  # noqa: E402
from renderer.scene import Scene  # noqa: E402
from renderer.resources import scenes_dir  # noqa: E402

OUT = Path(__file__).parent / "images"

# The README's outputs example, exactly as shown there (run in docs/images/).
OUTPUTS_COMMAND = ("render teapots -o teapots_small.png --normal teapots_normal.png --object-id teapots_id.png "
                   "--width 480 --height 270")
# One colour per object ID for viewing the 16-bit ID image (its values 1..6 look black as they are).
ID_COLORS = np.array([[24, 24, 28], [230, 159, 0], [86, 180, 233], [0, 158, 115], [240, 228, 66],
                      [0, 114, 178], [213, 94, 0], [204, 121, 167], [150, 150, 150]], dtype=np.uint8)


def coarse_teapot(shading: str) -> Scene:
    scene = renderer.load_scene(scenes_dir() / "teapot.toml").to_dict()
    scene["objects"][0].pop("tolerance_px", None)
    scene["objects"][0].update(subdivisions=3, shading=shading)
    return Scene.from_dict(scene)


def vertex_coloured_torus() -> dict:
    """README, "Your own meshes": a torus from trimesh with a rainbow of vertex colours."""
    torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.4, major_sections=96, minor_sections=48)
    hue = np.arctan2(torus.vertices[:, 1], torus.vertices[:, 0]) / (2 * np.pi)   # around its axis, z
    colors = 0.5 + 0.5 * np.cos(2 * np.pi * (hue[:, None] + [0.0, 1 / 3, 2 / 3]))
    mesh = renderer.Mesh(torus.vertices, torus.faces, colors=colors)
    return {
        "camera": {"eye": [0.0, 2.6, 3.0], "target": [0.0, 0.0, 0.0], "fovy": 40},
        "lights": [{"type": "point", "position": [2.0, 4.0, 3.0], "specular": [0.6, 0.6, 0.6]}],
        "materials": {"paint": {"ambient": [0.3, 0.3, 0.3], "diffuse": [0.9, 0.9, 0.9],
                                "specular": [0.4, 0.4, 0.4], "shininess": 50}},
        "objects": [{"mesh": mesh, "material": "paint", "rotate": [-90, 1, 0, 0]}],   # z up to y up
    }


def textured_globe() -> dict:
    """README, "Your own meshes": a latitude-longitude sphere with texture coordinates and a
    texture drawn with Pillow (bands of colour, a grid and a label)."""
    from PIL import Image, ImageDraw

    image = Image.new("RGB", (512, 256), (20, 40, 90))
    draw = ImageDraw.Draw(image)
    for k, colour in enumerate([(230, 80, 60), (240, 200, 60), (80, 200, 120), (60, 160, 230)]):
        draw.rectangle([0, 40 + 44 * k, 511, 62 + 44 * k], fill=colour)
    for x in range(0, 512, 32):
        draw.line([x, 0, x, 255], fill=(255, 255, 255), width=2)
    draw.text((200, 10), "renderer", fill=(255, 255, 255))
    rows, columns = 48, 96
    theta, phi = np.meshgrid(np.linspace(0, np.pi, rows + 1), np.linspace(0, 2 * np.pi, columns + 1), indexing="ij")
    positions = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1).reshape(-1, 3)
    uvs = np.stack([phi / (2 * np.pi), 1 - theta / np.pi], -1).reshape(-1, 2)   # v = 0 at the bottom
    index = np.arange((rows + 1) * (columns + 1)).reshape(rows + 1, columns + 1)
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, :-1], index[1:, 1:]
    faces = np.concatenate([np.stack([a, c, d], -1).reshape(-1, 3), np.stack([a, d, b], -1).reshape(-1, 3)])
    globe = renderer.Mesh(positions, faces, normals=positions, uvs=uvs)
    return {
        "camera": {"eye": [2.2, 1.2, 2.2], "target": [0.0, 0.0, 0.0], "fovy": 40},
        "lights": [{"type": "directional", "direction": [-1.0, -0.5, -0.6], "specular": [0.5, 0.5, 0.5]}],
        "ambient": [0.25, 0.25, 0.25],
        "materials": {"map": {"ambient": [1, 1, 1], "diffuse": [1, 1, 1], "specular": [0.3, 0.3, 0.3],
                              "texture": np.asarray(image), "texture_filter": "mipmap"}},
        "objects": [{"mesh": globe, "material": "map"}],
    }


def grid_scene(lights: list, **more) -> dict:
    """Metallic 0, 0.5, 1 (rows, top to bottom) against roughness 0.15, 0.3, 0.5, 0.75, 1 (columns):
    one PBR sphere each, base colour (0.9, 0.6, 0.3), under the lights given."""
    scene = {"background": [0.12, 0.12, 0.13, 1.0], "camera": {"eye": [0.0, 0.0, 9.5], "target": [0.0, 0.0, 0.0],
             "fovy": 45.0}, "lights": lights, "materials": {}, "objects": [], **more}
    for i, metallic in enumerate((0.0, 0.5, 1.0)):
        for j, roughness in enumerate((0.15, 0.3, 0.5, 0.75, 1.0)):
            scene["materials"][f"m{i}{j}"] = {"model": "pbr", "base_color": [0.9, 0.6, 0.3], "metallic": metallic,
                                              "roughness": roughness}
            scene["objects"].append({"mesh": "sphere", "segments": 64, "material": f"m{i}{j}",
                                     "translate": [2.2 * (j - 2), 2.2 * (1 - i), 0.0]})
    return scene


def materials_grid() -> None:
    """docs/materials.md: metallic (rows 0, 0.5, 1, top to bottom) against roughness (columns 0.15,
    0.3, 0.5, 0.75, 1) on the GPU; prints its error against the float64 reference off the edge mask."""
    scene = grid_scene([{"type": "point", "position": [4.0, 5.0, 8.0], "diffuse": [1.0, 1.0, 1.0]},
                        {"type": "directional", "direction": [1.0, 0.3, -1.0], "diffuse": [0.5, 0.5, 0.6]}],
                       ambient=[0.03, 0.03, 0.03])
    gpu = renderer.render(scene, 640, 400)
    gpu.save(OUT / "materials_grid.png")
    ref = renderer.render(scene, 640, 400, backend="reference")
    error = np.abs(gpu.color.astype(int) - ref.color.astype(int))[..., :3].max(axis=-1)[~ref.edge_mask]
    print(f"materials_grid.png ({gpu.gl_renderer}): against the reference off its edge mask, "
          f"99th percentile {np.percentile(error, 99):g}/255, max {error.max()}/255, "
          f"{int((error > 0).sum())} of {error.size} pixels differ")


def environment_table(sun: float, size: int = 40, samples: int = 0) -> None:
    """docs/materials.md: the GPU's image-based lighting against the reference's integral, one
    sphere (64 segments, base colour (0.9, 0.6, 0.3)) per metallic and roughness, lit by sky(sun =
    sun) alone at size x size, by the split sum (samples 0) or with environment_samples = samples:
    prints a Markdown table of the 99th percentile / max error in 8-bit levels off the reference's
    edge mask."""
    from renderer import reference
    from renderer.environment import Environment, sky
    from renderer.prepare import prepare_frame

    environment = Environment(sky(sun=sun))
    roughness = (0.05, 0.15, 0.3, 0.5, 0.75, 1.0)
    method = f"environment_samples = {samples}" if samples else "split sum"
    print(f"sky(sun = {sun:g}), {size}x{size}, {method}: 99th percentile / max error, 8-bit levels")
    print("| metallic | " + " | ".join(f"r = {r:g}" for r in roughness) + " |")
    print("|---" * (len(roughness) + 1) + "|")
    with renderer.Renderer(size, size) as gpu:
        for metallic in (0.0, 0.5, 1.0):
            cells = []
            for r in roughness:
                scene = Scene.from_dict({"camera": {"eye": [0, 0, 3], "target": [0, 0, 0]}, "lights": [],
                                         "materials": {"m": {"model": "pbr", "base_color": [0.9, 0.6, 0.3],
                                                             "metallic": metallic, "roughness": r}},
                                         "objects": [{"mesh": "sphere", "segments": 64, "material": "m"}]})
                scene = Scene(**{**scene.__dict__, "environment": environment, "environment_samples": samples})
                prepared = prepare_frame(scene, size, size)
                ref = reference.render_prepared(prepared)
                keep = ~ref.edge_mask & (ref.color[..., 3] > 0)
                error = np.abs(gpu.render_prepared(prepared).color.astype(int)
                               - ref.color.astype(int))[..., :3].max(-1)[keep]
                cells.append(f"{np.percentile(error, 99):.0f} / {error.max()}")
            print(f"| {metallic:g} | " + " | ".join(cells) + " |", flush=True)


def environment_tables() -> None:
    """docs/materials.md's tables: the split sum and environment_samples = 128, each sky."""
    for samples in (0, 128):
        for sun in (0.0, 6.0):
            environment_table(sun, samples=samples)
            print()


def environment_grid() -> None:
    """docs/materials.md: the materials grid lit by sky(sun = 4) alone (no lights), the sky behind it."""
    from renderer.environment import Environment, sky

    scene = Scene.from_dict(grid_scene([]))
    scene = Scene(**{**scene.__dict__, "environment": Environment(sky(sun=4.0)), "output_encoding": "srgb",
                     "background": "environment"})
    renderer.render(scene, 640, 400).save(OUT / "materials_environment.png")

# docs/shadows.md: the benchmark's scene (benchmarks/shadows.py: the shipped Utah teapot over a white
# ground plane) under each light kind, with shadows; the teapot scene with `renderer render teapot
# --shadows`; a trimesh model with --ground.
SHADOW_COMMANDS = ("render teapot --shadows -o teapot_shadows.png --width 480 --height 360",
                   "render knot.stl --shadows --ground -o knot_ground.png --width 480 --height 360")


def shadow_images() -> None:
    for kind in SHADOW_LIGHTS:
        renderer.render(teapot_on_ground(kind), 480, 360).save(OUT / f"shadows_{kind}.png")
    here = os.getcwd()
    os.chdir(OUT)
    try:
        knot = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=96, minor_sections=32)
        knot.apply_transform(trimesh.transformations.rotation_matrix(np.radians(60), [1, 0, 0]))
        knot.export("knot.stl")
        for line in SHADOW_COMMANDS:
            if command(line.split()) != 0:
                raise SystemExit(f"renderer {line} failed")
    finally:
        os.remove("knot.stl")
        os.chdir(here)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    renderer.render(scenes_dir() / "teapot.toml", 640, 480).save(OUT / "teapot.png")
    renderer.render(scenes_dir() / "teapots.toml", 960, 540).save(OUT / "teapots.png")
    for shading in ("phong", "gouraud"):
        # 3 x 3 segments a patch: where per-vertex lighting visibly loses the highlight
        renderer.render(coarse_teapot(shading), 480, 360).save(OUT / f"teapot_coarse_{shading}.png")
    renderer.render(vertex_coloured_torus(), 480, 320).save(OUT / "vertex_colors.png")
    renderer.render(textured_globe(), 480, 320).save(OUT / "textured.png")
    materials_grid()
    environment_grid()
    environment_tables()
    outputs_example()
    shadow_images()


def outputs_example() -> None:
    """The normal and ID images of the teapots scene, by the command; the IDs also in colour."""
    here = os.getcwd()
    os.chdir(OUT)
    try:
        if command(OUTPUTS_COMMAND.split()) != 0:
            raise SystemExit(f"renderer {OUTPUTS_COMMAND} failed")
    finally:
        os.chdir(here)
    with Image.open(OUT / "teapots_id.png") as image:
        ids = np.asarray(image).astype(np.int64)
    save_png(ID_COLORS[np.minimum(ids, len(ID_COLORS) - 1)], OUT / "teapots_id_colors.png")


if __name__ == "__main__":
    if sys.argv[1:] == ["--tables"]:         # docs/materials.md's error tables alone, no image written
        environment_tables()
    else:
        main()

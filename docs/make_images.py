"""Render the images shown in README.md and docs/: `python docs/make_images.py`."""
import os
from pathlib import Path

import numpy as np
from PIL import Image

import renderer
from renderer.cli import main as command
from renderer.frame import save_png
from renderer.scene import Scene
from renderer.resources import scenes_dir

OUT = Path(__file__).parent / "images"
ROOT = Path(__file__).parent.parent

# The README's outputs example, exactly as shown there (run from the checkout's root).
OUTPUTS_COMMAND = ("render scenes/teapots.toml -o docs/images/teapots_small.png --normal docs/images/teapots_normal.png "
                   "--object-id docs/images/teapots_id.png --width 480 --height 270")
# One colour per object ID for viewing the 16-bit ID image (its values 1..6 look black as they are).
ID_COLORS = np.array([[24, 24, 28], [230, 159, 0], [86, 180, 233], [0, 158, 115], [240, 228, 66],
                      [0, 114, 178], [213, 94, 0], [204, 121, 167], [150, 150, 150]], dtype=np.uint8)


def coarse_teapot(shading: str) -> Scene:
    scene = renderer.load_scene(scenes_dir() / "teapot.toml").to_dict()
    scene["objects"][0].pop("tolerance_px", None)
    scene["objects"][0].update(subdivisions=3, shading=shading)
    return Scene.from_dict(scene)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    renderer.render(scenes_dir() / "teapot.toml", 640, 480).save(OUT / "teapot.png")
    renderer.render(scenes_dir() / "teapots.toml", 960, 540).save(OUT / "teapots.png")
    for shading in ("phong", "gouraud"):
        # 3 x 3 segments a patch: where per-vertex lighting visibly loses the highlight
        renderer.render(coarse_teapot(shading), 480, 360).save(OUT / f"teapot_coarse_{shading}.png")
    outputs_example()


def outputs_example() -> None:
    """The normal and ID images of the teapots scene, by the command; the IDs also in colour."""
    here = os.getcwd()
    os.chdir(ROOT)
    try:
        if command(OUTPUTS_COMMAND.split()) != 0:
            raise SystemExit(f"renderer {OUTPUTS_COMMAND} failed")
    finally:
        os.chdir(here)
    with Image.open(OUT / "teapots_id.png") as image:
        ids = np.asarray(image).astype(np.int64)
    save_png(ID_COLORS[np.minimum(ids, len(ID_COLORS) - 1)], OUT / "teapots_id_colors.png")


if __name__ == "__main__":
    main()

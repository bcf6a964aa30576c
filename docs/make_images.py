"""Render the images shown in README.md and docs/: `python docs/make_images.py`."""
from pathlib import Path

import renderer
from renderer.scene import Scene
from renderer.resources import scenes_dir

OUT = Path(__file__).parent / "images"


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


if __name__ == "__main__":
    main()

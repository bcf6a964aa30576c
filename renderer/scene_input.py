"""Accept a Scene, a dict or a path wherever a scene is asked for."""
from __future__ import annotations

import os
from pathlib import Path


def as_scene(scene):
    """A validated Scene from a Scene, a dict (Scene.from_dict) or a path to a .toml file (load_scene)."""
    from .scene import Scene, load_scene

    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, dict):
        return Scene.from_dict(scene)
    if isinstance(scene, (str, os.PathLike)):
        return load_scene(Path(scene))
    raise TypeError(f"scene: expected a Scene, dict or path, got {type(scene).__name__}")


def scenes_dir() -> Path:
    """scenes/ inside the package (installed wheel), else at the repository top (source tree)."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "scenes", here.parent / "scenes"):
        if (candidate / "teapot.toml").is_file():
            return candidate
    raise FileNotFoundError(f"scenes: no scenes directory with teapot.toml next to {here}")


def default_scene_path() -> Path:
    """The scene `renderer render` draws when given none: the Utah teapot."""
    return scenes_dir() / "teapot.toml"

"""Where the shipped data lives: shaders/, scenes/ and the teapot's patch file.

In an installed wheel they sit inside the package; in a source checkout at the repository top.
Everything that reads shipped files asks here.
"""
from __future__ import annotations

from pathlib import Path

from .errors import RendererError

_PACKAGE = Path(__file__).resolve().parent


def _shipped(name: str, marker: str) -> Path:
    """The directory `name` that holds `marker`: inside the package first, then beside it."""
    for candidate in (_PACKAGE / name, _PACKAGE.parent / name):
        if (candidate / marker).is_file():
            return candidate
    raise RendererError(f"{name}: no {name}/ directory with {marker} next to {_PACKAGE}")


def shaders_dir() -> Path:
    return _shipped("shaders", "mesh.vert")


def scenes_dir() -> Path:
    return _shipped("scenes", "teapot.toml")


def shipped_scenes() -> dict[str, Path]:
    """The scenes shipped with the package by name ("teapot", "teapots", ...): scenes/<name>.toml."""
    return {path.stem: path for path in sorted(scenes_dir().glob("*.toml"))}


def scene_path(name: str) -> Path:
    """The file of the shipped scene `name` (renderer.scene_path("teapots")); RendererError
    listing the names for any other."""
    found = shipped_scenes().get(name) if isinstance(name, str) else None
    if found is None:
        raise RendererError(f"scene: no shipped scene named {str(name)[:40]!r} (shipped: {', '.join(shipped_scenes())})")
    return found


def default_scene_path() -> Path:
    """The scene `renderer render` draws when given none: the Utah teapot."""
    return scenes_dir() / "teapot.toml"


def teapot_path() -> Path:
    """Newell's teapot patches (.bpt), the data of the built-in bezier "teapot"."""
    return scenes_dir() / "teapot.bpt"

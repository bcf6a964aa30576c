"""renderer: a headless GLSL renderer on ModernGL, checked pixel by pixel by a float64 NumPy reference.

Public API: Renderer, render, Scene, load_scene, Frame, Mesh (geometry from Python), orbit, batch
(datasets of many views; its result a BatchResult), RendererWarning.
Heavy modules (moderngl, trimesh) are imported only when a render needs them.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

__version__ = "0.1.0"

__all__ = ["BatchResult", "Frame", "Mesh", "Renderer", "RendererWarning", "Scene", "batch", "load_scene", "orbit",
           "render", "scene_path", "__version__"]

# Where each public name lives; imported on first use so that `import renderer` stays cheap
# (the pytest plugin and the command line import it).
_LAZY = {"Renderer": "pipeline", "render": "pool", "Scene": "scene", "load_scene": "scene", "Frame": "frame",
         "Mesh": "geometry", "orbit": "views", "batch": "dataset", "BatchResult": "dataset", "RendererWarning": "errors",
         "scene_path": "resources"}

if TYPE_CHECKING:                      # editors and type checkers see the real objects
    from .frame import Frame
    from .geometry import Mesh
    from .pipeline import Renderer
    from .pool import render
    from .scene import Scene, load_scene
    from .views import orbit
    from .dataset import BatchResult, batch
    from .errors import RendererWarning
    from .resources import scene_path


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'renderer' has no attribute {name!r}")
    from importlib import import_module

    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value            # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

"""renderer: a headless GLSL renderer on ModernGL, checked pixel by pixel by a float64 NumPy reference.

Public API: Renderer, render, Scene, load_scene, Frame. Heavy modules (moderngl, trimesh)
are imported only when a render needs them.
"""
__version__ = "0.1.0"

__all__ = ["Frame", "Renderer", "Scene", "load_scene", "render", "__version__"]


def __getattr__(name):
    # Lazy: `import renderer` stays cheap (the pytest plugin and the CLI import it).
    if name in ("Renderer", "render"):
        from . import gl
        return getattr(gl, name)
    if name in ("Scene", "load_scene"):
        from . import scene
        return getattr(scene, name)
    if name == "Frame":
        from .frame import Frame
        return Frame
    raise AttributeError(f"module 'renderer' has no attribute {name!r}")

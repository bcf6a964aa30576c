"""The project's own error types: what the command reports as bad input (exit 2)."""


class RendererError(Exception):
    """Base of the errors the command line reports in one line with exit code 2."""


class SceneError(RendererError, ValueError):
    """A scene file or dict is malformed; the message names the field path and value."""


class ShaderError(RendererError):
    """A GLSL program failed to compile or link; the message names file, stage and log."""


class ContextError(RendererError):
    """No OpenGL context could be created (or none that satisfies the request)."""


class OutputError(RendererError, ValueError):
    """An output path that cannot be written as asked (not a regular file, unknown format ...)."""

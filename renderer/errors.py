"""The project's own error and warning types: what the command reports as bad input (exit 2),
and the one-line warnings for inputs that are imperfect but usable (errors under `strict`)."""
from __future__ import annotations

import warnings


class RendererError(Exception):
    """Base of the errors the command line reports in one line with exit code 2."""


class SceneError(RendererError, ValueError):
    """A scene file or dict is malformed; the message names the field path and value."""


class ShaderError(RendererError):
    """A GLSL program failed to compile or link; the message names file, stage and log."""


class ContextError(RendererError):
    """No OpenGL context could be created (or none that satisfies the request)."""


class OptionError(RendererError, ValueError):
    """An option that cannot be used with the others given (samples with the reference backend ...)."""


class OutputError(RendererError, ValueError):
    """An output path that cannot be written as asked (not a regular file, unknown format ...)."""


class RendererWarning(UserWarning):
    """An input the renderer could use but not as given (a mesh file's missing material library
    or texture, a scene that nothing lights): one line naming the field and the file or value.
    `strict=True` in the API (`--strict` on the command) raises it as an error instead."""


def warn(message: str, strict: bool = False, error: type[RendererError] = SceneError,
         stacklevel: int = 2) -> None:
    """A RendererWarning with `message`, or, where `strict`, `error(message)` raised instead."""
    if strict:
        raise error(message)
    warnings.warn(message, RendererWarning, stacklevel=stacklevel + 1)

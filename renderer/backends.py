"""The backends, chosen by name: one list of names, one way to open one, one protocol.

"auto", "egl" and "osmesa" are the GPU backend (gl.py) on that kind of context; "reference" is
the float64 NumPy renderer (reference.py). Both take a PreparedFrame and return a Frame.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from .context import BACKENDS as GL_CONTEXTS
from .errors import ContextError, OptionError

if TYPE_CHECKING:
    from .frame import Frame
    from .prepare import PreparedFrame

REFERENCE = "reference"
BACKENDS = ("auto",) + GL_CONTEXTS + (REFERENCE,)


class Backend(Protocol):
    """What the pipeline needs of a backend."""
    name: str                  # "gl" | "reference"
    renderer_name: str         # GL_RENDERER, or the reference's name: goes into Frame.gl_renderer
    width: int
    height: int
    samples: int

    def render_prepared(self, prepared: PreparedFrame, outputs=None, meanwhile=None) -> Frame:
        """The Frame of `prepared` with the named outputs; `meanwhile()`, if given, is CPU work the
        backend runs before it returns, overlapping its own work where it can."""

    def close(self) -> None: ...


def open_backend(name: str | None, width: int, height: int, *, samples: int = 1, device: int | None = None,
                 require_gpu: bool = False) -> Backend:
    """The backend called `name` (one of BACKENDS; None: $RENDERER_GL_BACKEND or "auto") at this size."""
    if name is not None and name not in BACKENDS:
        raise ValueError(f"backend: unknown backend {name!r} (known: {', '.join(BACKENDS)})")
    if name == REFERENCE:
        if require_gpu:
            raise ContextError("require_gpu: the reference backend renders with NumPy on the CPU")
        if samples != 1:
            raise OptionError(f"samples: the reference backend renders one sample a pixel, got {samples!r}")
        from .reference import ReferenceBackend

        return ReferenceBackend(width, height)
    from .gl import GLBackend

    return GLBackend(width, height, context=name, samples=samples, device=device, require_gpu=require_gpu)

"""How tests get OpenGL: every context and Renderer a test uses comes from a GLFactory.

A backend that cannot start skips the test with a reason naming the Debian package to
install; where the CI environment variable is set it fails the test instead. After each test
every context it used that is still open must report GL_NO_ERROR (as ModernGL's conftest checks).
"""
from __future__ import annotations

import os

import pytest

from renderer.context import ENV_VAR, GLContext, create_context
from renderer.errors import ContextError
from renderer.pipeline import Renderer

# What provides each backend on Debian/Ubuntu; "default" is what "auto" may use.
PACKAGES = {"egl": "libegl1 libegl-mesa0", "osmesa": "libosmesa6",
            "default": "libegl1 libegl-mesa0 or libosmesa6"}

_start_failures: dict[str, ContextError | None] = {}  # backend -> why it cannot start (None: it can)
_shared_renderers: dict[tuple, Renderer] = {}  # (backend, width, height, samples) -> Renderer


def skip_or_fail(reason: str) -> None:
    """pytest.fail(reason) where os.environ["CI"] is set, else pytest.skip(reason)."""
    if os.environ.get("CI"):
        pytest.fail(f"GL unavailable in CI: {reason}", pytrace=False)
    pytest.skip(reason)


def _name(backend: str | None) -> str:
    return backend or os.environ.get(ENV_VAR, "").strip().lower() or "default"


def _unavailable(backend: str | None, error: ContextError) -> None:
    """skip_or_fail with the install hint and the start of the ContextError, on one short line."""
    name = _name(backend)
    package = PACKAGES.get(name, PACKAGES["default"])
    detail = " ".join(str(error).split())
    detail = detail if len(detail) <= 120 else detail[:117] + "..."
    skip_or_fail(f"GL backend {name!r} cannot start here (install the Debian package {package}): {detail}")


def require_backend(backend: str | None) -> None:
    """Skip (fail in CI) unless `backend` (None: the environment's or "auto") makes a context.

    Probes once per process and backend by creating and releasing a context.
    """
    name = _name(backend)
    if name not in _start_failures:
        try:
            create_context(backend).release()
            _start_failures[name] = None
        except ContextError as error:
            _start_failures[name] = error
    if _start_failures[name] is not None:
        _unavailable(backend, _start_failures[name])


class GLFactory:
    """The contexts and Renderers one test uses; `finish()` checks and releases them.

    renderer(): a Renderer shared by every test for the whole run (contexts are costly);
    new_renderer() and context(): fresh ones the test owns, closed after it.
    """

    def __init__(self) -> None:
        self._used: list[Renderer] = []
        self._owned: list[Renderer | GLContext] = []

    def renderer(self, backend: str | None, width: int, height: int, samples: int = 1) -> Renderer:
        key = (backend, width, height, samples)
        if key not in _shared_renderers or _shared_renderers[key].closed:
            _shared_renderers[key] = self._open(backend, width, height, samples)
        renderer = _shared_renderers[key]
        self._used.append(renderer)
        return renderer

    def new_renderer(self, backend: str | None, width: int, height: int, samples: int = 1) -> Renderer:
        renderer = self._open(backend, width, height, samples)
        self._owned.append(renderer)
        return renderer

    def context(self, backend: str | None = None, **kwargs) -> GLContext:
        """create_context(backend, **kwargs), released after the test."""
        try:
            gl = create_context(backend, **kwargs)
        except ContextError as error:
            _unavailable(backend, error)
        self._owned.append(gl)
        return gl

    @staticmethod
    def _open(backend, width, height, samples) -> Renderer:
        try:
            return Renderer(width, height, backend=backend, samples=samples)
        except ContextError as error:
            _unavailable(backend, error)

    def finish(self) -> None:
        """Assert GL_NO_ERROR on every open context the test used, then close what it owns."""
        errors = []
        try:
            for thing in dict.fromkeys(self._used + self._owned):
                gl = thing.backend._gl if isinstance(thing, Renderer) else thing
                if gl.released:
                    continue
                gl.make_current()
                error = gl.ctx.error
                if error != "GL_NO_ERROR":
                    errors.append(f"{error} on {gl.info.backend}")
        finally:
            for thing in self._owned:
                thing.close() if isinstance(thing, Renderer) else thing.release()
        assert not errors, f"GL error after the test: {', '.join(errors)}"


def close_shared_renderers() -> None:
    for renderer in _shared_renderers.values():
        renderer.close()
    _shared_renderers.clear()

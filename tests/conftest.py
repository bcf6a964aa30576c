"""Shared fixtures: one Renderer per (backend, size) for the whole run, a GL error check after
each test that used one (as ModernGL's own conftest does), and both backends as a parameter."""
from __future__ import annotations

import os

import pytest

BACKENDS = ("egl", "osmesa")
_renderers: dict = {}


def get_renderer(backend: str, width: int, height: int, samples: int = 1):
    """A cached Renderer; a backend that cannot start fails in CI and skips elsewhere."""
    from renderer.errors import ContextError
    from renderer.gl import Renderer

    key = (backend, width, height, samples)
    if key not in _renderers:
        try:
            _renderers[key] = Renderer(width, height, backend=backend, samples=samples)
        except ContextError as error:
            message = f"GL backend {backend!r} unavailable: {error}"
            if os.environ.get("CI"):
                pytest.fail(message)
            pytest.skip(message)
    return _renderers[key]


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


@pytest.fixture
def renderer_for(backend):
    """renderer_for(width, height, samples=1) -> a Renderer on this test's backend."""
    used = []

    def make(width: int, height: int, samples: int = 1):
        renderer = get_renderer(backend, width, height, samples)
        used.append(renderer)
        return renderer

    yield make
    for renderer in used:
        renderer._gl.make_current()
        error = renderer.ctx.error
        assert error == "GL_NO_ERROR", f"GL error after test on {backend}: {error}"


def pytest_sessionfinish(session, exitstatus):
    for renderer in _renderers.values():
        renderer.close()
    _renderers.clear()

"""Shared fixtures: GL contexts and Renderers only through gl_helpers.GLFactory (a missing
backend skips, or fails where CI is set; a GL error check after each test), and both backends
as a parameter."""
from __future__ import annotations

import functools

import pytest

from gl_helpers import GLFactory, close_shared_renderers, require_backend
from renderer.context import BACKENDS


@pytest.fixture(params=BACKENDS)
def backend(request):
    """Each GL backend in turn; one that cannot start here skips the test (fails in CI)."""
    require_backend(request.param)
    return request.param


@pytest.fixture
def default_backend():
    """For tests that let the renderer choose (RENDERER_GL_BACKEND or "auto"): skip unless one starts."""
    require_backend(None)


@pytest.fixture
def gl_factory():
    """GLFactory: renderer(backend, w, h), new_renderer(backend, w, h), context(backend)."""
    factory = GLFactory()
    yield factory
    factory.finish()


@pytest.fixture
def renderer_for(backend, gl_factory):
    """renderer_for(width, height, samples=1) -> the run's shared Renderer on this test's backend."""
    return functools.partial(gl_factory.renderer, backend)


def pytest_sessionfinish(session, exitstatus):
    close_shared_renderers()


def pytest_terminal_summary(terminalreporter):
    """Skipped tests, one line per reason with its count (pyproject's -r leaves skips out): a
    missing GL backend skips a hundred tests for one reason, and says so once."""
    reasons: dict[str, int] = {}
    for report in terminalreporter.stats.get("skipped", []):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        reason = reason.removeprefix("Skipped: ")
        reasons[reason] = reasons.get(reason, 0) + 1
    for reason, count in reasons.items():
        terminalreporter.write_line(f"SKIPPED {count} test{'s' if count > 1 else ''}: {reason}")

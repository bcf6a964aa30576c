"""Shared helpers for tests that need an OpenGL context.

GL tests must not silently skip in CI: where the CI environment variable is set, a
missing context is a failure; on a developer machine it is a skip with the reason.
"""

import os

import pytest

from renderer.context import GLContext, create_context
from renderer.errors import ContextError


def gl_skip_or_fail(reason: str) -> None:
    """pytest.fail(reason) when os.environ["CI"] is set, else pytest.skip(reason)."""
    if os.environ.get("CI"):
        pytest.fail(f"GL unavailable in CI: {reason}", pytrace=False)
    pytest.skip(reason)


def gl_context_or_skip(backend: str | None = None, **kwargs) -> GLContext:
    """create_context(backend, **kwargs), or gl_skip_or_fail with the ContextError message."""
    try:
        return create_context(backend, **kwargs)
    except ContextError as exc:
        gl_skip_or_fail(f"no {backend or 'default'} GL context: {exc}")
        raise  # unreachable: skip and fail both raise

"""The test suite's own GL plumbing: a backend that cannot start skips with the package to
install (fails where CI is set), and a GL error left by a test fails it."""
from __future__ import annotations

import pytest

import gl_helpers
import renderer.context as context


@pytest.fixture
def no_probes(monkeypatch):
    """Forget earlier backend probes, and start without CI."""
    monkeypatch.setattr(gl_helpers, "_start_failures", {})
    monkeypatch.delenv("CI", raising=False)


@pytest.fixture
def osmesa_missing(monkeypatch, no_probes):
    # A real load failure, as on a machine without libosmesa6 (as in test_context).
    monkeypatch.setattr(context, "_osmesa_candidates", lambda: iter(("libOSMesa-missing.so.8",)))
    monkeypatch.setattr(context, "_osmesa_lib", None)


@pytest.fixture
def egl_missing(monkeypatch, no_probes):
    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/libEGL-missing.so.1")


def test_missing_osmesa_skips_naming_libosmesa6_and_fails_in_ci(osmesa_missing, monkeypatch):
    with pytest.raises(pytest.skip.Exception, match=r"'osmesa'.*Debian package libosmesa6"):
        gl_helpers.require_backend("osmesa")
    factory = gl_helpers.GLFactory()
    with pytest.raises(pytest.skip.Exception, match="libosmesa6"):
        factory.context("osmesa")
    with pytest.raises(pytest.skip.Exception, match="libosmesa6"):
        factory.new_renderer("osmesa", 8, 8)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match=r"GL unavailable in CI: .*libosmesa6"):
        gl_helpers.require_backend("osmesa")
    with pytest.raises(pytest.fail.Exception, match="libosmesa6"):
        factory.context("osmesa")


def test_missing_egl_skips_naming_libegl(egl_missing, monkeypatch):
    with pytest.raises(pytest.skip.Exception, match=r"'egl'.*Debian package libegl1 libegl-mesa0"):
        gl_helpers.require_backend("egl")
    monkeypatch.setenv("CI", "1")
    with pytest.raises(pytest.fail.Exception, match="libegl1 libegl-mesa0"):
        gl_helpers.require_backend("egl")


def test_environment_backend_names_its_package(osmesa_missing, monkeypatch):
    monkeypatch.setenv(context.ENV_VAR, "osmesa")
    with pytest.raises(pytest.skip.Exception, match="libosmesa6"):
        gl_helpers.require_backend(None)


def test_a_gl_error_left_by_a_test_fails_it_and_owned_contexts_are_released(backend):
    factory = gl_helpers.GLFactory()
    gl = factory.context(backend)
    gl.ctx.enable_direct(0xFFFF)             # glEnable of no capability: GL_INVALID_ENUM
    with pytest.raises(AssertionError, match=f"GL_INVALID_ENUM on {backend}"):
        factory.finish()
    assert gl.released


def test_shared_renderers_are_checked_but_not_closed(backend):
    factory = gl_helpers.GLFactory()
    shared = factory.renderer(backend, 8, 8)
    owned = factory.new_renderer(backend, 8, 8)
    assert gl_helpers.GLFactory().renderer(backend, 8, 8) is shared
    shared.backend._gl.make_current()                      # a Renderer lets go of its context after use
    shared.backend.ctx.enable_direct(0xFFFF)
    with pytest.raises(AssertionError, match="GL_INVALID_ENUM"):
        factory.finish()
    assert not shared.backend._gl.released and owned.backend._gl.released
    shared.backend._gl.make_current()
    assert shared.backend.ctx.error == "GL_NO_ERROR"       # reading the error cleared it for later tests

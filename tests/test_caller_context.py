"""The caller's own GL context is current again after every renderer call, on EGL and OSMesa, as
ModernGL's `with ctx:` leaves it: a clear-and-read of the caller's framebuffer after the call
gives the colour cleared, and the context current on the thread is the caller's."""
from __future__ import annotations

import moderngl
import numpy as np
import pytest

import renderer
from renderer import context
from renderer.backends import open_backend
from renderer.context import create_context

SCENE = {"camera": {"eye": [0, 0, 4]}, "objects": [{"mesh": "sphere"}]}
COLOUR = (0.25, 0.5, 0.75, 1.0)
EXPECTED = [64, 128, 191, 255]


class Caller:
    """A context the caller made and made current, with a 4 x 4 framebuffer of its own."""

    def __init__(self, kind: str):
        self.kind = kind
        if kind == "osmesa":
            self.loader = context._OSMesaLoader()          # a native OSMesa context, current
            self.ctx = moderngl.create_context(require=330, standalone=True, context=self.loader)
        else:
            self.loader = None
            self.ctx = moderngl.create_context(standalone=True, backend="egl")
        self.fbo = self.ctx.simple_framebuffer((4, 4))
        self.fbo.use()
        self.native = self.current()

    @staticmethod
    def current() -> tuple:
        egl = context._egl_library()
        osmesa = context._loaded_osmesa()
        return (egl.eglGetCurrentContext() if egl else None,
                osmesa.OSMesaGetCurrentContext() if osmesa else None)

    def is_current(self) -> bool:
        egl, osmesa = self.current()
        if self.kind == "egl":
            return egl == self.native[0]
        # OSMesa's query is meaningful only while no EGL context holds the shared GL dispatch.
        return not egl and osmesa == self.native[1]

    def draws(self) -> bool:
        """Whether the caller's context is current and its clear-and-read works."""
        if not self.is_current():
            return False
        self.ctx.clear(*COLOUR)
        return list(np.frombuffer(self.fbo.read(components=4), np.uint8)[:4]) == EXPECTED

    def close(self) -> None:
        self.fbo.release()
        self.ctx.release()
        if self.loader is not None:
            self.loader.release()


@pytest.fixture(params=["egl", "osmesa"])
def caller(request, default_backend):
    from gl_helpers import require_backend

    require_backend(request.param)
    made = Caller(request.param)
    assert made.draws()
    yield made
    made.close()


def test_every_entry_point_restores_the_callers_context(caller, backend):
    assert caller.draws()
    renderer.render(SCENE, 16, 12, backend=backend)                       # the pool's Renderer
    assert caller.draws()
    r = renderer.Renderer(16, 12, backend=backend)
    assert caller.draws()
    r.render(SCENE)
    assert caller.draws()
    r.render(SCENE)                                                       # the same frame again
    assert caller.draws()
    r.render_prepared(r.prepare(SCENE))
    assert caller.draws()
    scene = r.framed(SCENE)
    for _ in r.render_views(scene, renderer.orbit(scene, 2)):
        assert caller.draws()                                            # between views too
    r.close()
    assert caller.draws()
    with open_backend(backend, 8, 8) as gpu:
        assert caller.draws()
    assert caller.draws()
    create_context(backend).release()
    assert caller.draws()


def test_inside_the_callers_with_block(caller, backend):
    with caller.ctx:
        pass
    untouched = Caller.current()          # what ModernGL's own `with` leaves (for EGL: nothing current)
    caller.ctx.__enter__()                # the caller's context current again, as at the start
    caller.ctx.__exit__(None, None, None)
    with caller.ctx:
        with renderer.Renderer(16, 12, backend=backend) as r:
            r.render(SCENE)
            assert caller.draws()
        assert caller.draws()
    assert Caller.current()[0] == untouched[0]


def test_a_context_that_cannot_start_leaves_the_callers(caller, monkeypatch):
    monkeypatch.setattr(context, "_osmesa_candidates", lambda: iter(("libOSMesa-missing.so.8",)))
    monkeypatch.setattr(context, "_osmesa_lib", None)
    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/libEGL-missing.so.1")
    with pytest.raises(renderer.errors.ContextError):
        create_context("egl")
    assert caller.draws()


def test_nothing_current_stays_nothing_current(backend):
    egl = context._egl_library()
    egl.eglMakeCurrent(egl.eglGetCurrentDisplay(), None, None, None)
    osmesa = context._loaded_osmesa()
    if osmesa is not None and osmesa.OSMesaGetCurrentContext():
        osmesa.OSMesaMakeCurrent(None, None, 0x1401, 0, 0)
    with renderer.Renderer(8, 8, backend=backend) as r:
        r.render(SCENE)
        assert Caller.current()[0] in (None, 0)
    assert not Caller.current()[0]


def test_the_fix_survives_the_one_line_cut(monkeypatch, capsys):
    """A missing backend's error names the Debian packages first: cut to 300 characters, the
    command's line still says what to install."""
    from renderer.cli import MESSAGE_LIMIT, main

    monkeypatch.setattr(context, "_osmesa_candidates", lambda: iter(("libOSMesa-missing.so.8",)))
    monkeypatch.setattr(context, "_osmesa_lib", None)
    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/" + "long-directory-name/" * 20 + "libEGL.so.1")
    monkeypatch.delenv("RENDERER_GL_BACKEND", raising=False)
    assert main(["info"]) == 2
    line, = capsys.readouterr().err.splitlines()
    assert len(line) <= MESSAGE_LIMIT and "libegl1 libegl-mesa0 or libosmesa6" in line

"""Tests of renderer.context: both headless backends, switching, selection and errors.

Every GL result is checked against values computed here (the cleared colour's
round(c * 255), the GL_VERSION string parsed independently of ModernGL's version_code).
"""

import json
import re

import numpy as np
import pytest

import renderer.context as context
from renderer.context import BACKENDS, ContextInfo, GLContext, available_backends, create_context
from renderer.errors import ContextError

from gl_helpers import PACKAGES, require_backend, skip_or_fail


@pytest.fixture
def gl(backend, gl_factory):
    return gl_factory.context(backend)


def _expected_u8(rgba):
    """The stored value of a colour in [0, 1] in an RGBA8 attachment: round(c * 255)."""
    return np.round(np.asarray(rgba, dtype=np.float64) * 255.0).astype(np.uint8)


def _clear_and_read(gl: GLContext, size, rgba) -> np.ndarray:
    """Clear a fresh (w, h) RGBA8 FBO to rgba and read it back as (h, w, 4) uint8."""
    ctx = gl.ctx
    fbo = ctx.simple_framebuffer(size, components=4)
    try:
        fbo.use()
        fbo.clear(*rgba)
        data = fbo.read(components=4, dtype="f1")
    finally:
        fbo.release()
    return np.frombuffer(data, dtype=np.uint8).reshape(size[1], size[0], 4)


FULLSCREEN_VS = """
#version 330 core
const vec2 corners[3] = vec2[3](vec2(-1.0, -1.0), vec2(3.0, -1.0), vec2(-1.0, 3.0));
void main() { gl_Position = vec4(corners[gl_VertexID], 0.0, 1.0); }
"""
UNIFORM_FS = """
#version 330 core
uniform vec4 u_color;
out vec4 f_color;
void main() { f_color = u_color; }
"""


# ---------------------------------------------------------------- each backend


def test_context_is_gl33_core_with_filled_info(gl):
    info = gl.info
    assert isinstance(info, ContextInfo)
    assert info.backend in BACKENDS
    raw = gl.ctx.info
    assert info.vendor == raw["GL_VENDOR"] and info.vendor
    assert info.renderer == raw["GL_RENDERER"] and info.renderer
    assert info.version == raw["GL_VERSION"] and info.version
    # GL_VERSION begins "<major>.<minor>" (GL spec, glGetString); parse it ourselves.
    match = re.match(r"(\d+)\.(\d+)", info.version)
    assert match, info.version
    assert (int(match.group(1)), int(match.group(2))) >= (3, 3)
    assert raw["GL_CONTEXT_PROFILE_MASK"] & 0x1, "not a core profile (GL_CONTEXT_CORE_PROFILE_BIT)"
    # OpenGL 3.3 requires GL_MAX_SAMPLES >= 4 (spec table 6.52).
    assert info.max_samples >= 4
    assert info.device is None
    if "llvmpipe" in info.renderer.lower():
        assert info.software is True
    d = info.as_dict()
    assert d == {
        "backend": info.backend, "vendor": info.vendor, "renderer": info.renderer,
        "version": info.version, "max_samples": info.max_samples,
        "software": info.software, "device": None,
    }
    assert json.loads(json.dumps(d)) == d


def test_backend_requested_is_backend_made(gl, gl_factory):
    other = gl_factory.context(gl.info.backend)
    with other:
        assert other.info.backend == gl.info.backend


@pytest.mark.parametrize("rgba", [(0.2, 0.4, 0.6, 0.8), (1.0, 0.0, 0.5, 1.0), (0.0, 0.0, 0.0, 0.0)])
def test_clear_fbo_reads_back_the_colour(gl, rgba):
    image = _clear_and_read(gl, (7, 5), rgba)
    assert image.shape == (5, 7, 4)
    np.testing.assert_array_equal(image, np.broadcast_to(_expected_u8(rgba), image.shape))
    assert gl.ctx.error == "GL_NO_ERROR"


def test_program_draws_a_uniform_colour(gl):
    # Shader compile, link, uniforms and draw calls all go through the function
    # pointers the backend's loader resolved (OSMesaGetProcAddress for OSMesa).
    ctx = gl.ctx
    rgba = (0.25, 0.5, 0.75, 1.0)
    prog = ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=UNIFORM_FS)
    vao = ctx.vertex_array(prog, [])
    fbo = ctx.simple_framebuffer((9, 6), components=4)
    try:
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0)
        prog["u_color"].value = rgba
        vao.render(mode=context.moderngl.TRIANGLES, vertices=3)
        image = np.frombuffer(fbo.read(components=4), dtype=np.uint8).reshape(6, 9, 4)
    finally:
        for obj in (fbo, vao, prog):
            obj.release()
    np.testing.assert_array_equal(image, np.broadcast_to(_expected_u8(rgba), image.shape))
    assert ctx.error == "GL_NO_ERROR"


def test_software_rasterizer_names():
    for name in ("llvmpipe (LLVM 15.0.6, 256 bits)", "softpipe", "Mesa X11 swrast",
                 "Software Rasterizer", "Vulkan lavapipe"):
        assert context.is_software_renderer(name), name
    for name in ("NVIDIA H100 80GB HBM3/PCIe/SSE2", "AMD Radeon RX 6800 (navi21, LLVM 15.0.6, DRM 3.49)",
                 "Mesa Intel(R) UHD Graphics 620 (KBL GT2)"):
        assert not context.is_software_renderer(name), name


def test_require_gpu_refuses_a_software_renderer(gl):
    backend = gl.info.backend
    if gl.info.software:
        with pytest.raises(ContextError) as err:
            create_context(backend, require_gpu=True)
        message = str(err.value)
        assert gl.info.renderer in message and "GL_RENDERER" in message
        assert "software" in message
    else:
        with create_context(backend, require_gpu=True) as hw:
            assert hw.info.software is False


# ------------------------------------------------------- several contexts at once


def _both_backends(gl_factory):
    return gl_factory.context("egl"), gl_factory.context("osmesa")


def test_egl_and_osmesa_alive_at_once_switch_correctly(gl_factory):
    egl, osmesa = _both_backends(gl_factory)
    with egl, osmesa:
        egl.make_current()
        fbo_e = egl.ctx.simple_framebuffer((4, 3), components=4)
        osmesa.make_current()
        fbo_o = osmesa.ctx.simple_framebuffer((6, 2), components=4)
        # Clear both before reading either: if one context's calls landed in the
        # other, the first read would see the second clear colour (or a missing FBO).
        colours = [((1.0, 0.0, 0.0, 1.0), (0.0, 1.0, 0.0, 1.0)),
                   ((0.2, 0.4, 0.6, 0.8), (0.8, 0.6, 0.4, 0.2)),
                   ((0.0, 0.0, 1.0, 1.0), (1.0, 1.0, 0.0, 1.0))]
        for colour_e, colour_o in colours:
            egl.make_current()
            fbo_e.use()
            fbo_e.clear(*colour_e)
            osmesa.make_current()
            fbo_o.use()
            fbo_o.clear(*colour_o)
            egl.make_current()
            image_e = np.frombuffer(fbo_e.read(components=4), np.uint8).reshape(3, 4, 4)
            osmesa.make_current()
            image_o = np.frombuffer(fbo_o.read(components=4), np.uint8).reshape(2, 6, 4)
            np.testing.assert_array_equal(image_e, np.broadcast_to(_expected_u8(colour_e), image_e.shape))
            np.testing.assert_array_equal(image_o, np.broadcast_to(_expected_u8(colour_o), image_o.shape))
        # Both fresh contexts name their first FBO alike: they are two GL contexts.
        assert fbo_e.glo == fbo_o.glo
        for gl in (egl, osmesa):
            gl.make_current()
            assert gl.ctx.error == "GL_NO_ERROR"


@pytest.mark.parametrize("first", BACKENDS)
def test_releasing_one_context_leaves_the_other_usable(first, gl_factory):
    egl, osmesa = _both_backends(gl_factory)
    doomed, kept = (egl, osmesa) if first == "egl" else (osmesa, egl)
    try:
        kept.make_current()
        doomed.release()
        colour = (0.6, 0.2, 0.4, 1.0)
        image = _clear_and_read(kept, (3, 3), colour)
        np.testing.assert_array_equal(image, np.broadcast_to(_expected_u8(colour), image.shape))
    finally:
        egl.release()
        osmesa.release()


def test_two_egl_contexts_switch_correctly(gl_factory):
    a = gl_factory.context("egl")
    with a, gl_factory.context("egl") as b:
        a.make_current()
        fa = a.ctx.simple_framebuffer((2, 2))
        b.make_current()
        fb = b.ctx.simple_framebuffer((2, 2))
        a.make_current()
        fa.use()
        fa.clear(1.0, 0.0, 1.0, 1.0)
        b.make_current()
        fb.use()
        fb.clear(0.0, 1.0, 0.0, 1.0)
        a.make_current()
        assert np.frombuffer(fa.read(components=4), np.uint8)[:4].tolist() == [255, 0, 255, 255]


# --------------------------------------------------------------- selection


def test_unknown_backend_is_a_value_error_naming_value_and_choices():
    with pytest.raises(ValueError) as err:
        create_context("vulkan")
    message = str(err.value)
    assert "'vulkan'" in message
    for choice in ("auto", "egl", "osmesa"):
        assert repr(choice) in message


def test_backend_of_wrong_type_is_a_type_error():
    with pytest.raises(TypeError, match="backend"):
        create_context(3)


def test_unknown_backend_in_environment_names_the_variable(monkeypatch):
    monkeypatch.setenv("RENDERER_GL_BACKEND", "directx")
    with pytest.raises(ValueError, match=r"RENDERER_GL_BACKEND.*'directx'"):
        create_context()


@pytest.mark.parametrize("backend", BACKENDS)
def test_environment_variable_selects_the_backend(monkeypatch, backend, gl_factory):
    monkeypatch.setenv("RENDERER_GL_BACKEND", backend)
    with gl_factory.context() as gl:
        assert gl.info.backend == backend


def test_argument_overrides_environment_variable(monkeypatch, gl_factory):
    monkeypatch.setenv("RENDERER_GL_BACKEND", "osmesa")
    with gl_factory.context("egl") as gl:
        assert gl.info.backend == "egl"


def test_auto_prefers_egl(monkeypatch):
    monkeypatch.delenv("RENDERER_GL_BACKEND", raising=False)
    require_backend("egl")
    with create_context() as gl:
        assert gl.info.backend == "egl"


def test_available_backends_are_those_that_create():
    creatable = []
    for backend in BACKENDS:
        try:
            create_context(backend).release()
        except ContextError:
            continue
        creatable.append(backend)
    assert available_backends() == creatable
    missing = set(BACKENDS) - set(creatable)
    if missing:
        skip_or_fail("backends not available here: "
                     + ", ".join(f"{name} (Debian package {PACKAGES[name]})" for name in sorted(missing)))


@pytest.mark.parametrize(
    "device, error", [(-1, ValueError), ("0", TypeError), (True, TypeError), (1.0, TypeError)]
)
def test_bad_device_index(device, error):
    with pytest.raises(error, match="device"):
        create_context("egl", device=device)


def test_osmesa_refuses_a_device_index():
    with pytest.raises(ValueError, match=r"device.*OSMesa"):
        create_context("osmesa", device=0)


def test_device_contradicting_glcontext_variable(monkeypatch):
    monkeypatch.setenv("GLCONTEXT_DEVICE_INDEX", "1")
    with pytest.raises(ValueError, match=r"device: 0 contradicts GLCONTEXT_DEVICE_INDEX=1"):
        create_context("egl", device=0)


def test_egl_device_zero_is_recorded(gl_factory):
    with gl_factory.context("egl", device=0) as gl:
        assert gl.info.device == 0
        assert gl.info.as_dict()["device"] == 0


def test_impossible_egl_device_index_fails_with_glcontext_message():
    # 4096 EGL devices is beyond any machine; glcontext says how many it found.
    require_backend("egl")
    with pytest.raises(ContextError) as err:
        create_context("egl", device=4096)
    message = str(err.value)
    assert "egl:" in message and "4096" in message and "devices" in message
    assert "libegl1" in message


def test_auto_with_a_device_does_not_fall_back_to_software_osmesa():
    with pytest.raises(ContextError) as err:
        create_context("auto", device=4096)
    message = str(err.value)
    assert "egl:" in message
    assert "osmesa: not tried" in message


# ------------------------------------------------------------- failures, release


def test_all_backends_failing_gives_one_error_listing_each(monkeypatch):
    # Real failures, not fakes: glcontext really dlopens the missing libEGL, and
    # ctypes really fails to load the missing libOSMesa.
    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/libEGL-missing.so.1")
    monkeypatch.setattr(context, "_osmesa_candidates", lambda: iter(("libOSMesa-missing.so.8",)))
    monkeypatch.setattr(context, "_osmesa_lib", None)
    monkeypatch.delenv("RENDERER_GL_BACKEND", raising=False)
    with pytest.raises(ContextError) as err:
        create_context()
    message = str(err.value)
    lines = message.splitlines()
    assert "tried" in lines[0] and "'auto'" in lines[0]
    egl_line = next(line for line in lines if line.strip().startswith("egl:"))
    osmesa_line = next(line for line in lines if line.strip().startswith("osmesa:"))
    assert "/nonexistent/libEGL-missing.so.1" in egl_line  # what glcontext said
    assert "libegl1" in egl_line and "libegl-mesa0" in egl_line and "NVIDIA" in egl_line
    assert "libOSMesa-missing.so.8" in osmesa_line  # what the loader said
    assert "libosmesa6" in osmesa_line


def test_single_backend_failure_names_only_that_backend(monkeypatch):
    monkeypatch.setattr(context, "_osmesa_candidates", lambda: iter(("libOSMesa-missing.so.8",)))
    monkeypatch.setattr(context, "_osmesa_lib", None)
    with pytest.raises(ContextError) as err:
        create_context("osmesa")
    message = str(err.value)
    assert "osmesa:" in message and "libosmesa6" in message
    assert "egl:" not in message


def test_release_is_idempotent_and_final(gl):
    ctx = gl.ctx
    buffer = ctx.buffer(reserve=64)
    gl.release()
    gl.release()
    assert gl.released
    assert isinstance(ctx.mglo, context.moderngl.InvalidObject)
    buffer.release()  # releasing an object of a released context is harmless
    with pytest.raises(ContextError, match="released"):
        gl.make_current()


def test_context_manager_releases_even_on_error(gl):
    backend = gl.info.backend
    with pytest.raises(RuntimeError, match="boom"):
        with create_context(backend) as inner:
            assert inner.__enter__() is inner
            raise RuntimeError("boom")
    assert inner.released
    assert isinstance(inner.ctx.mglo, context.moderngl.InvalidObject)


def test_osmesa_release_destroys_the_native_context(gl_factory):
    gl = gl_factory.context("osmesa")
    loader = gl._osmesa
    assert loader._handle
    gl.release()
    assert loader._handle is None
    gl.release()
    assert loader._handle is None


def test_library_lookups_fall_back_to_find_library(monkeypatch):
    """libEGL and libOSMesa are loaded by soname first; find_library (ctypes.util, imported only
    then) is asked only when the sonames do not load, and its answer is loaded."""
    import ctypes
    import ctypes.util

    loaded = []
    real_cdll = ctypes.CDLL

    def cdll(name, *args, **kwargs):
        loaded.append(name)
        if name in ("libEGL.so.1", *context._OSMESA_SONAMES):
            raise OSError(f"{name}: cannot open shared object file")
        return real_cdll(None)                       # this process: a library that loads

    monkeypatch.setattr(context.ctypes, "CDLL", cdll)
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: f"/found/lib{name}.so")
    monkeypatch.setattr(context, "_egl_lib", None)
    monkeypatch.delenv("GLCONTEXT_LINUX_LIBEGL", raising=False)
    try:
        lib = context._egl_library()
    except AttributeError:                           # this process lacks the EGL symbols it sets up
        lib = None
    assert loaded[:2] == ["libEGL.so.1", "/found/libEGL.so"], loaded
    assert list(context._osmesa_candidates()) == [*context._OSMESA_SONAMES, "/found/libOSMesa.so"]
    del lib

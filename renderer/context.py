"""Headless OpenGL 3.3 core contexts: EGL (through glcontext) and OSMesa (through ctypes).

Owns backend selection (argument, RENDERER_GL_BACKEND, "auto"), the OSMesa loader that
hands ModernGL its GL functions, switching between several live contexts (and threads), the
fork guard, the diagnostics in ContextInfo, and the one ContextError that lists every backend tried.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os
import threading
from dataclasses import dataclass

import moderngl

from renderer.errors import ContextError

__all__ = [
    "BACKENDS",
    "ContextInfo",
    "GLContext",
    "ThreadGuard",
    "available_backends",
    "check_not_forked",
    "create_context",
    "forked_after_gl",
    "is_software_renderer",
]

#: Backend names accepted by create_context, in the order "auto" tries them.
BACKENDS = ("egl", "osmesa")
ENV_VAR = "RENDERER_GL_BACKEND"
REQUIRED_GL = 330  # ModernGL version code: OpenGL 3.3

# Substrings of GL_RENDERER (lower-cased) that mean the CPU rasterizes.
_SOFTWARE_MARKERS = ("llvmpipe", "softpipe", "swrast", "lavapipe", "software rasterizer")

# What to install when a backend is missing (Debian/Ubuntu package names): the short form leads
# the error (a message cut to one line of 300 characters still names it), the long one its line.
_SHORT_PACKAGES = {"egl": "libegl1 libegl-mesa0", "osmesa": "libosmesa6"}
_PACKAGES = {
    "egl": "Debian packages libegl1 and libegl-mesa0 (Mesa), or the NVIDIA driver",
    "osmesa": "Debian package libosmesa6 (Mesa 25.1 and later no longer ship OSMesa)",
}

# Constants from Mesa's GL/osmesa.h (the header ships in libosmesa6-dev, which we
# do not need: the values are part of the stable ABI).
_OSMESA_FORMAT = 0x22
_OSMESA_DEPTH_BITS = 0x30
_OSMESA_STENCIL_BITS = 0x31
_OSMESA_PROFILE = 0x33
_OSMESA_CORE_PROFILE = 0x34
_OSMESA_CONTEXT_MAJOR_VERSION = 0x36
_OSMESA_CONTEXT_MINOR_VERSION = 0x37
_GL_RGBA = 0x1908  # OSMESA_RGBA
_GL_UNSIGNED_BYTE = 0x1401
_GL_CONTEXT_CORE_PROFILE_BIT = 0x1

# OSMesa needs a colour buffer to make a context current; we always render into
# FBOs, so a tiny buffer owned by the context is enough.
_OSMESA_BUFFER_SIZE = 16


@dataclass(frozen=True)
class ContextInfo:
    """What a created context is: the strings `renderer info` prints and Frames record."""

    backend: str  # "egl" | "osmesa"
    vendor: str  # GL_VENDOR
    renderer: str  # GL_RENDERER
    version: str  # GL_VERSION
    max_samples: int  # GL_MAX_SAMPLES, the largest MSAA sample count
    software: bool  # True when GL_RENDERER is a CPU rasterizer (llvmpipe, softpipe, ...)
    device: int | None  # EGL device index asked for; None: the default (GLCONTEXT_DEVICE_INDEX or 0)

    def as_dict(self) -> dict:
        """A plain dict of the fields (JSON-serialisable), for `renderer info --json`."""
        return dataclasses.asdict(self)


def is_software_renderer(gl_renderer: str) -> bool:
    """True when a GL_RENDERER string names a software rasterizer (llvmpipe, softpipe, ...)."""
    lowered = gl_renderer.lower()
    return any(marker in lowered for marker in _SOFTWARE_MARKERS)


# -------------------------------------------------------------------------- fork
# Mesa's EGL and OSMesa keep driver threads (llvmpipe's rasterizer pool) and display state
# that a fork() copies without its threads: any GL call in the child, even creating a new
# context after the parent closed all of its own, then waits for ever (in glReadPixels).
# So once this process has initialised GL, a forked child refuses GL with a clear error.

_gl_initialised = False      # this process (or a parent before fork) has started creating a context
_forked_after_gl = False     # this process is a fork() child of a process that had


def _after_fork_in_child() -> None:
    global _forked_after_gl
    if _gl_initialised:
        _forked_after_gl = True


os.register_at_fork(after_in_child=_after_fork_in_child)


def forked_after_gl() -> bool:
    """True in a fork() child of a process that had created a GL context (GL cannot work here)."""
    return _forked_after_gl


def check_not_forked(what: str) -> None:
    """Raise ContextError if this process was forked after GL was initialised in its parent."""
    if _forked_after_gl:
        raise ContextError(
            f"{what}: this process was forked after its parent created an OpenGL context, and GL "
            f"cannot work in such a child (it would hang); start worker processes with the "
            f'"spawn" or "forkserver" start method (multiprocessing.get_context("spawn"))')


class ThreadGuard:
    """Lets one thread at a time use an object: a second thread gets a RuntimeError at once
    instead of sharing a GL context (which draws garbage) or waiting."""

    def __init__(self, owner: str):
        self._owner = owner
        self._lock = threading.Lock()

    def use(self, what: str) -> "_GuardUse":
        """`with guard.use("render"): ...`."""
        return _GuardUse(self, what)

    def acquire(self, what: str) -> None:
        """Take the guard for `what` (the frame paths pair it with release() in try/finally:
        no context manager object a frame)."""
        if _forked_after_gl:                          # before the lock: a fork may have copied it held
            check_not_forked(f"{self._owner}.{what}")
        if not self._lock.acquire(blocking=False):
            raise RuntimeError(
                f"{self._owner}.{what}: this {self._owner} is in use by another thread; it serves "
                f"one thread at a time (give each thread its own, or use renderer.render(), which is "
                f"thread-safe)")

    def release(self) -> None:
        self._lock.release()


class _GuardUse:
    __slots__ = ("_guard", "_what")

    def __init__(self, guard: ThreadGuard, what: str):
        self._guard, self._what = guard, what

    def __enter__(self) -> None:
        self._guard.acquire(self._what)

    def __exit__(self, *exc) -> None:
        self._guard.release()


# --------------------------------------------------------------------------- EGL

_egl_lib: ctypes.CDLL | None = None
_EGL_DRAW, _EGL_READ = 0x3059, 0x305A   # eglGetCurrentSurface's readdraw


def _egl_library() -> ctypes.CDLL | None:
    """libEGL as glcontext loads it (same resolution), or None where there is none.

    Only a successful load is cached, so a missing library is looked for again.
    """
    global _egl_lib
    if _egl_lib is None:
        name = os.environ.get("GLCONTEXT_LINUX_LIBEGL")
        lib = None
        if not name:
            # The soname find_library("EGL") gives on Linux, tried first: find_library runs
            # ldconfig in a subprocess (milliseconds of a cold start), glcontext has already.
            try:
                lib = ctypes.CDLL("libEGL.so.1")
            except OSError:
                from ctypes.util import find_library   # here only: it imports subprocess (ms)

                name = find_library("EGL")
                if not name:
                    return None
        if lib is None:
            try:
                lib = ctypes.CDLL(name)
            except OSError:
                return None
        lib.eglGetCurrentDisplay.restype = ctypes.c_void_p
        lib.eglGetCurrentDisplay.argtypes = []
        lib.eglGetCurrentContext.restype = ctypes.c_void_p
        lib.eglGetCurrentContext.argtypes = []
        lib.eglMakeCurrent.restype = ctypes.c_uint
        lib.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
        lib.eglGetCurrentSurface.restype = ctypes.c_void_p
        lib.eglGetCurrentSurface.argtypes = [ctypes.c_int]
        _egl_lib = lib
    return _egl_lib


def _current_egl_context() -> int | None:
    lib = _egl_library()
    return lib.eglGetCurrentContext() if lib is not None else None


def _release_current_egl() -> None:
    """Unbind whatever EGL context is current on this thread.

    OSMesa and Mesa's EGL driver share one GL dispatch (libglapi), but EGL keeps its
    own idea of what is current: after OSMesaMakeCurrent, eglMakeCurrent of the EGL
    context EGL still thinks current is skipped, and its GL calls would land in the
    OSMesa context. Unbinding first makes every switch a real one.
    """
    lib = _egl_library()
    if lib is None:
        return
    display = lib.eglGetCurrentDisplay()
    if display and not lib.eglMakeCurrent(display, None, None, None):
        raise ContextError("eglMakeCurrent(EGL_NO_CONTEXT) failed while switching GL contexts")


# glcontext's variables, which override the keywords in its own EGL wrapper (and so here).
_GLCONTEXT_VARIABLES = (("device_index", "GLCONTEXT_DEVICE_INDEX", int), ("glversion", "GLCONTEXT_GLVERSION", int),
                        ("libgl", "GLCONTEXT_LINUX_LIBGL", str), ("libegl", "GLCONTEXT_LINUX_LIBEGL", str))


def _create_egl(device: int | None) -> moderngl.Context:
    """An EGL context on `device` (glcontext's device_index; its default is device 0).

    glcontext.egl's loader is made as moderngl.create_context(backend="egl") makes it through
    glcontext's wrapper, less the wrapper's find_library calls: find_library runs ldconfig in
    a subprocess each, and ctypes.util imports subprocess and tempfile (a cold start's
    milliseconds). The libraries are the sonames find_library gives on Linux, where they
    load; find_library is asked only for one that does not.
    """
    _release_current_egl()
    settings = {"mode": "standalone", "glversion": REQUIRED_GL, "device_index": device}
    for key, soname, name in (("libgl", "libGL.so.1", "GL"), ("libegl", "libEGL.so.1", "EGL")):
        try:
            ctypes.CDLL(soname)
            settings[key] = soname
        except OSError:
            from ctypes.util import find_library

            settings[key] = find_library(name)
    for key, variable, kind in _GLCONTEXT_VARIABLES:
        value = os.environ.get(variable, settings[key])
        if value:
            settings[key] = kind(value)
    from glcontext import egl

    # glcontext picks the display with eglQueryDevicesEXT/EGL_PLATFORM_DEVICE_EXT, so
    # no X server or DISPLAY is involved.
    loader = egl.create_context(**{key: value for key, value in settings.items() if value is not None})
    return moderngl.create_context(require=REQUIRED_GL, standalone=True, context=loader)


# ------------------------------------------------------------------------ OSMesa
# OSMesa is the fallback for systems without a working EGL. Mesa 25.1 removed it,
# so newer distributions have no libOSMesa; there EGL (with llvmpipe on the CPU)
# is the headless path.

# The sonames of Mesa >= 10 and older (the dynamic linker searches its cache and paths for
# them), then whatever find_library finds: it runs ldconfig in a subprocess, so only when
# OSMesa is asked for and neither soname loads (not at import: a cold start paid 5 ms for it).
_OSMESA_SONAMES = ("libOSMesa.so.8", "libOSMesa.so.6")
_osmesa_lib: ctypes.CDLL | None = None


def _osmesa_library() -> ctypes.CDLL:
    """Load libOSMesa once per process; OSError lists every name tried and why it failed."""
    global _osmesa_lib
    if _osmesa_lib is not None:
        return _osmesa_lib
    failures = []
    for name in _osmesa_candidates():
        try:
            lib = ctypes.CDLL(name)
        except OSError as exc:
            failures.append(str(exc))
            continue
        if not hasattr(lib, "OSMesaCreateContextAttribs"):
            # OSMesa before Mesa 11.2 cannot make core-profile contexts.
            failures.append(f"{name}: no OSMesaCreateContextAttribs (OSMesa older than Mesa 11.2)")
            continue
        lib.OSMesaCreateContextAttribs.restype = ctypes.c_void_p
        lib.OSMesaCreateContextAttribs.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
        lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
        lib.OSMesaMakeCurrent.argtypes = [
            ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_int,
        ]
        lib.OSMesaGetProcAddress.restype = ctypes.c_void_p
        lib.OSMesaGetProcAddress.argtypes = [ctypes.c_char_p]
        lib.OSMesaGetCurrentContext.restype = ctypes.c_void_p
        lib.OSMesaGetCurrentContext.argtypes = []
        lib.OSMesaDestroyContext.restype = None
        lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
        _declare_osmesa_queries(lib)
        _osmesa_lib = lib
        return lib
    raise OSError("could not load libOSMesa: " + "; ".join(failures or ["no library name found"]))


def _declare_osmesa_queries(lib: ctypes.CDLL) -> None:
    """The two calls that read what is current: the context, and the buffer it draws into."""
    lib.OSMesaGetCurrentContext.restype = ctypes.c_void_p
    lib.OSMesaGetCurrentContext.argtypes = []
    lib.OSMesaGetColorBuffer.restype = ctypes.c_ubyte
    lib.OSMesaGetColorBuffer.argtypes = [ctypes.c_void_p] + [ctypes.POINTER(ctypes.c_int)] * 3 + [
        ctypes.POINTER(ctypes.c_void_p)]
    lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
    lib.OSMesaMakeCurrent.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_int]


_osmesa_loaded: ctypes.CDLL | None = None      # libOSMesa as some code of the process loaded it


class _PhdrInfo(ctypes.Structure):
    """The head of glibc's struct dl_phdr_info, up to dlpi_adds (the count of loads so far)."""
    _fields_ = [("addr", ctypes.c_void_p), ("name", ctypes.c_char_p), ("phdr", ctypes.c_void_p),
                ("phnum", ctypes.c_uint16), ("adds", ctypes.c_ulonglong)]


_PHDR_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(_PhdrInfo), ctypes.c_size_t, ctypes.c_void_p)
_loads = [-1, None, None]       # [dlpi_adds when libOSMesa was last found missing, callback, libc]


def _load_count() -> int:
    """How many objects the dynamic linker has loaded so far (glibc's dlpi_adds; -2 where it is not
    available): it changes whenever a library is loaded, so a probe need not be repeated until then."""
    if _loads[1] is None:
        found = [-2]

        def first(info, size, data):
            if size >= ctypes.sizeof(_PhdrInfo):
                found[0] = info.contents.adds
            return 1                                  # the first object is enough: stop

        libc = ctypes.CDLL(None)
        if not hasattr(libc, "dl_iterate_phdr"):
            _loads[1:] = [lambda: -2, None]
        else:
            libc.dl_iterate_phdr.argtypes = [_PHDR_CALLBACK, ctypes.c_void_p]
            callback = _PHDR_CALLBACK(first)

            def count() -> int:
                libc.dl_iterate_phdr(callback, None)
                return found[0]
            _loads[1:] = [count, callback]
    return _loads[1]()


def _loaded_osmesa() -> ctypes.CDLL | None:
    """libOSMesa if the process has loaded it (ours, or a caller's such as PyOpenGL's), without
    loading it: only then can an OSMesa context be current. Asked before every frame, so the
    costly probe (dlopen with RTLD_NOLOAD searches the library path) runs again only after the
    dynamic linker has loaded something since it last found nothing."""
    global _osmesa_loaded
    if _osmesa_lib is not None:
        return _osmesa_lib
    if _osmesa_loaded is None:
        count = _load_count()
        if count == _loads[0] and count != -2:
            return None
        for name in _OSMESA_SONAMES:
            try:
                lib = ctypes.CDLL(name, mode=os.RTLD_NOLOAD)
            except OSError:
                continue
            if hasattr(lib, "OSMesaGetColorBuffer"):
                _declare_osmesa_queries(lib)
                _osmesa_loaded = lib
                return lib
        _loads[0] = count
    return _osmesa_loaded


def _osmesa_candidates():
    """The library names to try, in order; find_library's only after the sonames."""
    yield from _OSMESA_SONAMES
    from ctypes.util import find_library       # here only: it imports subprocess (ms)

    found = find_library("OSMesa")
    if found and found not in _OSMESA_SONAMES:
        yield found


class _OSMesaLoader:
    """The glcontext-style object ModernGL drives: load_opengl_function, enter, exit, release.

    Owns the native OSMesa context and the colour buffer it is bound to.
    """

    def __init__(self) -> None:
        self._lib = _osmesa_library()
        attribs = (ctypes.c_int * 13)(
            _OSMESA_FORMAT, _GL_RGBA,
            _OSMESA_DEPTH_BITS, 24,
            _OSMESA_STENCIL_BITS, 8,
            _OSMESA_PROFILE, _OSMESA_CORE_PROFILE,
            _OSMESA_CONTEXT_MAJOR_VERSION, 3,
            _OSMESA_CONTEXT_MINOR_VERSION, 3,
            0,
        )
        self._handle = self._lib.OSMesaCreateContextAttribs(attribs, None)
        if not self._handle:
            raise OSError("OSMesaCreateContextAttribs returned NULL for an OpenGL 3.3 core profile")
        size = _OSMESA_BUFFER_SIZE
        self._buffer = ctypes.create_string_buffer(size * size * 4)
        try:
            self.__enter__()
        except BaseException:
            self.release()
            raise

    def load_opengl_function(self, name: str) -> int:
        return self._lib.OSMesaGetProcAddress(name.encode("ascii")) or 0

    def __enter__(self) -> None:
        if not self._handle:
            raise ContextError("the OSMesa context was released")
        _release_current_egl()
        size = _OSMESA_BUFFER_SIZE
        if not self._lib.OSMesaMakeCurrent(self._handle, self._buffer, _GL_UNSIGNED_BYTE, size, size):
            raise ContextError("OSMesaMakeCurrent failed")

    def __exit__(self, *exc_info) -> None:
        # Switching is explicit (GLContext.make_current); there is no previous
        # context to restore that OSMesa could know about.
        return None

    def release_current(self) -> None:
        """Unbind this context from the calling thread if it is current here. OSMesa lets one
        context be current on several threads at once, and a thread that later binds another
        context flushes this one under the feet of the thread drawing with it (a segfault)."""
        if self._handle and self._lib.OSMesaGetCurrentContext() == self._handle:
            self._lib.OSMesaMakeCurrent(None, None, _GL_UNSIGNED_BYTE, 0, 0)

    def release(self) -> None:
        if self._handle:
            self._lib.OSMesaDestroyContext(self._handle)
            self._handle = None


def _create_osmesa() -> tuple[moderngl.Context, _OSMesaLoader]:
    loader = _OSMesaLoader()
    try:
        # standalone=True: like EGL, no default framebuffer is wrapped (we use FBOs).
        ctx = moderngl.create_context(require=REQUIRED_GL, standalone=True, context=loader)
    except BaseException:
        loader.release()
        raise
    return ctx, loader


# ------------------------------------------------------- the caller's context
# Whatever context the calling thread had current before a renderer call (the caller's own
# ModernGL context, inside its `with ctx:` block or not) is current again after it, as
# ModernGL's own `with ctx:` leaves it: the renderer binds its context for a call and rebinds
# the caller's when it lets go.

@dataclass(frozen=True)
class _Binding:
    """A context current on a thread: EGL's (display, draw, read, context) or OSMesa's (context,
    colour buffer, width, height); `restore()` makes it current again."""
    api: str                  # "egl" | "osmesa"
    handles: tuple

    def restore(self) -> None:
        if self.api == "egl":
            lib = _egl_library()
            if lib is not None:
                lib.eglMakeCurrent(*self.handles)
            return
        lib = _loaded_osmesa()
        if lib is not None:
            handle, buffer, width, height = self.handles
            lib.OSMesaMakeCurrent(handle, buffer, _GL_UNSIGNED_BYTE, width, height)


# The native handles of every live GLContext: a context of ours current on the thread is not
# the caller's (its owner makes it current when it needs it, and may release it at any time).
_live_handles: set[int] = set()


def _current_binding() -> _Binding | None:
    """The caller's context current on this thread (none, or one of ours: None)."""
    lib = _egl_library()
    if lib is not None:
        context = lib.eglGetCurrentContext()
        if context:
            if context in _live_handles:
                return None
            return _Binding("egl", (lib.eglGetCurrentDisplay(), lib.eglGetCurrentSurface(_EGL_DRAW),
                                    lib.eglGetCurrentSurface(_EGL_READ), context))
    osmesa = _loaded_osmesa()
    if osmesa is not None:
        handle = osmesa.OSMesaGetCurrentContext()
        if handle and handle not in _live_handles:
            width, height, depth = ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
            buffer = ctypes.c_void_p()
            if osmesa.OSMesaGetColorBuffer(handle, ctypes.byref(width), ctypes.byref(height), ctypes.byref(depth),
                                           ctypes.byref(buffer)):
                return _Binding("osmesa", (handle, buffer.value, width.value, height.value))
    return None


# ----------------------------------------------------------------------- public


class GLContext:
    """One headless OpenGL context: the ModernGL `ctx`, its `info`, and its native handle.

    Several may live in one process (an EGL and an OSMesa one included), but only
    one is current on a thread at a time: call make_current() before using `ctx`
    whenever another GLContext may have been used or created since. An EGL context is
    current on at most one thread: release_current() on one thread before make_current()
    on another (make_current raises ContextError otherwise). In a fork() child of a process
    that used GL, every method that touches GL raises ContextError.
    """

    def __init__(self, ctx: moderngl.Context, info: ContextInfo, osmesa: _OSMesaLoader | None = None):
        self.ctx = ctx
        self.info = info
        self._osmesa = osmesa
        # The EGL handle, so release() can unbind it: EGL defers destroying a
        # context that is still current.
        self._egl_handle = _current_egl_context() if osmesa is None else None
        # What glcontext binds (display, draw and read surfaces, context), as it left them
        # current: make_current binds them itself, one EGL call instead of glcontext's enter
        # and a check after it (every frame).
        self._egl_binding = None
        if self._egl_handle is not None:
            lib = _egl_library()
            self._egl_binding = (lib, lib.eglGetCurrentDisplay(), lib.eglGetCurrentSurface(_EGL_DRAW),
                                 lib.eglGetCurrentSurface(_EGL_READ), self._egl_handle)
        self._released = False
        # The caller's context that was current when this one was made current: made current
        # again by release_current() and release().
        self._restore_to: _Binding | None = None
        self._handles = {h for h in (self._egl_handle, osmesa._handle if osmesa is not None else None) if h}
        _live_handles.update(self._handles)

    @property
    def released(self) -> bool:
        return self._released

    def make_current(self) -> None:
        """Make this context current on the calling thread (unbinding any other first); the
        context current before is remembered, and made current again by release_current()."""
        if self._released:
            raise ContextError(f"make_current: the {self.info.backend} context was released")
        check_not_forked("make_current")
        previous = _current_binding()
        if previous is not None:
            self._restore_to = previous
        if self._egl_binding is None:
            self.ctx.__enter__()                 # OSMesa (its own enter unbinds EGL)
            return
        lib, display, draw, read, handle = self._egl_binding
        if lib.eglGetCurrentContext() == handle:
            # EGL skips eglMakeCurrent of the context it takes to be current, though an OSMesa
            # context may hold the GL dispatch since (see _release_current_egl): unbind it first.
            # Binding over any other context is a real switch already.
            lib.eglMakeCurrent(display, None, None, None)
        # An EGL context can be current on one thread only: eglMakeCurrent of a context still
        # current elsewhere fails (EGL_BAD_ACCESS), and every GL call that followed would go
        # nowhere and the frame would be garbage.
        if not lib.eglMakeCurrent(display, draw, read, handle):
            raise ContextError("make_current: the EGL context is current on another thread; "
                               "call release_current() on that thread first")

    def release_current(self) -> None:
        """Unbind this context from the calling thread if it is current here, so that another
        thread can make it current (EGL allows a context to be current on one thread only, and
        OSMesa crashes when one is current on two)."""
        if self._released or _forked_after_gl:
            return
        if self._egl_binding is not None:
            lib, display, _, _, handle = self._egl_binding
            if lib.eglGetCurrentContext() == handle:
                previous = self._restore_to
                # Binding the caller's EGL context releases this one: one switch, not two.
                if previous is not None and previous.api == "egl" and lib.eglMakeCurrent(*previous.handles):
                    self._restore_to = None
                    return
                if not lib.eglMakeCurrent(display, None, None, None):
                    raise ContextError("eglMakeCurrent(EGL_NO_CONTEXT) failed while releasing the context")
        if self._osmesa is not None:
            self._osmesa.release_current()
        self._restore()

    def _restore(self) -> None:
        """Make the caller's context current again, if one was current before this one."""
        previous, self._restore_to = self._restore_to, None
        if previous is not None:
            previous.restore()

    def proc_address(self, name: str) -> int:
        """Address of GL entry point `name` in this context (0 if absent), for the few calls
        ModernGL does not wrap (glClipControl, float depth storage)."""
        if self._osmesa is not None:
            return self._osmesa.load_opengl_function(name)
        lib = _egl_library()
        if lib is None:
            return 0
        lib.eglGetProcAddress.restype = ctypes.c_void_p
        lib.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        return lib.eglGetProcAddress(name.encode("ascii")) or 0

    def release(self) -> None:
        """Release the ModernGL context, every GL object made on it, and the native context.

        Idempotent. Does not make this context current, so a context current on
        this thread stays current unless it is the one released.
        """
        if self._released:
            return
        self._released = True
        if _forked_after_gl:
            return     # the native context belongs to the parent; touching it here would hang
        egl_was_current = self._egl_handle is not None and _current_egl_context() == self._egl_handle
        _live_handles.difference_update(self._handles)
        try:
            self.ctx.release()  # calls the glcontext/OSMesa loader's release()
        finally:
            if self._osmesa is not None:
                self._osmesa.release()  # no-op when ModernGL already called it
            if egl_was_current:
                _release_current_egl()
            self._restore()

    def __enter__(self) -> GLContext:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.release()

    def __repr__(self) -> str:
        state = "released" if self._released else "live"
        return f"<GLContext {self.info.backend} {self.info.renderer!r} {state}>"


class BackendNameError(ContextError, ValueError):
    """An unknown name in RENDERER_GL_BACKEND: the user's input (the command exits 2 with one
    line), and still a ValueError like an unknown `backend` argument."""


def _resolve_backend(backend: str | None) -> str:
    source = "backend"
    if backend is None:
        env = os.environ.get(ENV_VAR, "").strip()
        if not env:
            return "auto"
        backend, source = env, ENV_VAR
    if not isinstance(backend, str):
        raise TypeError(f"backend: expected a str or None, got {type(backend).__name__} {backend!r}")
    name = backend.strip().lower()
    choices = ("auto",) + BACKENDS
    if name not in choices:
        listed = ", ".join(map(repr, choices))
        message = f"{source}: unknown GL backend {backend[:40]!r}; choose one of {listed}"
        # The environment is the user's input to the command (exit 2); an argument is the caller's.
        raise BackendNameError(message) if source == ENV_VAR else ValueError(message)
    return name


def _check_device(device: int | None) -> int | None:
    if device is None:
        return None
    if isinstance(device, bool) or not isinstance(device, int):
        raise TypeError(
            f"device: expected an int EGL device index or None, got {type(device).__name__} {device!r}"
        )
    if device < 0:
        raise ValueError(f"device: must be >= 0, got {device}")
    env = os.environ.get("GLCONTEXT_DEVICE_INDEX")
    if env and env.strip() != str(device):
        # glcontext lets this variable override the keyword; refuse the contradiction.
        raise ValueError(f"device: {device} contradicts GLCONTEXT_DEVICE_INDEX={env}")
    return device


def _info_of(ctx: moderngl.Context, backend: str, device: int | None) -> ContextInfo:
    info = ctx.info
    renderer = str(info["GL_RENDERER"])
    return ContextInfo(
        backend=backend,
        vendor=str(info["GL_VENDOR"]),
        renderer=renderer,
        version=str(info["GL_VERSION"]),
        max_samples=int(ctx.max_samples),
        software=is_software_renderer(renderer),
        device=device,
    )


def _create_one(backend: str, device: int | None, require_gpu: bool) -> GLContext:
    global _gl_initialised
    check_not_forked("create_context")
    _gl_initialised = True     # set before trying: a failed attempt may already have started driver threads
    if backend == "egl":
        ctx, loader = _create_egl(device), None
    else:
        ctx, loader = _create_osmesa()
    try:
        info = _info_of(ctx, backend, device if backend == "egl" else None)
    except BaseException:
        ctx.release()
        if loader is not None:
            loader.release()
        raise
    gl = GLContext(ctx, info, osmesa=loader)
    try:
        profile = int(ctx.info.get("GL_CONTEXT_PROFILE_MASK", 0))
        if ctx.version_code < REQUIRED_GL or not profile & _GL_CONTEXT_CORE_PROFILE_BIT:
            raise ContextError(
                f"got GL_VERSION {info.version!r} (profile mask {profile:#x}), need OpenGL 3.3 core"
            )
        if require_gpu and info.software:
            raise ContextError(
                f"GL_RENDERER {info.renderer!r} is a software rasterizer and a GPU was required (require_gpu)"
            )
    except BaseException:
        gl.release()
        raise
    return gl


def create_context(
    backend: str | None = None, device: int | None = None, require_gpu: bool = False
) -> GLContext:
    """Create a headless OpenGL >= 3.3 core context and make it current (the context current
    before, if any, is made current again by the new one's release_current() or release()).

    backend: "auto" (EGL, then OSMesa), "egl" or "osmesa"; None reads the environment
        variable RENDERER_GL_BACKEND and defaults to "auto".
    device: EGL device index (eglQueryDevicesEXT order) for machines with several
        GPUs; None is glcontext's default (device 0). With a device, "auto" tries EGL
        only, since OSMesa would silently render on the CPU instead.
    require_gpu: raise ContextError instead of returning a software rasterizer.
    Raises ValueError/TypeError for bad arguments, ContextError naming every backend
    tried, its message and the Debian packages that provide it when none works.
    """
    check_not_forked("create_context")
    name = _resolve_backend(backend)
    device = _check_device(device)
    if name == "osmesa" and device is not None:
        raise ValueError(f"device: OSMesa has no devices (device applies to backend 'egl'), got {device}")
    candidates = BACKENDS if name == "auto" else (name,)
    failures: list[str] = []
    previous = _current_binding()         # the caller's: current again when the new one lets go
    for candidate in candidates:
        if candidate == "osmesa" and device is not None:
            failures.append(f"osmesa: not tried, device={device} asks for an EGL device")
            continue
        try:
            gl = _create_one(candidate, device, require_gpu)
        except ContextError as exc:
            failures.append(f"{candidate}: {exc}")
        except Exception as exc:  # whatever the native layers raise; reported, not swallowed
            message = str(exc).strip() or type(exc).__name__
            failures.append(f"{candidate}: [{_PACKAGES[candidate]}] {message}")
        else:
            gl._restore_to = previous
            return gl
    if previous is not None:
        previous.restore()
    what = "an OpenGL 3.3 core context on a GPU" if require_gpu else "an OpenGL 3.3 core context"
    fix = " or ".join(_SHORT_PACKAGES[c] for c in candidates if not (c == "osmesa" and device is not None))
    raise ContextError(
        f"could not create {what} (backend={name!r}; Debian packages: {fix}); tried:\n  " + "\n  ".join(failures)
    )


def available_backends() -> list[str]:
    """The backends that can create a 3.3 core context here, in "auto" order (creates and releases each)."""
    check_not_forked("available_backends")
    found = []
    for backend in BACKENDS:
        try:
            _create_one(backend, None, False).release()
        except Exception:  # noqa: BLE001 - a backend that fails is simply not available
            continue
        found.append(backend)
    return found

"""Threads, fork and the bounded pool behind renderer.render().

renderer.render() from several threads gives exactly the single-threaded frames; a Renderer
used by two threads at once raises; threads may take turns on one Renderer; the pool keeps at
most POOL_SIZE Renderers and closes what it drops; any GL use in a fork() child of a process
that used GL raises ContextError at once (each child is killed after a timeout, so no test hangs).
"""
from __future__ import annotations

import multiprocessing
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import renderer
from renderer import pool
from renderer.errors import ContextError, RendererError
from renderer.pipeline import Renderer
from renderer.prepare import prepare_frame
from renderer.scene import as_scene

SPHERE = {"objects": [{"mesh": "sphere", "material": "red"}, {"mesh": "cube", "translate": [1.5, 0, -1]}],
          "materials": {"red": {"diffuse": [0.9, 0.2, 0.1]}},
          "lights": [{"type": "point", "position": [2, 3, 5]}]}
TEAPOT = {"objects": [{"bezier": "teapot", "subdivisions": 6, "rotate": [30, 0, 1, 0]}],
          "camera": {"eye": [0, 3, 8], "target": [0, 0.5, 0]},
          "lights": [{"type": "directional", "direction": [-1, -1, -1]}]}
CHILD_TIMEOUT_S = 60       # a fork child that hangs is killed: the test fails instead of hanging


def fresh_frame(gl_factory, scene, width, height, backend):
    with gl_factory.new_renderer(backend, width, height) as fresh:
        return fresh.render(scene).color


def test_render_from_four_threads_is_exact(renderer_for, backend, gl_factory):
    """4 threads x 100 frames through renderer.render(), two scenes and two sizes (one size shared
    by all threads): every frame equals a fresh single-threaded render, and nothing raises."""
    renderer_for(48, 36)                          # skips (or fails in CI) without the backend
    jobs = [(SPHERE, 48, 36), (TEAPOT, 48, 36), (SPHERE, 40, 30), (TEAPOT, 40, 30)]
    expected = [fresh_frame(gl_factory, scene, w, h, backend) for scene, w, h in jobs]
    wrong, errors = [], []

    def worker(offset):
        for i in range(100):
            job = (offset + i) % 4 if i % 2 else (offset + i) % 2   # every other frame at 48x36
            scene, w, h = jobs[job]
            try:
                frame = renderer.render(scene, w, h, backend=backend)
                if not np.array_equal(frame.color, expected[job]):
                    wrong.append(job)
            except Exception as error:     # noqa: BLE001 - collected and asserted below
                errors.append(repr(error))

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and wrong == [], (errors[:3], len(wrong))


def test_threads_take_turns_on_one_renderer(renderer_for):
    """A Renderer releases its context after every frame, so another thread can render with it
    next (an EGL context current on the first thread would make the second draw nothing)."""
    r = renderer_for(40, 30)
    expected = r.render(SPHERE).color
    results = []
    for _ in range(3):
        t = threading.Thread(target=lambda: results.append(r.render(SPHERE).color))
        t.start()
        t.join()
    results.append(r.render(SPHERE).color)
    assert all(np.array_equal(color, expected) for color in results)


def test_concurrent_use_of_one_renderer_raises(renderer_for, monkeypatch):
    """While one thread is inside render(), another thread's render, render_prepared or close
    raises RuntimeError; the first frame is unaffected."""
    r = renderer_for(40, 30)
    expected = r.render(SPHERE).color
    inside, go_on = threading.Event(), threading.Event()
    draw = r.backend._render

    def slow_draw(prepared, names, *rest):
        inside.set()
        go_on.wait(30)
        return draw(prepared, names, *rest)

    monkeypatch.setattr(r.backend, "_render", slow_draw)
    result = {}
    first = threading.Thread(target=lambda: result.setdefault("color", r.render(SPHERE).color))
    first.start()
    assert inside.wait(30)
    prepared = prepare_frame(as_scene(SPHERE), 40, 30)
    for call in (lambda: r.render(SPHERE), lambda: r.render_prepared(prepared), r.close):
        with pytest.raises(RuntimeError, match="in use by another thread.*one thread at a time"):
            call()
    go_on.set()
    first.join()
    monkeypatch.undo()
    assert np.array_equal(result["color"], expected)
    assert np.array_equal(r.render(SPHERE).color, expected)     # still usable


def test_make_current_on_a_second_thread_raises_instead_of_drawing_nothing(gl_factory):
    """An EGL context still current on one thread cannot be made current on another: glcontext
    ignores the failure, so GLContext.make_current checks and raises ContextError."""
    gl = gl_factory.context("egl")
    try:
        gl.make_current()
        outcome = []

        def other():
            try:
                gl.make_current()
                outcome.append("made current")
            except ContextError as error:
                outcome.append(str(error))

        t = threading.Thread(target=other)
        t.start()
        t.join()
        assert "current on another thread" in outcome[0]
        gl.release_current()                       # after which the other thread may take it
        t = threading.Thread(target=lambda: (gl.make_current(), gl.release_current(), outcome.append("ok")))
        t.start()
        t.join()
        assert outcome[-1] == "ok"
    finally:
        gl.make_current()                          # for the factory's GL error check


# --------------------------------------------------------------------------- the pool

class _Fake:
    """Stands in for a Renderer in pool tests: records close() and the calls made."""

    def __init__(self, width, height, backend, samples):
        self.key, self.closed, self.frames = (width, height), False, 0

    def render(self, scene, shading=None, outputs=None, strict=False):
        assert not self.closed
        self.frames += 1
        return self.key

    def close(self):
        self.closed = True


def test_pool_is_bounded_and_closes_what_it_drops():
    made = []
    p = pool.RendererPool(capacity=3, factory=lambda *args: made.append(_Fake(*args)) or made[-1])
    for size in [(10, 10), (20, 20), (10, 10), (30, 30), (40, 40), (10, 10)]:
        assert p.render(None, *size) == size
        assert len(p) <= 3
    # (20, 20) was the least recently used when (40, 40) came: only it was closed
    assert [(r.key, r.closed) for r in made] == [((10, 10), False), ((20, 20), True),
                                                  ((30, 30), False), ((40, 40), False)]
    assert made[0].frames == 3
    p.close()
    assert all(r.closed for r in made) and len(p) == 0


def test_pool_never_keeps_a_renderer_whose_creation_failed():
    attempts = []

    def factory(*args):
        attempts.append(args)
        if len(attempts) == 1:
            raise ContextError("no context this time")
        return _Fake(*args)

    p = pool.RendererPool(factory=factory)
    with pytest.raises(ContextError):
        p.render(None, 10, 10)
    assert len(p) == 0
    assert p.render(None, 10, 10) == (10, 10) and len(attempts) == 2


def test_pool_drops_a_renderer_that_failed_but_keeps_it_for_bad_input():
    made = []

    class Broken(_Fake):
        def render(self, scene, shading=None, outputs=None, strict=False):
            if scene == "bad input":
                raise RendererError("objects: bad")
            raise MemoryError("the GPU ran out")

    p = pool.RendererPool(factory=lambda *args: made.append(Broken(*args)) or made[-1])
    with pytest.raises(RendererError):
        p.render("bad input", 10, 10)
    assert len(p) == 1 and not made[0].closed
    with pytest.raises(MemoryError):
        p.render("anything", 10, 10)
    assert len(p) == 0 and made[0].closed


def test_render_rejects_an_impossible_size_and_caches_nothing(renderer_for, backend):
    renderer_for(8, 8)
    before = len(pool.default_pool)
    with pytest.raises(RendererError, match="exceeds"):
        renderer.render(SPHERE, 100000, 10, backend=backend)
    assert len(pool.default_pool) == before


def test_many_sizes_keep_at_most_pool_size_contexts(renderer_for, backend):
    """30 distinct sizes through renderer.render(): at most POOL_SIZE Renderers stay open, and
    every Renderer the pool dropped was closed and its context released."""
    renderer_for(8, 8)
    made = []
    real = pool.RendererPool._create

    def recording(self, *args):
        made.append(real(self, *args))
        return made[-1]

    pool.RendererPool._create = recording
    try:
        for i in range(30):
            renderer.render(SPHERE, 20 + i, 15 + i, backend=backend)
    finally:
        pool.RendererPool._create = real
    held = [entry.renderer for entry in pool.default_pool._entries.values()]
    assert len(made) == 30 and len(held) <= pool.POOL_SIZE
    assert all(held[-k] is made[-k] for k in range(1, len(held) + 1))   # the most recent ones
    for r in made:
        assert (r.backend._closed and r.backend._gl.released) == all(r is not h for h in held)


def test_pool_closes_its_renderers_at_exit(tmp_path, renderer_for, backend):
    """In a fresh interpreter the pooled Renderers are closed by the atexit hook (a checker
    registered before renderer.pool is imported runs after that hook)."""
    renderer_for(8, 8)
    script = textwrap.dedent(f"""
        import atexit, sys
        made = []
        def check():
            print("closed:", [r.backend._closed and r.backend._gl.released for r in made], flush=True)
        atexit.register(check)
        import renderer
        from renderer import pool
        real = pool.RendererPool._create
        pool.RendererPool._create = lambda self, *a: made.append(real(self, *a)) or made[-1]
        renderer.render({SPHERE!r}, 16, 12, backend={backend!r})
        renderer.render({SPHERE!r}, 20, 15, backend={backend!r})
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "closed: [True, True]"


# --------------------------------------------------------------------------- fork

def _in_child(kind, backend, queue):
    start = time.perf_counter()
    try:
        if kind == "render":                # the pool's renderer (created in the parent)
            renderer.render(SPHERE, 24, 18, backend=backend)
        elif kind == "renderer":            # a Renderer the parent made
            _PARENT_RENDERER[0].render(SPHERE)
        elif kind == "new":                 # a new context in the child
            Renderer(24, 18, backend=backend)
        outcome = "no error"
    except ContextError as error:
        outcome = str(error)
    except Exception as error:  # noqa: BLE001 - reported to the parent
        outcome = f"{type(error).__name__}: {error}"
    queue.put((outcome, time.perf_counter() - start))


_PARENT_RENDERER: list = []


def _run_forked(kind, backend):
    """(message, seconds) from a fork child doing `kind`; fails if the child hangs."""
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_in_child, args=(kind, backend, queue), daemon=True)
    child.start()
    child.join(CHILD_TIMEOUT_S)
    if child.is_alive():
        child.kill()
        child.join()
        pytest.fail(f"the fork child ({kind}) hung for {CHILD_TIMEOUT_S} s")
    return queue.get(timeout=10)


@pytest.mark.parametrize("kind", ["render", "renderer", "new"])
def test_gl_in_a_fork_child_raises_at_once(kind, renderer_for, backend):
    r = renderer_for(24, 18)
    renderer.render(SPHERE, 24, 18, backend=backend)        # the pool holds one too
    _PARENT_RENDERER[:] = [r]
    message, seconds = _run_forked(kind, backend)
    assert "forked" in message and '"spawn" or "forkserver"' in message, message
    assert seconds < 1.0, seconds


def test_fork_child_after_the_parent_closed_its_contexts_raises(renderer_for, backend):
    """Even when every context of the parent is closed, GL in a fork child would hang."""
    renderer_for(8, 8)                               # skips (or fails in CI) without the backend
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        import test_threads
        from renderer.pipeline import Renderer
        Renderer(8, 8, backend={backend!r}).close()
        print(test_threads._run_forked("new", {backend!r})[0])
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert "forked" in done.stdout and "spawn" in done.stdout, done.stdout


def test_fork_child_of_a_process_without_gl_renders(renderer_for, backend):
    """The guard does not refuse a child whose parent never created a context."""
    renderer_for(8, 8)
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        import test_threads
        print(test_threads._run_forked("new", {backend!r})[0])
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "no error", done.stdout


def _spawned_render(backend, queue):
    queue.put(renderer.render(SPHERE, 24, 18, backend=backend).color)


def test_spawn_workers_render_after_the_parent_used_gl(renderer_for, backend):
    """The start method the error recommends works: a spawn child renders the parent's frame."""
    expected = renderer_for(24, 18).render(SPHERE).color
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    child = context.Process(target=_spawned_render, args=(backend, queue), daemon=True)
    child.start()
    color = queue.get(timeout=120)
    child.join(30)
    assert np.array_equal(color, expected)


def test_a_released_context_is_current_nowhere(gl_factory, backend):
    """release_current unbinds on both backends: OSMesa lets one context be current on several
    threads, and a thread binding another context then flushed it under a drawing thread (segfault)."""
    from renderer import context

    gl = gl_factory.context(backend)
    gl.make_current()
    gl.release_current()
    if backend == "osmesa":
        assert context._osmesa_library().OSMesaGetCurrentContext() is None
    else:
        assert context._current_egl_context() in (None, 0)
    gl.make_current()                              # for the factory's GL error check

"""The thread-safe, bounded pool of Renderers behind `renderer.render()`.

At most POOL_SIZE Renderers (one GL context each), keyed by (width, height, backend, samples);
the least recently used one beyond that is closed, all are closed at exit, and a Renderer whose
creation failed is never kept. One lock per Renderer: threads asking for the same setup take
turns on it (a Renderer serves one thread at a time), different setups render in parallel.
"""
from __future__ import annotations

import atexit
import os
import threading
from collections import OrderedDict

from .context import ENV_VAR, check_not_forked
from .errors import RendererError

__all__ = ["POOL_SIZE", "RendererPool", "default_pool", "render"]

# Renderers kept alive: each is a GL context of a few MB plus its GPU buffers, so a handful
# covers the sizes a program alternates between without growing with every new size.
POOL_SIZE = 4


class _Entry:
    """One pooled Renderer and the lock a thread holds while rendering with it."""

    def __init__(self, renderer):
        self.renderer = renderer       # None once closed
        self.lock = threading.Lock()

    def close(self, wait: bool = True) -> None:
        """Close the Renderer once no thread renders with it (without waiting: only if idle)."""
        if not self.lock.acquire(blocking=wait):
            return
        try:
            self.close_locked()
        finally:
            self.lock.release()

    def close_locked(self) -> None:
        renderer, self.renderer = self.renderer, None
        if renderer is not None:
            renderer.close()


class RendererPool:
    """A least-recently-used set of at most `capacity` Renderers, safe to use from any thread."""

    def __init__(self, capacity: int = POOL_SIZE, factory=None):
        if capacity < 1:
            raise ValueError(f"capacity: must be >= 1, got {capacity!r}")
        self.capacity = capacity
        self._factory = factory        # (width, height, backend, samples) -> Renderer; None: pipeline.Renderer
        self._lock = threading.Lock()  # guards _entries only, never held while rendering
        self._entries: OrderedDict[tuple, _Entry] = OrderedDict()

    def __len__(self) -> int:
        return len(self._entries)

    def render(self, scene, width: int = 640, height: int = 480, *, backend: str | None = None,
               samples: int = 1, shading: str | None = None, outputs=None, strict: bool = False):
        """A Frame of `scene` from the pooled Renderer for this setup (created on first use)."""
        check_not_forked("renderer.render")
        key = (width, height, backend or os.environ.get(ENV_VAR, "auto"), samples)
        while True:
            entry = self._checkout(key, backend)
            with entry.lock:
                renderer = entry.renderer
                if renderer is None:           # dropped by another thread since checkout: retry
                    continue
                try:
                    return renderer.render(scene, shading=shading, outputs=outputs, strict=strict)
                except (RendererError, ValueError, TypeError):   # bad input: the Renderer is fine
                    raise
                except BaseException:          # anything else may have left it broken: drop it
                    self._forget(key, entry)
                    entry.close_locked()
                    raise

    def _checkout(self, key: tuple, backend: str | None) -> _Entry:
        """The entry for `key`, created if missing and marked most recently used; closes the
        least recently used entries beyond capacity (after the ones rendering with them finish)."""
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                width, height, _, samples = key
                # Created under the pool lock so two threads never make the same context twice;
                # if this raises nothing is stored.
                entry = _Entry(self._create(width, height, backend, samples))
                self._entries[key] = entry
            self._entries.move_to_end(key)
            dropped = []
            while len(self._entries) > self.capacity:
                dropped.append(self._entries.popitem(last=False)[1])
        for old in dropped:
            old.close()
        return entry

    def _create(self, width, height, backend, samples):
        if self._factory is not None:
            return self._factory(width, height, backend, samples)
        from .pipeline import Renderer

        return Renderer(width, height, backend=backend, samples=samples)

    def _forget(self, key: tuple, entry: _Entry) -> None:
        with self._lock:
            if self._entries.get(key) is entry:
                del self._entries[key]

    def close(self) -> None:
        """Close every pooled Renderer not in use right now (those in use are dropped: the
        process is exiting, or they are closed by their thread's next call)."""
        with self._lock:
            entries = list(self._entries.values())
            self._entries.clear()
        for entry in entries:
            entry.close(wait=False)

    def _reset_after_fork(self) -> None:
        # The parent's contexts cannot be used (or released) in a fork child, and a lock that
        # another parent thread held at the fork would stay held for ever: start empty.
        self._lock = threading.Lock()
        self._entries = OrderedDict()


default_pool = RendererPool()
atexit.register(default_pool.close)
os.register_at_fork(after_in_child=default_pool._reset_after_fork)


def render(scene, width: int = 640, height: int = 480, *, backend: str | None = None, samples: int = 1,
           shading: str | None = None, outputs=None, strict: bool = False):
    """One-call rendering, safe from any thread: a Scene, dict, shipped scene name ("teapot"), .toml
    or mesh file to a Frame (Renderer.render). Renderers come from `default_pool` (at most
    POOL_SIZE of them)."""
    return default_pool.render(scene, width, height, backend=backend, samples=samples,
                               shading=shading, outputs=outputs, strict=strict)

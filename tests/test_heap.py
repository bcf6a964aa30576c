"""renderer.heap: glibc's malloc thresholds fixed for a rendering process. The setting is
process-wide, so every test that makes it runs in a process of its own."""
from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import renderer.__main__
import renderer.cli
import renderer.heap
from renderer.heap import is_glibc, keep_freed_memory

REPO = Path(__file__).resolve().parent.parent


needs_glibc = pytest.mark.skipif(not is_glibc(), reason="the C library is not glibc")
# A process of its own: the default teapot at 160x120, three frames, then the page faults per frame
# of four more and a digest of the last one's pixels (JSON). argv[1]: "default" or "kept".
FRAMES = """import hashlib, json, resource, sys
from renderer.heap import keep_freed_memory
from renderer.pipeline import Renderer
from renderer.resources import default_scene_path
from renderer.scene import as_scene
if sys.argv[1] == "kept":
    assert keep_freed_memory()
scene = as_scene(default_scene_path())
with Renderer(160, 120) as renderer:
    for _ in range(3):
        renderer.render(scene)
    start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(4):
        color = renderer.render(scene).color
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start) / 4
print(json.dumps({"faults": faults, "digest": hashlib.blake2b(color.tobytes()).hexdigest()}))
"""


@needs_glibc
def test_keeping_freed_memory_takes_on_glibc_and_may_be_repeated():
    out = subprocess.run([sys.executable, "-c", "from renderer.heap import keep_freed_memory as k; print(k(), k())"],
                         check=True, capture_output=True, text=True).stdout
    assert out.split() == ["True", "True"]


def test_another_c_library_is_left_alone(monkeypatch):
    """Where confstr names no glibc, nothing is called and the answers are False."""
    import ctypes

    def no_call(*args, **kwargs):
        raise AssertionError("mallopt looked up on a C library that is not glibc")

    monkeypatch.setattr(ctypes, "CDLL", no_call)
    for answer in (None, "musl libc", ValueError("unrecognized configuration name"), AttributeError("confstr")):
        def confstr(name, answer=answer):
            if isinstance(answer, Exception):
                raise answer
            return answer

        monkeypatch.setattr(renderer.heap.os, "confstr", confstr)
        assert is_glibc() is False and keep_freed_memory() is False


@needs_glibc
def test_kept_memory_leaves_frames_without_page_faults_and_the_same_pixels(backend):
    """The default teapot at 160x120, the same Scene every frame, in two fresh processes: with
    glibc's defaults llvmpipe's per-draw buffers may be returned and faulted in each frame; kept,
    a frame faults next to nothing. The image is the same bytes either way."""
    runs = {setting: json.loads(subprocess.run([sys.executable, "-c", FRAMES, setting], cwd=REPO, check=True,
                                               capture_output=True, text=True,
                                               env={**os.environ, "RENDERER_GL_BACKEND": backend}).stdout)
            for setting in ("default", "kept")}
    assert runs["kept"]["faults"] < 20, runs           # the odd Python object, not a draw's buffers
    assert runs["kept"]["digest"] == runs["default"]["digest"]


@pytest.mark.parametrize("fails", [False, True])
def test_the_command_keeps_freed_memory_before_it_runs_and_freezes_its_objects_after(monkeypatch, fails):
    """`renderer` (renderer.__main__.run) fixes the thresholds first: its process is its own. When
    the command returns or raises, every object is frozen, so the collection at exit skips them."""
    calls = []

    def main():
        calls.append(("main", gc.isenabled(), gc.get_freeze_count()))
        if fails:
            raise RuntimeError("the command failed")
        return 0

    monkeypatch.setattr(renderer.heap, "keep_freed_memory", lambda: calls.append("heap") or True)
    monkeypatch.setattr(renderer.cli, "main", main)
    enabled = gc.isenabled()
    gc.unfreeze()
    try:
        if fails:
            with pytest.raises(RuntimeError):
                renderer.__main__.run()
        else:
            assert renderer.__main__.run() == 0
        frozen = gc.get_freeze_count()
    finally:
        gc.unfreeze()                            # this test's process goes on: undo what run() did
        if enabled:
            gc.enable()                          # run() turns the collector off for the command
    assert calls == ["heap", ("main", False, 0)]
    assert frozen > 1000

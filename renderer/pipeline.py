"""The pipeline a user calls: scene (Scene, dict or .toml path) -> PreparedFrame -> backend -> Frame.

A Renderer owns one backend, chosen by name (renderer.backends), and the scene-level caches:
meshes and tessellations by content (prepare.MeshCache) and the prepared frame of an unchanged
scene. Caches save work and never change a pixel: a frame is a function of (scene, size,
options) alone. Backends see PreparedFrames only.
"""
from __future__ import annotations

import os
from contextlib import nullcontext
from typing import Iterator, NamedTuple

from .backends import open_backend
from .context import ThreadGuard, forked_after_gl
from .errors import warn
from .frame import Frame
from .formats import is_mesh_file
from .framing import moved_camera, scene_of
from .inputs import file_stamp
from .outputs import resolve as outputs_of
from .prepare import (MeshCache, ObjectPlan, PreparedFrame, complete_scene, lens, prepare_frame, scene_plan,
                      world_corners)
from .scene import BUILTIN_BEZIERS, BUILTIN_MESHES, PBR_TEXTURES, Scene
from .views import cameras_of, with_camera


class LastFrame(NamedTuple):
    """What a Renderer keeps of its last frame: the scene, the key its files and options gave,
    the prepared frame, the scene plan and the files the scene reads."""
    scene: Scene
    key: tuple                 # (shading, materials, file stamps)
    prepared: PreparedFrame
    plan: tuple[ObjectPlan, ...]
    sources: list[str]         # file_sources(scene)

    def projection_for(self, scene: Scene):
        """The last frame's projection where `scene`'s camera has the same lens (an orbit, a
        batch's views), else None."""
        camera, last = scene.camera, self.scene.camera
        if camera is not None and last is not None and (camera is last or lens(camera) == lens(last)):
            return self.prepared.projection
        return None


class Renderer:
    """`with Renderer(640, 480) as r: frame = r.render(scene, outputs=("color", "depth"))`.

    backend: "auto" (EGL, then OSMesa; also $RENDERER_GL_BACKEND), "egl", "osmesa" or
    "reference" (the NumPy renderer). A Renderer serves one thread at a time, any thread: a call
    while another thread renders with it raises RuntimeError (renderer.render() is thread-safe).
    In a fork() child of a process that used GL every call raises ContextError: start workers
    with the "spawn" or "forkserver" method.
    """

    def __init__(self, width: int = 640, height: int = 480, backend: str | None = None, samples: int = 1,
                 device: int | None = None, require_gpu: bool = False):
        self.backend = open_backend(backend, width, height, samples=samples, device=device,
                                    require_gpu=require_gpu)
        self.width, self.height, self.samples = self.backend.width, self.backend.height, self.backend.samples
        self.mesh_cache = MeshCache()
        self._last: LastFrame | None = None
        self._guard = ThreadGuard("Renderer")
        self.closed = False

    @property
    def info(self):
        """The GL context's ContextInfo (gl backend), or None for the reference."""
        return getattr(self.backend, "info", None)

    def prepare(self, scene, *, shading: str | None = None, strict: bool = False) -> PreparedFrame:
        """The PreparedFrame of `scene` at this size. The last one is reused when the scene is
        equal to it (same materials, same mesh and patch files on disk) and shading is the same,
        so a repeated frame costs no Python geometry work. Its warnings are issued here
        (RendererWarning; SceneError where strict)."""
        with self._guard.use("prepare"):
            return _warned(self._prepare(scene_of(scene), shading), strict)

    def framed(self, scene, *, shading: str | None = None, eye=None, target=None, fovy=None) -> Scene:
        """The scene with the camera and lights it is rendered with at this size (a scene that
        sets none is framed and lit by default: prepare.complete_scene), with eye, target and fovy
        replaced where given: a framed camera given only an eye looks at the objects' box centre,
        near and far following the eye (as `renderer render model.obj --eye ...`)."""
        scene = scene_of(scene)
        with self._guard.use("framed"):
            complete = complete_scene(scene, self.width, self.height, self.mesh_cache, shading=shading)
            if eye is None and target is None and fovy is None:
                return complete
            corners = None
            if scene.camera is None:             # framed: overrides keep the box in view
                corners = world_corners(scene, scene_plan(scene, shading, self.mesh_cache), self.mesh_cache)
            from dataclasses import replace

            return replace(complete, camera=moved_camera(complete.camera, corners, eye=eye, target=target, fovy=fovy))

    def render(self, scene, *, shading: str | None = None, outputs=None, strict: bool = False) -> Frame:
        """Render a Scene, dict, shipped scene name, .toml or mesh file to a Frame holding
        `outputs` (default: colour). What could be drawn but not as given (a mesh file's missing
        texture, a scene nothing lights) is a RendererWarning, or where `strict` a SceneError."""
        names = outputs_of(outputs)
        guard = self._guard
        guard.acquire("render")
        try:
            scene = scene_of(scene)
            last = self._last
            if (last is not None and last.key[:2] == (shading, tuple(scene.materials.items()))
                    and (last.scene is scene or last.scene.objects == scene.objects)):
                # The last frame's objects and materials again (the same Scene, or only the camera
                # or the lights moved): the files are taken to be the last frame's, their stamps
                # are taken while this frame rasterizes, and the frame is kept only if they are
                # the last frame's; else it is drawn anew from a fresh prepare.
                same = last.scene is scene or (last.scene.camera == scene.camera and last.scene == scene)
                prepared = last.prepared if same else prepare_frame(
                    scene, self.width, self.height, shading=shading, cache=self.mesh_cache, plan=last.plan,
                    projection=last.projection_for(scene))
                _warned(prepared, strict)
                stamps = []
                frame = self.backend.render_prepared(prepared, names,
                                                     meanwhile=lambda: stamps.append(
                                                         stamps_of(last.sources, self.mesh_cache.named)))
                if stamps and stamps[0] is not None and stamps[0] == last.key[2]:
                    if not same:
                        self._last = LastFrame(scene, last.key, prepared, last.plan, last.sources)
                    return frame
            return self.backend.render_prepared(_warned(self._prepare(scene, shading), strict), names)
        finally:
            guard.release()

    def render_views(self, scene, cameras, *, shading: str | None = None, outputs=None,
                     strict: bool = False) -> Iterator[Frame]:
        """One Frame per camera (renderer.orbit makes them), lazily, in order; each equals
        render() of the scene with that camera, byte for byte. The scene is read and checked
        once; each view prepares only what depends on the camera (matrices, eye-space lights,
        culling) and takes meshes, tessellations and GPU buffers from this Renderer's caches.
        A view is prepared while the one before it rasterizes (one camera ahead); an error of
        view k + 1 is raised after view k has been yielded."""
        names = outputs_of(outputs)
        scene = scene_of(scene)
        views = enumerate(cameras_of(cameras))
        ahead: list = []                         # [prepared frame] or [exception] of the next view

        def prepare_next() -> None:
            try:
                index, camera = next(views)
                ahead.append(self._prepare(with_camera(scene, camera, f"cameras[{index}]"), shading))
            except StopIteration:
                pass
            except Exception as error:           # raised in its turn, after the view before it
                ahead.append(error)

        with self._guard.use("render_views"):
            prepare_next()
        while ahead:
            prepared = ahead.pop()
            if isinstance(prepared, Exception):
                raise prepared
            _warned(prepared, strict)
            # The guard is held per view, not across the yield: between views the caller may
            # use this Renderer for something else on the same thread.
            with self._guard.use("render_views"):
                # the next view is prepared while this one rasterizes (where the backend can overlap)
                frame = self.backend.render_prepared(prepared, names, meanwhile=prepare_next)
            yield frame

    def render_prepared(self, prepared: PreparedFrame, outputs=None) -> Frame:
        with self._guard.use("render_prepared"):
            return self.backend.render_prepared(prepared, outputs)

    def _prepare(self, scene: Scene, shading: str | None) -> PreparedFrame:
        materials = tuple(scene.materials.items())
        last = self._last
        # The scene of the last frame again: the files it reads are the same, so only their
        # stamps are taken again (every frame: a changed file makes the scene a new one).
        same_sources = last is not None and last.scene is scene and last.key[:2] == (shading, materials)
        sources = last.sources if same_sources else file_sources(scene)
        stamps = stamps_of(sources, self.mesh_cache.named)
        key = (shading, materials, stamps)
        # The key holds a copy of the materials: the one mutable part of a frozen Scene.
        same_files = stamps is not None and last is not None and last.key == key
        if same_files and (same_sources or last.scene == scene):
            return last.prepared
        # Only the camera or the lights differ (an orbit, a batch): the objects' camera-free
        # part (prepare.scene_plan) is the last frame's.
        plan = last.plan if same_files and last.scene.objects == scene.objects else \
            scene_plan(scene, shading, self.mesh_cache)
        prepared = prepare_frame(scene, self.width, self.height, shading=shading, cache=self.mesh_cache, plan=plan,
                                 projection=last.projection_for(scene) if last is not None else None)
        if stamps is not None:                   # the files its mesh files named, as they were read
            key = (shading, materials, as_read(stamps, self.mesh_cache.named))
        self._last = LastFrame(scene, key, prepared, plan, sources) if stamps is not None else None
        return prepared

    def close(self) -> None:
        """Release the backend (its context and GPU objects) and the caches. Idempotent. In a
        fork child it only lets go of the parent's objects (nothing there may touch GL)."""
        with self._guard.use("close") if not forked_after_gl() else nullcontext():
            self._last = None
            self.closed = True
            self.backend.close()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _warned(prepared: PreparedFrame, strict: bool) -> PreparedFrame:
    """The prepared frame, its warnings issued (errors where strict)."""
    for message in prepared.warnings:
        warn(message, strict, stacklevel=3)
    return prepared


_BUILTIN_SOURCES = frozenset(BUILTIN_MESHES + BUILTIN_BEZIERS)


def file_sources(scene: Scene) -> list[str]:
    """The paths of every mesh, patch, texture and environment file the scene reads (in-memory
    meshes, images and environments take part in == by content hash)."""
    textures = [getattr(m, key, None) for m in scene.materials.values() for key in ("texture",) + PBR_TEXTURES]
    return [source for source in [s for obj in scene.objects for s in (obj.mesh, obj.bezier)] + textures
            + [scene.environment] if isinstance(source, str) and source not in _BUILTIN_SOURCES]


def stamps_of(sources: list[str], named=None) -> tuple | None:
    """(path, mtime_ns, size) of each file; None if one is missing (prepare_frame then reports
    it). A changed file makes the scene a new one. For a mesh file, given named (MeshCache.named),
    the stamps now of the files it named when read (a material library, a texture, a buffer), or
    a marker equal to nothing where it has not been read at this stamp."""
    stamps = []
    for source in sources:
        try:
            stat = os.stat(source)
        except OSError:
            return None
        stamp = (source, stat.st_mtime_ns, stat.st_size)
        if named is not None and is_mesh_file(source):
            files = named.get(stamp)
            stamp += (object(),) if files is None else (tuple(file_stamp(path) for path, _ in files),)
        stamps.append(stamp)
    return tuple(stamps)


def as_read(stamps: tuple, named) -> tuple:
    """The stamps with each mesh file's marker of not yet read replaced by the stamps, as read, of
    the files it named (after a prepare read it): the next frame's stamps_of equals them only if
    none of those files changed since."""
    return tuple(s[:3] + (tuple(stamp for _, stamp in named[s[:3]]),)
                 if len(s) == 4 and type(s[3]) is object and s[:3] in named else s for s in stamps)

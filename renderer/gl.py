"""The only module that draws with ModernGL: context, framebuffers, buffers, programs.

A Renderer owns one context for its lifetime and caches GPU buffers by mesh content,
programs by shader variant, the prepared frame of an unchanged scene and the uniform values
each program holds, so a second frame re-uploads only what changed (docs/benchmarks.md).
Scene objects never hold GPU handles; close() releases everything and is idempotent.
"""
from __future__ import annotations

import ctypes
import os
from collections import OrderedDict

import numpy as np

from . import transforms
from .context import create_context
from .frame import Frame
from .prepare import MeshCache, PreparedFrame, prepare_frame
from .scene import BUILTIN_BEZIERS, BUILTIN_MESHES
from .scene_input import as_scene
from .shaders import build_program
from .errors import ContextError

SAMPLE_COUNTS = (1, 2, 4)
GPU_MESH_CAPACITY = 32      # meshes kept on the GPU; the least recently drawn beyond it are released

# GL enums for the two calls ModernGL does not wrap.
_GL_RENDERBUFFER = 0x8D41
_GL_DEPTH_COMPONENT32F = 0x8CAC
_GL_LOWER_LEFT = 0x8CA1
_GL_NEGATIVE_ONE_TO_ONE = 0x935E
_GL_ZERO_TO_ONE = 0x935F
_GL_PACK_INVERT_MESA = 0x8758   # GL_MESA_pack_invert: glReadPixels returns the top row first


class _RawGL:
    """glClipControl and float depth storage, resolved from the context's own loader."""

    def __init__(self, gl_context):
        def function(name, *argtypes):
            address = gl_context.proc_address(name)
            return ctypes.CFUNCTYPE(None, *argtypes)(address) if address else None
        self.clip_control = function("glClipControl", ctypes.c_uint, ctypes.c_uint)
        self.bind_renderbuffer = function("glBindRenderbuffer", ctypes.c_uint, ctypes.c_uint)
        self.renderbuffer_storage_multisample = function(
            "glRenderbufferStorageMultisample", ctypes.c_uint, ctypes.c_int, ctypes.c_uint, ctypes.c_int,
            ctypes.c_int)
        self.pixel_store = function("glPixelStorei", ctypes.c_uint, ctypes.c_int)

    def float_depth(self, renderbuffer, samples: int, width: int, height: int) -> None:
        """Re-specify a ModernGL depth renderbuffer as 32-bit float (reverse-Z needs the precision)."""
        self.bind_renderbuffer(_GL_RENDERBUFFER, renderbuffer.glo)
        self.renderbuffer_storage_multisample(_GL_RENDERBUFFER, samples, _GL_DEPTH_COMPONENT32F, width, height)
        self.bind_renderbuffer(_GL_RENDERBUFFER, 0)


class Renderer:
    """Headless renderer: `with Renderer(640, 480) as r: frame = r.render(scene)`."""

    def __init__(self, width: int = 640, height: int = 480, backend: str | None = None, samples: int = 1,
                 device: int | None = None, require_gpu: bool = False):
        for name, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: must be a positive integer, got {value!r}")
        if samples not in SAMPLE_COUNTS:
            raise ValueError(f"samples: must be one of {SAMPLE_COUNTS}, got {samples!r}")
        self.width, self.height, self.samples = int(width), int(height), int(samples)
        self._gl = create_context(backend, device=device, require_gpu=require_gpu)
        self.info = self._gl.info
        ctx = self.ctx = self._gl.ctx
        if samples > ctx.max_samples:
            self._gl.release()
            raise ContextError(f"samples: {samples} requested, {self.info.renderer} supports {ctx.max_samples}")
        self._raw = _RawGL(self._gl)
        self.mesh_cache = MeshCache()
        self._buffers: OrderedDict[str, tuple] = OrderedDict()   # mesh key -> (vbo, ibo), LRU
        self._programs: dict[tuple, object] = {}  # sorted defines -> Program
        self._arrays: dict[tuple, object] = {}    # (mesh key, program key) -> VertexArray
        self._targets: dict[bool, tuple] = {}     # reverse_z -> framebuffers
        # program key -> {uniform name: [Uniform, bytes last written]}: unchanged values are not re-sent
        self._uniform_slots: dict[tuple, dict[str, list]] = {}
        self._payloads: tuple = (None, {})       # (PreparedFrame, {draw index: uniform bytes}) of the last frame
        self._last_prepared: tuple | None = None # (scene, key, PreparedFrame): an unchanged scene is not re-prepared
        self._clip_mode: int | None = None       # glClipControl depth mode last set
        # Mesa reads rows top first on request (GL_MESA_pack_invert): no flipped copy of the image.
        self._pack_invert = self._raw.pixel_store is not None and "GL_MESA_pack_invert" in ctx.extensions
        self._color = None if self._pack_invert else np.empty((self.height, self.width, 4), dtype=np.uint8)
        self._closed = False

    # --- lifetime -------------------------------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for vao in self._arrays.values():
            vao.release()
        for vbo, ibo in self._buffers.values():
            vbo.release()
            ibo.release()
        for program in self._programs.values():
            program.release()
        for target in self._targets.values():
            for obj in target:
                if obj is not None:
                    obj.release()
        self._arrays.clear(), self._buffers.clear(), self._programs.clear(), self._targets.clear()
        self._uniform_slots.clear()
        self._payloads, self._last_prepared = (None, {}), None
        self._gl.release()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- rendering ------------------------------------------------------------------------------
    def render(self, scene, *, shading: str | None = None, depth: bool = False) -> Frame:
        """Render a Scene (or dict, or path to a .toml) to a Frame of this renderer's size.

        The prepared frame of the previous call is reused when the scene is equal to it (same
        materials, same mesh and patch files on disk) and shading is the same: a repeated frame
        costs no Python geometry work. Any change (camera, light, object) prepares afresh.
        """
        return self.render_prepared(self._prepare(as_scene(scene), shading), depth=depth)

    def _prepare(self, scene, shading: str | None) -> PreparedFrame:
        stamps = _file_stamps(scene)
        key = (shading, tuple(scene.materials.items()), stamps)
        last = self._last_prepared
        # The key holds a copy of the materials: the one mutable part of a frozen Scene.
        if stamps is not None and last is not None and last[1] == key and (last[0] is scene or last[0] == scene):
            return last[2]
        prepared = prepare_frame(scene, self.width, self.height, shading=shading, cache=self.mesh_cache)
        self._last_prepared = (scene, key, prepared) if stamps is not None else None
        return prepared

    def render_prepared(self, prepared: PreparedFrame, *, depth: bool = False) -> Frame:
        if self._closed:
            raise RuntimeError("Renderer: render after close()")
        if (prepared.width, prepared.height) != (self.width, self.height):
            raise ValueError(f"prepared frame is {prepared.width}x{prepared.height}, "
                             f"renderer is {self.width}x{self.height}")
        self._gl.make_current()
        ctx = self.ctx
        if prepared.reverse_z and self._raw.clip_control is None:
            raise ContextError(f"reverse_z: glClipControl (GL 4.5 / ARB_clip_control) is not available on "
                               f"{self.info.renderer}; without it reverse-Z gains little")
        clip_mode = _GL_ZERO_TO_ONE if prepared.reverse_z else _GL_NEGATIVE_ONE_TO_ONE
        if self._raw.clip_control is not None and clip_mode != self._clip_mode:
            # Reverse-Z uses the [0, 1] clip range so that depth = n / z keeps float32's precision.
            # The context is this renderer's own, so the mode it set last is still in force.
            self._raw.clip_control(_GL_LOWER_LEFT, clip_mode)
            self._clip_mode = clip_mode
        draw_fbo, resolve_fbo = self._framebuffers(prepared.reverse_z)
        draw_fbo.use()                           # also sets the viewport to the whole framebuffer
        ctx.provoking_vertex = ctx.LAST_VERTEX_CONVENTION
        ctx.disable(ctx.BLEND)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.depth_func = ">" if prepared.reverse_z else "<"
        draw_fbo.depth_mask = True
        r, g, b, a = (float(c) for c in np.clip(prepared.background, 0.0, 1.0))
        draw_fbo.clear(r, g, b, a, depth=0.0 if prepared.reverse_z else 1.0)
        payloads = self._draw_payloads(prepared)
        for index, draw in enumerate(prepared.draws):
            self._draw(prepared, draw, index, payloads, draw_fbo)
        draw_fbo.depth_mask = True
        source = draw_fbo
        if resolve_fbo is not None:              # MSAA only: resolve into single-sample storage
            ctx.copy_framebuffer(resolve_fbo, draw_fbo)
            source = resolve_fbo
        color, depth_image = self._read(source, depth)
        return Frame(color=color, depth=depth_image, gl_renderer=self.info.renderer,
                     projection=prepared.projection, reverse_z=prepared.reverse_z)

    # --- internals ------------------------------------------------------------------------------
    def _read(self, source, depth: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Colour (H, W, 4) uint8 and, if asked, depth (H, W) float32, row 0 at the top, each a
        new array. GL's row 0 is the bottom: with GL_MESA_pack_invert the driver writes the rows
        top first straight into the result; elsewhere a flipped copy of a preallocated read."""
        shape = (self.height, self.width)
        if self._pack_invert:
            color = np.empty(shape + (4,), dtype=np.uint8)
            depth_image = np.empty(shape, dtype=np.float32) if depth else None
            self._raw.pixel_store(_GL_PACK_INVERT_MESA, 1)
            try:
                source.read_into(color, components=4, alignment=1)
                if depth:
                    source.read_into(depth_image, components=1, attachment=-1, dtype="f4", alignment=1)
            finally:                             # leave the pack state as GL's default for others
                self._raw.pixel_store(_GL_PACK_INVERT_MESA, 0)
            return color, depth_image
        source.read_into(self._color, components=4, alignment=1)
        color = self._color[::-1].copy()
        depth_image = None
        if depth:
            raw = source.read(components=1, attachment=-1, dtype="f4", alignment=1)
            depth_image = np.frombuffer(raw, dtype=np.float32).reshape(shape)[::-1].copy()
        return color, depth_image

    def _draw_payloads(self, prepared: PreparedFrame) -> dict:
        """Uniform bytes by draw index, built once per PreparedFrame (a repeated frame reuses them)."""
        if self._payloads[0] is not prepared:
            self._payloads = (prepared, {})
        return self._payloads[1]

    def _framebuffers(self, reverse_z: bool):
        target = self._targets.get(reverse_z)
        if target is None:
            ctx, size = self.ctx, (self.width, self.height)
            samples = self.samples if self.samples > 1 else 0
            color = ctx.renderbuffer(size, components=4, samples=samples)
            depth = ctx.depth_renderbuffer(size, samples=samples)
            if reverse_z:
                self._raw.float_depth(depth, samples, *size)
            draw_fbo = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
            resolve_color = resolve_depth = resolve_fbo = None
            if samples:
                resolve_color = ctx.renderbuffer(size, components=4)
                resolve_depth = ctx.depth_renderbuffer(size)
                if reverse_z:
                    self._raw.float_depth(resolve_depth, 0, *size)
                resolve_fbo = ctx.framebuffer(color_attachments=[resolve_color], depth_attachment=resolve_depth)
            target = self._targets[reverse_z] = (draw_fbo, resolve_fbo, color, depth,
                                                 resolve_color, resolve_depth)
        return target[0], target[1]

    def _program(self, defines: dict):
        key = tuple(sorted(defines.items()))
        program = self._programs.get(key)
        if program is None:
            program = self._programs[key] = build_program(self.ctx, "mesh.vert", "mesh.frag", defines)
        return key, program

    def _vertex_array(self, mesh, program_key, program):
        buffers = self._buffers.get(mesh.key)
        if buffers is None:
            interleaved = np.hstack([mesh.positions, mesh.normals]).astype("f4")
            buffers = self._buffers[mesh.key] = (self.ctx.buffer(interleaved.tobytes()),
                                                 self.ctx.buffer(mesh.indices.tobytes()))
            while len(self._buffers) > GPU_MESH_CAPACITY:
                self._evict(next(iter(self._buffers)))
        else:
            self._buffers.move_to_end(mesh.key)
        vao = self._arrays.get((mesh.key, program_key))
        if vao is None:
            vbo, ibo = buffers
            # A variant without lights compiles in_normal out: skip its 12 bytes instead.
            if program.get("in_normal", None) is None:
                layout = (vbo, "3f 3x4", "in_position")
            else:
                layout = (vbo, "3f 3f", "in_position", "in_normal")
            vao = self._arrays[(mesh.key, program_key)] = self.ctx.vertex_array(
                program, [layout], index_buffer=ibo, index_element_size=4)
        return vao

    def _evict(self, mesh_key: str) -> None:
        """Release one mesh's buffers and every vertex array that reads them."""
        vbo, ibo = self._buffers.pop(mesh_key)
        for key in [k for k in self._arrays if k[0] == mesh_key]:
            self._arrays.pop(key).release()
        vbo.release()
        ibo.release()

    def _draw(self, prepared: PreparedFrame, draw, index: int, payloads: dict, fbo) -> None:
        ctx = self.ctx
        cached = payloads.get(index)
        if cached is None:
            cached = payloads[index] = (prepared.defines(draw), uniform_values(prepared, draw))
        defines, values = cached
        program_key, program = self._program(defines)
        slots = self._uniform_slots.get(program_key)
        if slots is None:
            slots = self._uniform_slots[program_key] = {}
        for name, data in values:
            slot = slots.get(name)
            if slot is None:
                # A uniform the variant compiled out (or the GLSL compiler removed) is simply absent.
                slot = slots[name] = [program.get(name, None), None]
            if slot[0] is not None and slot[1] != data:   # bytes compare: identity first, then memcmp
                slot[0].write(data)
                slot[1] = data
        if draw.transparent:
            ctx.enable(ctx.BLEND)
            ctx.blend_func = ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA
            fbo.depth_mask = False
        else:
            ctx.disable(ctx.BLEND)
            fbo.depth_mask = True
        ctx.front_face = "cw" if draw.mirrored else "ccw"
        if draw.cull_back:
            ctx.enable(ctx.CULL_FACE)
            ctx.cull_face = "back"
        else:
            ctx.disable(ctx.CULL_FACE)
        self._vertex_array(draw.mesh, program_key, program).render(ctx.TRIANGLES)

    def live_object_count(self) -> int:
        """GPU objects this renderer holds (buffers, arrays, programs, framebuffers)."""
        return (2 * len(self._buffers) + len(self._arrays) + len(self._programs)
                + sum(sum(o is not None for o in t) for t in self._targets.values()))


def uniform_values(prepared: PreparedFrame, draw) -> list[tuple[str, bytes]]:
    """(uniform name, bytes) for one draw: matrices through transforms.to_gl (the one
    float64 -> float32 place), colours and light arrays as float32, light kinds as int32."""
    material = draw.material
    f32 = lambda values: np.asarray(values, dtype="f4").tobytes()   # noqa: E731
    values = [
        ("u_mvp", transforms.to_gl(draw.mvp)),
        ("u_model_view", transforms.to_gl(draw.model_view)),
        ("u_normal_matrix", transforms.to_gl(draw.normal_matrix)),
        ("u_global_ambient", f32(prepared.global_ambient)),
        ("u_ka", f32(material.ambient)),
        ("u_kd", f32(material.diffuse)),
        ("u_ks", f32(material.specular)),
        ("u_ke", f32(material.emissive)),
        ("u_shininess", f32([material.shininess])),
        ("u_alpha", f32([material.alpha])),
    ]
    lights = prepared.lights
    if lights:
        values.append(("u_light_kind", np.asarray([l.kind for l in lights], dtype="i4").tobytes()))
        for name in ("position", "ambient", "diffuse", "specular", "attenuation", "axis"):
            values.append((f"u_light_{name}", f32([getattr(l, name) for l in lights])))
        values.append(("u_light_cos_cutoff", f32([l.cos_cutoff for l in lights])))
        values.append(("u_light_exponent", f32([l.exponent for l in lights])))
    return values


def _file_stamps(scene) -> tuple | None:
    """(path, mtime_ns, size) of every mesh and patch file the scene reads; None if one is
    missing (prepare_frame then reports it). A changed file makes the scene a new one."""
    stamps = []
    for obj in scene.objects:
        for source in (obj.mesh, obj.bezier):
            if source is None or source in _BUILTIN_SOURCES:
                continue
            try:
                stat = os.stat(source)
            except OSError:
                return None
            stamps.append((source, stat.st_mtime_ns, stat.st_size))
    return tuple(stamps)


_BUILTIN_SOURCES = frozenset(BUILTIN_MESHES + BUILTIN_BEZIERS)


_default_renderers: dict[tuple, Renderer] = {}


def render(scene, width: int = 640, height: int = 480, *, backend: str | None = None, samples: int = 1,
           shading: str | None = None, depth: bool = False) -> Frame:
    """One-call rendering: a Scene, dict or .toml path to a Frame. Reuses one Renderer per setup."""
    key = (width, height, backend or os.environ.get("RENDERER_GL_BACKEND", "auto"), samples)
    renderer = _default_renderers.get(key)
    if renderer is None or renderer._closed:
        renderer = _default_renderers[key] = Renderer(width, height, backend=backend, samples=samples)
    return renderer.render(scene, shading=shading, depth=depth)

"""The only module that draws with ModernGL: context, framebuffers, buffers, programs.

A Renderer owns one context for its lifetime and caches GPU buffers by mesh content and
programs by shader variant, so a second frame with a new camera only re-uploads uniforms.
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
        self._color = np.empty((self.height, self.width, 4), dtype=np.uint8)   # read-back target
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
        self._gl.release()

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- rendering ------------------------------------------------------------------------------
    def render(self, scene, *, shading: str | None = None, depth: bool = False) -> Frame:
        """Render a Scene (or dict, or path to a .toml) to a Frame of this renderer's size."""
        prepared = prepare_frame(as_scene(scene), self.width, self.height, shading=shading,
                                 cache=self.mesh_cache)
        return self.render_prepared(prepared, depth=depth)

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
        if self._raw.clip_control is not None:
            # Reverse-Z uses the [0, 1] clip range so that depth = n / z keeps float32's precision.
            self._raw.clip_control(_GL_LOWER_LEFT, _GL_ZERO_TO_ONE if prepared.reverse_z else _GL_NEGATIVE_ONE_TO_ONE)
        draw_fbo, resolve_fbo = self._framebuffers(prepared.reverse_z)
        draw_fbo.use()
        ctx.viewport = (0, 0, self.width, self.height)
        ctx.provoking_vertex = ctx.LAST_VERTEX_CONVENTION
        ctx.disable(ctx.BLEND)
        ctx.enable(ctx.DEPTH_TEST)
        ctx.depth_func = ">" if prepared.reverse_z else "<"
        draw_fbo.depth_mask = True
        r, g, b, a = (float(c) for c in np.clip(prepared.background, 0.0, 1.0))
        draw_fbo.clear(r, g, b, a, depth=0.0 if prepared.reverse_z else 1.0)
        for draw in prepared.draws:
            self._draw(prepared, draw, draw_fbo)
        draw_fbo.depth_mask = True
        source = draw_fbo
        if resolve_fbo is not None:              # MSAA only: resolve into single-sample storage
            ctx.copy_framebuffer(resolve_fbo, draw_fbo)
            source = resolve_fbo
        source.read_into(self._color, components=4, alignment=1)
        color = self._color[::-1].copy()         # GL's row 0 is the bottom of the image
        depth_image = None
        if depth:
            raw = source.read(components=1, attachment=-1, dtype="f4", alignment=1)
            depth_image = np.frombuffer(raw, dtype=np.float32).reshape(self.height, self.width)[::-1].copy()
        return Frame(color=color, depth=depth_image, gl_renderer=self.info.renderer,
                     projection=prepared.projection, reverse_z=prepared.reverse_z)

    # --- internals ------------------------------------------------------------------------------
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
            vao = self._arrays[(mesh.key, program_key)] = self.ctx.vertex_array(
                program, [(vbo, "3f 3f", "in_position", "in_normal")], index_buffer=ibo, index_element_size=4)
        return vao

    def _evict(self, mesh_key: str) -> None:
        """Release one mesh's buffers and every vertex array that reads them."""
        vbo, ibo = self._buffers.pop(mesh_key)
        for key in [k for k in self._arrays if k[0] == mesh_key]:
            self._arrays.pop(key).release()
        vbo.release()
        ibo.release()

    def _draw(self, prepared: PreparedFrame, draw, fbo) -> None:
        ctx = self.ctx
        program_key, program = self._program(prepared.defines(draw))
        upload_uniforms(program, prepared, draw)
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


def _set(program, name: str, value: bytes) -> None:
    # A uniform the variant compiled out (or the GLSL compiler removed) is simply absent.
    uniform = program.get(name, None)
    if uniform is not None:
        uniform.write(value)


def upload_uniforms(program, prepared: PreparedFrame, draw) -> None:
    """All uniforms for one draw: matrices through transforms.to_gl (the one float64 -> float32 place)."""
    _set(program, "u_mvp", transforms.to_gl(draw.mvp))
    _set(program, "u_model_view", transforms.to_gl(draw.model_view))
    _set(program, "u_normal_matrix", transforms.to_gl(draw.normal_matrix))
    material = draw.material
    f32 = lambda values: np.asarray(values, dtype="f4").tobytes()   # noqa: E731
    _set(program, "u_global_ambient", f32(prepared.global_ambient))
    _set(program, "u_ka", f32(material.ambient))
    _set(program, "u_kd", f32(material.diffuse))
    _set(program, "u_ks", f32(material.specular))
    _set(program, "u_ke", f32(material.emissive))
    _set(program, "u_shininess", f32([material.shininess]))
    _set(program, "u_alpha", f32([material.alpha]))
    lights = prepared.lights
    if lights:
        _set(program, "u_light_kind", np.asarray([l.kind for l in lights], dtype="i4").tobytes())
        for name, attribute in (("position", "position"), ("ambient", "ambient"), ("diffuse", "diffuse"),
                                ("specular", "specular"), ("attenuation", "attenuation"), ("axis", "axis")):
            _set(program, f"u_light_{name}", f32([getattr(l, attribute) for l in lights]))
        _set(program, "u_light_cos_cutoff", f32([l.cos_cutoff for l in lights]))
        _set(program, "u_light_exponent", f32([l.exponent for l in lights]))


_default_renderers: dict[tuple, Renderer] = {}


def render(scene, width: int = 640, height: int = 480, *, backend: str | None = None, samples: int = 1,
           shading: str | None = None, depth: bool = False) -> Frame:
    """One-call rendering: a Scene, dict or .toml path to a Frame. Reuses one Renderer per setup."""
    key = (width, height, backend or os.environ.get("RENDERER_GL_BACKEND", "auto"), samples)
    renderer = _default_renderers.get(key)
    if renderer is None or renderer._closed:
        renderer = _default_renderers[key] = Renderer(width, height, backend=backend, samples=samples)
    return renderer.render(scene, shading=shading, depth=depth)

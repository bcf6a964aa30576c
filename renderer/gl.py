"""The GPU backend, the only module that draws with ModernGL: context, framebuffers, buffers, programs.

A GLBackend owns one context for its lifetime, receives PreparedFrames only (it knows no scene
format), and caches GPU buffers by mesh content, programs by shader variant and the uniform
values each program holds, so a second frame re-uploads only what changed. close() releases
everything and is idempotent.
"""
from __future__ import annotations

import ctypes
from collections import OrderedDict
from contextlib import nullcontext
from functools import lru_cache

import numpy as np

from . import limits, outputs, transforms
from .context import ThreadGuard, create_context, forked_after_gl
from .errors import ContextError
from .frame import Frame, linear_depth_from
from .lights import light_uniforms
from .prepare import PreparedFrame
from .outputs import resolve as outputs_of
from .shaders import build_program

SAMPLE_COUNTS = (1, 2, 4)
GPU_MESH_CAPACITY = 32      # meshes kept on the GPU; the least recently drawn beyond it are released

# GL enums for the two calls ModernGL does not wrap.
_GL_RENDERBUFFER = 0x8D41
_GL_DEPTH_COMPONENT32F = 0x8CAC
_GL_LOWER_LEFT = 0x8CA1
_GL_NEGATIVE_ONE_TO_ONE = 0x935E
_GL_ZERO_TO_ONE = 0x935F
_GL_PACK_INVERT_MESA = 0x8758   # GL_MESA_pack_invert: glReadPixels returns the top row first
_GL_TEXTURE_2D = 0x0DE1
_GL_TEXTURE_WRAP_S = 0x2802
_GL_TEXTURE_WRAP_T = 0x2803
_GL_MIRRORED_REPEAT = 0x8370
GPU_TEXTURE_CAPACITY = 16   # textures kept on the GPU; the least recently drawn beyond it are released
DRAW_MEMO_CAPACITY = 256    # draws whose program and camera-free uniforms are kept (_payload)
_GL_COLOR = 0x1800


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
        self.flush = function("glFlush")
        self.tex_parameter = function("glTexParameteri", ctypes.c_uint, ctypes.c_uint, ctypes.c_int)
        # The outputs' own attachments are cleared one by one: glClear would give them the
        # background colour, and is undefined for integer formats.
        self.clear_buffer_fv = function("glClearBufferfv", ctypes.c_uint, ctypes.c_int,
                                        ctypes.POINTER(ctypes.c_float))
        self.clear_buffer_iv = function("glClearBufferiv", ctypes.c_uint, ctypes.c_int,
                                        ctypes.POINTER(ctypes.c_int))

    def clear_attachment(self, index: int, output: outputs.Output) -> None:
        """Clear colour attachment `index` (of the bound draw framebuffer) to the output's clear value."""
        if output.integer:
            self.clear_buffer_iv(_GL_COLOR, index, (ctypes.c_int * 4)(*[int(output.clear)] * 4))
        else:
            self.clear_buffer_fv(_GL_COLOR, index, (ctypes.c_float * 4)(*[float(output.clear)] * 4))

    def float_depth(self, renderbuffer, samples: int, width: int, height: int) -> None:
        """Re-specify a ModernGL depth renderbuffer as 32-bit float (reverse-Z needs the precision)."""
        self.bind_renderbuffer(_GL_RENDERBUFFER, renderbuffer.glo)
        self.renderbuffer_storage_multisample(_GL_RENDERBUFFER, samples, _GL_DEPTH_COMPONENT32F, width, height)
        self.bind_renderbuffer(_GL_RENDERBUFFER, 0)


class GLBackend:
    """The "gl" backend: `with GLBackend(640, 480) as gpu: frame = gpu.render_prepared(prepared)`.
    `backend` picks the context: "auto" (EGL, then OSMesa), "egl" or "osmesa".

    Threads: a GLBackend serves one thread at a time, any thread. Its context is released from
    the calling thread after every frame, so threads may take turns; a call made while another
    thread is rendering with it raises RuntimeError instead of drawing garbage. For concurrent
    rendering give each thread its own Renderer, or call `renderer.render()` (thread-safe).
    Processes: in a fork() child of a process that used GL every call raises ContextError;
    start workers with the "spawn" or "forkserver" method.
    """

    name = "gl"                                  # the backend protocol (renderer.backends)

    def __init__(self, width: int = 640, height: int = 480, backend: str | None = None, samples: int = 1,
                 device: int | None = None, require_gpu: bool = False):
        width, height = limits.check_size(width, height)
        if samples not in SAMPLE_COUNTS:
            raise ValueError(f"samples: must be one of {SAMPLE_COUNTS}, got {samples!r}")
        self.width, self.height, self.samples = int(width), int(height), int(samples)
        limits.check_image_size(self.width, self.height, self.samples)   # before any allocation
        self._guard = ThreadGuard("GLBackend")   # one thread at a time (see the class docstring)
        self._closed = True                      # until the context is fully set up
        self._gl = create_context(backend, device=device, require_gpu=require_gpu)
        try:
            self._setup()
        except BaseException:
            self._gl.release()
            raise
        self._closed = False
        self._gl.release_current()               # any thread may make it current next

    def _setup(self) -> None:
        self.info = self._gl.info
        self.renderer_name = self.info.renderer
        ctx = self.ctx = self._gl.ctx
        limits.check_gpu_image_size(self.width, self.height, ctx.info, self.info.renderer)
        if self.samples > ctx.max_samples:
            raise ContextError(f"samples: {self.samples} requested, {self.info.renderer} supports {ctx.max_samples}")
        self._raw = _RawGL(self._gl)
        self._buffers: OrderedDict[str, tuple] = OrderedDict()   # mesh key -> (vbo, ibo), LRU
        self._textures: OrderedDict[tuple, object] = OrderedDict()  # (texture key, filter, wrap) -> Texture, LRU
        self._programs: dict[tuple, object] = {}  # sorted defines -> Program
        self._arrays: dict[tuple, object] = {}    # (mesh key, program key) -> VertexArray
        self._targets: dict[tuple, _Target] = {}  # (reverse_z, output attachments) -> framebuffers
        self._resolvers: dict[bool, tuple] = {}   # integer? -> (program, vertex array): MSAA sample-0 resolve
        # program key -> {uniform name: [Uniform, bytes last written]}: unchanged values are not re-sent
        self._uniform_slots: dict[tuple, dict[str, list]] = {}
        self._uniform_names: dict[tuple, frozenset] = {}   # program key -> the uniforms it has
        # (PreparedFrame, output defines, {draw index: (defines, uniform bytes)}) of the last frame
        self._payloads: tuple = (None, None, {})
        # What a new camera leaves as it was, by what a draw is drawn with (_memo_key): program
        # key, the camera-free (slot, bytes) pairs, the camera uniforms' names, vertex array. LRU.
        self._draw_memos: OrderedDict[tuple, tuple] = OrderedDict()
        # The context state the draws set (blend, winding, culling, depth test and function, clip
        # mode, provoking vertex), as last set: the context is this backend's alone, so what it
        # set is still in force, and a draw sets only what differs.
        self._context_state: dict[str, object] = {}
        # The frame drawn last (prepared, names, plan, target, payloads, background), and its
        # _Replay once it was drawn again without set-up (_Replay.of says when it may be).
        self._last_frame: tuple | None = None
        self._replay: _Replay | None = None
        self._clear_colours: dict[bytes, tuple] = {}   # background bits -> the clear colour
        # Mesa reads rows top first on request (GL_MESA_pack_invert): no flipped copy of the image.
        self._pack_invert = self._raw.pixel_store is not None and "GL_MESA_pack_invert" in ctx.extensions

    # --- lifetime -------------------------------------------------------------------------------
    def close(self) -> None:
        """Release every GPU object and the context. Idempotent; any thread not rendering with it."""
        if self._closed:
            return
        with self._guard.use("close") if not forked_after_gl() else nullcontext():
            self._closed = True
            try:
                if not forked_after_gl():        # in a fork child the GL objects are the parent's
                    self._gl.make_current()
                    self._release_objects()
            finally:
                self._arrays.clear(), self._buffers.clear(), self._programs.clear(), self._targets.clear()
                self._textures.clear()
                self._resolvers.clear()
                self._uniform_slots.clear()
                self._uniform_names.clear()
                self._draw_memos.clear()
                self._last_frame = self._replay = None
                self._payloads = (None, None, {})
                self._gl.release()

    def _release_objects(self) -> None:
        for vao in self._arrays.values():
            vao.release()
        for vbo, ibo in self._buffers.values():
            vbo.release()
            ibo.release()
        for program in self._programs.values():
            program.release()
        for texture in self._textures.values():
            texture.release()
        for target in self._targets.values():
            for obj in target.objects:
                obj.release()
        for program, vao in self._resolvers.values():
            vao.release()
            program.release()

    def __enter__(self) -> "GLBackend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- rendering ------------------------------------------------------------------------------
    def render_prepared(self, prepared: PreparedFrame, outputs=None, meanwhile=None) -> Frame:
        """Draw a PreparedFrame of this backend's size; the Frame holds the named `outputs`
        (renderer.outputs; default: colour only). `meanwhile()`, if given, runs after the draws
        are sent and before the read-back waits for them: CPU work (the next view's prepare)
        that overlaps the GPU's (or llvmpipe's threads') rasterizing; it must not use GL."""
        names = outputs_of(outputs)
        guard = self._guard
        guard.acquire("render_prepared")
        try:
            self._check_open()
            if prepared.width != self.width or prepared.height != self.height:
                raise ValueError(f"prepared frame is {prepared.width}x{prepared.height}, "
                                 f"renderer is {self.width}x{self.height}")
            return self._draw_frame(prepared, names, meanwhile)
        finally:
            guard.release()

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("GLBackend: render after close()")

    def _draw_frame(self, prepared: PreparedFrame, names: tuple[str, ...], meanwhile=None) -> Frame:
        self._gl.make_current()
        try:
            return self._draw_current(prepared, names, meanwhile)
        finally:
            self._gl.release_current()           # so the next frame may come from another thread

    def _draw_current(self, prepared: PreparedFrame, names: tuple[str, ...], meanwhile=None) -> Frame:
        last = self._last_frame
        if last is not None and last[0] is prepared and last[1] == names:
            replay = self._replay or _Replay.of(self, *last)   # worked out when first asked for
            if replay is not None:
                self._replay = replay
                return self._replay_frame(replay, meanwhile)
        self._last_frame = self._replay = None   # this frame changes what the context holds
        ctx = self.ctx
        if prepared.reverse_z and self._raw.clip_control is None:
            raise ContextError(f"reverse_z: glClipControl (GL 4.5 / ARB_clip_control) is not available on "
                               f"{self.info.renderer}; without it reverse-Z gains little")
        clip_mode = _GL_ZERO_TO_ONE if prepared.reverse_z else _GL_NEGATIVE_ONE_TO_ONE
        if self._raw.clip_control is not None and self._changes("clip_mode", clip_mode):
            # Reverse-Z uses the [0, 1] clip range so that depth = n (f - z) / ((f - n) z) (n / z for
            # an infinite far plane) keeps float32's precision.
            self._raw.clip_control(_GL_LOWER_LEFT, clip_mode)
        plan = _output_plan(names)
        extras = plan.extras
        target = self._framebuffers(prepared.reverse_z, plan)
        draw_fbo = target.draw
        # Also sets the viewport, and the depth mask to the framebuffer's own: True between frames.
        draw_fbo.use()
        if self._changes("provoking_vertex", True):
            ctx.provoking_vertex = ctx.LAST_VERTEX_CONVENTION
        if self._changes("depth_test", True):
            ctx.enable(ctx.DEPTH_TEST)
        depth_func = ">" if prepared.reverse_z else "<"
        if self._changes("depth_func", depth_func):
            ctx.depth_func = depth_func
        payloads = self._draw_payloads(prepared, plan.defines)
        bits = prepared.background.tobytes()    # a new camera's frame brings its own array
        background = self._clear_colours.get(bits)
        if background is None:                   # clamped to [0, 1] as floats (scene validation keeps them so)
            if len(self._clear_colours) >= 64:
                self._clear_colours.clear()
            background = self._clear_colours[bits] = tuple(min(max(c, 0.0), 1.0)
                                                           for c in prepared.background.tolist())
        draw_fbo.clear(*background, depth=0.0 if prepared.reverse_z else 1.0)
        for index, output in enumerate(extras, start=1):
            self._raw.clear_attachment(index, output)
        depth_write = True                       # draw_fbo's depth mask (ModernGL keeps it per framebuffer)
        for index, draw in enumerate(prepared.draws):
            depth_write = self._draw(prepared, draw, index, payloads, draw_fbo, depth_write)
        if not depth_write:
            draw_fbo.depth_mask = True           # the next frame's clear writes depth
        frame = self._finish(prepared, names, plan, target, meanwhile)
        self._last_frame = (prepared, names, plan, target, payloads, background)
        return frame

    def _replay_frame(self, replay: "_Replay", meanwhile) -> Frame:
        """The frame drawn last, again, with nothing drawn in between: every program holds its
        draw's uniforms, and the context the state the draws set (_Replay.of says when), so a
        frame is the clear, the draw calls and the read-back of the full path."""
        draw_fbo = replay.target.draw
        draw_fbo.use()
        draw_fbo.clear(*replay.background, depth=replay.clear_depth)
        for index, output in enumerate(replay.plan.extras, start=1):
            self._raw.clear_attachment(index, output)
        triangles = self.ctx.TRIANGLES
        for vao, texture in replay.draws:
            if texture is not None:
                texture.use(0)
            vao.render(triangles)
        return self._finish(replay.prepared, replay.names, replay.plan, replay.target, meanwhile)

    def _finish(self, prepared: PreparedFrame, names: tuple[str, ...], plan: "_OutputPlan", target: "_Target",
                meanwhile) -> Frame:
        """After the draws: the MSAA resolve, `meanwhile`, the read-back and the Frame."""
        if target.resolve is not None:           # MSAA only: resolve into single-sample storage
            # Depth only where an output reads it: resolving it costs more than the colour.
            self.ctx.copy_framebuffer(target.resolve if plan.needs_depth else target.resolve_color,
                                      target.blit_source)
            self._resolve_unblended(target, plan.extras)
        if meanwhile is not None:
            if self._raw.flush is not None:
                self._raw.flush()                # start rasterizing now, not at the read-back
            meanwhile()
        arrays = self._read(target, plan)
        if "linear_depth" in names:
            arrays["linear_depth"] = linear_depth_from(arrays["depth"], prepared.projection, prepared.reverse_z)
        if "depth" not in names:
            arrays.pop("depth", None)            # read only for linear_depth
        return Frame(**arrays, gl_renderer=self.info.renderer, projection=prepared.projection,
                     reverse_z=prepared.reverse_z)

    # --- internals ------------------------------------------------------------------------------
    def _read(self, target: "_Target", plan: "_OutputPlan") -> dict[str, np.ndarray]:
        """Each output the GPU holds that the frame reads (plan.read) as a new array, row 0 at
        the top. GL's row 0 is the bottom: with GL_MESA_pack_invert the driver writes the rows
        top first straight into the result; elsewhere a flipped copy of the read."""
        if not self._pack_invert:
            return {output.name: self._read_output(target, output)[::-1].copy() for output in plan.read}
        if self._changes("pack_invert", True):  # every read of this context is top first
            self._raw.pixel_store(_GL_PACK_INVERT_MESA, 1)
        return {output.name: self._read_output(target, output) for output in plan.read}

    def _read_output(self, target: "_Target", output: outputs.Output) -> np.ndarray:
        """glReadPixels of the output's attachment into an (H, W[, C]) array of its dtype."""
        shape = (self.height, self.width) + ((output.components,) if output.components > 1 else ())
        image = np.empty(shape, dtype=output.dtype)
        source, attachment = target.source_of(output)
        source.read_into(image, components=output.components, attachment=attachment,
                         dtype=output.read_dtype, alignment=1)
        return image

    def _draw_payloads(self, prepared: PreparedFrame, output_defines: dict) -> dict:
        """What a frame's draws need, built once per PreparedFrame and set of outputs (a repeated
        frame reuses it): by draw index the (uniform slot, bytes) pairs and the vertex array."""
        if self._payloads[0] is not prepared or self._payloads[1] != output_defines:
            self._payloads = (prepared, output_defines, {})
        return self._payloads[2]

    def _framebuffers(self, reverse_z: bool, plan: "_OutputPlan") -> "_Target":
        key = (reverse_z, plan.attachment_names)
        target = self._targets.get(key)
        if target is None:
            target = self._targets[key] = _Target(self.ctx, self._raw, self.width, self.height,
                                                  self.samples, reverse_z, plan.extras)
        return target

    def _resolve_unblended(self, target: "_Target", extras: tuple[outputs.Output, ...]) -> None:
        """MSAA: copy sample 0 of each output attachment into its single-sample storage. A blit
        would average float samples (a normal half of one surface, half of another) and leaves
        the sample of integer ones to the driver; texelFetch of sample 0 does neither."""
        ctx = self.ctx
        ctx.disable(ctx.DEPTH_TEST | ctx.CULL_FACE | ctx.BLEND)
        self._context_state.update(cull=False, blend=False)
        for index, output in enumerate(extras, start=1):
            program, vao = self._resolver(output.integer)
            target.resolved[output.name].use()
            target.samples_of[output.name].use(location=0)
            program["u_source"].value = 0
            vao.render(ctx.TRIANGLES, vertices=3)
        ctx.enable(ctx.DEPTH_TEST)

    def _resolver(self, integer: bool):
        found = self._resolvers.get(integer)
        if found is None:
            program = build_program(self.ctx, "resolve.vert", "resolve.frag",
                                    {"RESOLVE_INTEGER": True} if integer else {})
            found = self._resolvers[integer] = (program, self.ctx.vertex_array(program, []))
        return found

    def _program(self, defines: dict):
        key = tuple(sorted(defines.items()))
        program = self._programs.get(key)
        if program is None:
            program = self._programs[key] = build_program(self.ctx, "mesh.vert", "mesh.frag", defines)
        return key, program

    def _vertex_array(self, mesh, program_key, program):
        buffers = self._buffers.get(mesh.key)
        if buffers is None:
            # Interleaved per vertex: position (3 floats), normal (3), then the RGBA colour (4) if any.
            # then the texture coordinates (2) if any.
            columns = [mesh.positions, mesh.normals] + [a for a in (mesh.colors, mesh.uvs) if a is not None]
            interleaved = np.hstack(columns).astype("f4", copy=False)   # float32 already: no second copy
            buffers = self._buffers[mesh.key] = (self.ctx.buffer(interleaved.tobytes()),
                                                 self.ctx.buffer(mesh.indices.tobytes()))
            while len(self._buffers) > GPU_MESH_CAPACITY:
                self._evict(next(iter(self._buffers)))
        else:
            self._buffers.move_to_end(mesh.key)
        vao = self._arrays.get((mesh.key, program_key))
        if vao is None:
            vbo, ibo = buffers
            # An attribute the variant compiled out (in_normal without lights) is skipped, not bound.
            attributes = [("in_position", 3), ("in_normal", 3)] + ([("in_color", 4)] if mesh.colors is not None else []) \
                + ([("in_uv", 2)] if mesh.uvs is not None else [])
            formats, names = [], []
            for name, size in attributes:
                if program.get(name, None) is None:
                    formats.append(f"{size}x4")
                else:
                    formats.append(f"{size}f")
                    names.append(name)
            layout = (vbo, " ".join(formats), *names)
            vao = self._arrays[(mesh.key, program_key)] = self.ctx.vertex_array(
                program, [layout], index_buffer=ibo, index_element_size=4)
        return vao

    def _texture(self, material):
        """The material's texture on the GPU, uploaded once per (content, filter, wrap). Row 0 of
        the image is its top; GL's first row is t = 0, the bottom, so the rows go up reversed."""
        key = _texture_key(material)
        texture = self._textures.get(key)
        if texture is None:
            rgba = material.texture.rgba
            texture = self.ctx.texture((rgba.shape[1], rgba.shape[0]), 4, np.ascontiguousarray(rgba[::-1]).tobytes(),
                                       alignment=1)
            if material.texture_filter == "mipmap":
                texture.build_mipmaps()
                texture.filter = (self.ctx.LINEAR_MIPMAP_LINEAR, self.ctx.LINEAR)
            elif material.texture_filter == "linear":
                texture.filter = (self.ctx.LINEAR, self.ctx.LINEAR)
            else:
                texture.filter = (self.ctx.NEAREST, self.ctx.NEAREST)
            texture.repeat_x = texture.repeat_y = material.texture_wrap == "repeat"
            if material.texture_wrap == "mirror":     # ModernGL knows repeat and clamp only
                texture.use(0)
                for axis in (_GL_TEXTURE_WRAP_S, _GL_TEXTURE_WRAP_T):
                    self._raw.tex_parameter(_GL_TEXTURE_2D, axis, _GL_MIRRORED_REPEAT)
            self._textures[key] = texture
            while len(self._textures) > GPU_TEXTURE_CAPACITY:
                self._textures.popitem(last=False)[1].release()
        else:
            self._textures.move_to_end(key)
        return texture

    def _evict(self, mesh_key: str) -> None:
        """Release one mesh's buffers and every vertex array that reads them."""
        # The payloads may hold one of those vertex arrays: the next frame builds them anew (this
        # frame's output defines stay, its draws still being made).
        self._payloads = (None, self._payloads[1], {})
        for key in [k for k in self._draw_memos if k[0] == mesh_key]:
            del self._draw_memos[key]            # they hold its vertex arrays
        vbo, ibo = self._buffers.pop(mesh_key)
        for key in [k for k in self._arrays if k[0] == mesh_key]:
            self._arrays.pop(key).release()
        vbo.release()
        ibo.release()

    def _changes(self, name: str, value) -> bool:
        """Whether the context's `name` state is not `value` yet; records it as `value` (the
        caller sets it now)."""
        state = self._context_state
        if name in state and state[name] == value:
            return False
        state[name] = value
        return True

    def _draw(self, prepared: PreparedFrame, draw, index: int, payloads: dict, fbo, depth_write: bool) -> bool:
        """One draw; returns the framebuffer's depth mask after it."""
        ctx = self.ctx
        cached = payloads.get(index)
        if cached is None:
            cached = payloads[index] = self._payload(prepared, draw)
        else:
            self._buffers.move_to_end(draw.mesh.key)   # drawn again: the most recently used
        pairs, vao = cached
        for slot, data in pairs:
            # Unchanged values are not re-sent (the program keeps them): identity first, then memcmp.
            if slot[1] is not data and slot[1] != data:
                slot[0].write(data)
                slot[1] = data
        transparent = draw.transparent
        if self._changes("blend", transparent):
            if transparent:
                ctx.enable(ctx.BLEND)
                if self._changes("blend_func", True):
                    ctx.blend_func = ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA
            else:
                ctx.disable(ctx.BLEND)
        if depth_write == transparent:           # transparent draws test depth but do not write it
            depth_write = fbo.depth_mask = not transparent
        if self._changes("front_face", draw.mirrored):
            ctx.front_face = "cw" if draw.mirrored else "ccw"
        if self._changes("cull", draw.cull_back):
            if draw.cull_back:
                ctx.enable(ctx.CULL_FACE)
                if self._changes("cull_face", True):
                    ctx.cull_face = "back"
            else:
                ctx.disable(ctx.CULL_FACE)
        if draw.material.texture is not None:
            self._texture(draw.material).use(0)    # unit 0: u_texture's value (uniform_values)
        vao.render(ctx.TRIANGLES)
        return depth_write

    def _payload(self, prepared: PreparedFrame, draw) -> tuple:
        """(uniform (slot, bytes) pairs, vertex array) of a draw of a new PreparedFrame. A draw
        with the same mesh, material, lights' colours and shader variant as one before (a new
        camera) takes its program, vertex array and camera-free bytes from the memo, and
        computes only the matrices and the lights' eye-space positions and axes."""
        key = _memo_key(prepared, draw, self._payloads[1])
        memo = self._draw_memos.get(key)
        if memo is not None:
            self._draw_memos.move_to_end(key)
            program_key, constant_pairs, camera_slots, vao = memo[:4]
            camera_values = uniform_values(prepared, draw, camera_slots.keys(), camera_only=True)
            return constant_pairs + [(camera_slots[name], data) for name, data in camera_values], vao
        # the scene's variant plus this frame's output defines (held with the payloads)
        program_key, program = self._program({**prepared.defines(draw), **self._payloads[1]})
        slots = self._uniform_slots.get(program_key)
        if slots is None:
            slots = self._uniform_slots[program_key] = {}
        # After a program's first draw only the uniforms it has are computed.
        wanted = self._uniform_names.get(program_key)
        pairs, constant_pairs, camera_slots = [], [], {}
        for name, data in uniform_values(prepared, draw, wanted):
            slot = slots.get(name)
            if slot is None:
                # A uniform the variant compiled out (or the GLSL compiler removed) is simply absent.
                slot = slots[name] = [program.get(name, None), None]
            if slot[0] is not None:
                pairs.append((slot, data))
                if name in CAMERA_UNIFORMS:
                    camera_slots[name] = slot
                else:
                    constant_pairs.append((slot, data))
        if wanted is None:
            self._uniform_names[program_key] = frozenset(n for n, slot in slots.items() if slot[0] is not None)
        vao = self._vertex_array(draw.mesh, program_key, program)
        if key is not None:
            # The arrays ride along, so the ids in the key stay theirs.
            self._draw_memos[key] = (program_key, constant_pairs, camera_slots, vao, draw.material,
                                     prepared.lights)
            while len(self._draw_memos) > DRAW_MEMO_CAPACITY:
                self._draw_memos.popitem(last=False)
        return pairs, vao

    def live_object_count(self) -> int:
        """GPU objects this renderer holds (buffers, arrays, programs, framebuffers)."""
        return (2 * len(self._buffers) + len(self._arrays) + len(self._programs) + 2 * len(self._resolvers)
                + len(self._textures)
                + sum(len(target.objects) for target in self._targets.values()))


class _Replay:
    """A frame that may be drawn again as it was (GLBackend._replay_frame): its prepared frame,
    outputs, framebuffers, clear values and (vertex array, texture or None) per draw."""
    __slots__ = ("prepared", "names", "plan", "target", "background", "clear_depth", "draws")

    @classmethod
    def of(cls, backend: GLBackend, prepared: PreparedFrame, names, plan: "_OutputPlan", target: "_Target",
           payloads: dict, background: tuple) -> "_Replay | None":
        """The frame drawn last as a _Replay (asked for before anything else is drawn), or None
        where drawing it again needs more than its draw calls: a transparent draw (the depth mask
        changes within the frame), draws with different winding or culling (state set between
        draws), two draws of one program (its uniforms are rewritten between them), MSAA (its
        resolve sets other state), or GPU objects of the frame released while it was drawn (more
        meshes or textures than kept)."""
        draws = prepared.draws
        if (target.resolve is not None or backend._payloads[2] is not payloads
                or any(draw.transparent for draw in draws)
                or len({(draw.mirrored, draw.cull_back) for draw in draws}) > 1):
            return None
        arrays = [payloads[index][1] for index in range(len(draws))]
        if len({id(vao.program) for vao in arrays}) < len(arrays):
            return None
        textures = []
        for draw in draws:
            material = draw.material
            texture = None
            if material.texture is not None:
                texture = backend._textures.get(_texture_key(material))
                if texture is None:
                    return None
            textures.append(texture)
        replay = cls()
        replay.prepared, replay.names, replay.plan, replay.target = prepared, names, plan, target
        replay.background, replay.clear_depth = background, 0.0 if prepared.reverse_z else 1.0
        replay.draws = tuple(zip(arrays, textures))
        return replay


def _texture_key(material) -> tuple:
    """What a GPU texture is kept by: the image's content, its filter and its wrap."""
    return material.texture.key, material.texture_filter, material.texture_wrap


class _OutputPlan:
    """What a set of resolved output names asks of a frame, worked out once per set: the
    outputs with attachments of their own, their shader defines, whether depth is resolved,
    and the outputs read back (depth too where a derived output needs it)."""
    __slots__ = ("extras", "attachment_names", "defines", "needs_depth", "read")

    def __init__(self, names: tuple[str, ...]):
        self.extras = outputs.attachments(names)
        self.attachment_names = tuple(output.name for output in self.extras)
        self.defines = outputs.shader_defines(names)   # shared by the frames: never changed
        self.needs_depth = outputs.needs_depth(names)
        read = [outputs.OUTPUTS[name] for name in names if outputs.OUTPUTS[name].source != "derived"]
        if self.needs_depth and "depth" not in names:
            read.append(outputs.OUTPUTS["depth"])
        self.read = tuple(read)


@lru_cache(maxsize=64)
def _output_plan(names: tuple[str, ...]) -> _OutputPlan:
    return _OutputPlan(names)


class _Target:
    """The framebuffers of one (depth mode, set of outputs): a draw framebuffer with the RGBA8
    colour (attachment 0), each output's own colour attachment (1, 2, ...: outputs.attachments)
    and the depth buffer; with MSAA also the single-sample storage everything is resolved into.
    Multisampled output attachments are textures, so that the resolve can fetch sample 0."""

    def __init__(self, ctx, raw: _RawGL, width: int, height: int, samples: int, reverse_z: bool,
                 extras: tuple[outputs.Output, ...]):
        size, ms = (width, height), (samples if samples > 1 else 0)
        self.objects: list = []                  # every GL object here, for release and counting
        own = self._own
        color = own(ctx.renderbuffer(size, components=4, samples=ms))
        depth = own(ctx.depth_renderbuffer(size, samples=ms))
        if reverse_z:
            raw.float_depth(depth, ms, *size)
        if ms:
            storage = [own(ctx.texture(size, o.storage[1], dtype=o.storage[0], samples=ms)) for o in extras]
        else:
            storage = [own(ctx.renderbuffer(size, o.storage[1], dtype=o.storage[0])) for o in extras]
        self.draw = own(ctx.framebuffer(color_attachments=[color, *storage], depth_attachment=depth))
        self.attachment = {o.name: index for index, o in enumerate(extras, start=1)}
        self.samples_of = {o.name: texture for o, texture in zip(extras, storage)} if ms else {}
        self.resolve = self.resolve_color = self.blit_source = None
        self.resolved: dict[str, object] = {}    # MSAA: output name -> its single-sample framebuffer
        if ms:
            # The blit resolves colour and depth only (ModernGL blits attachment i to i).
            self.blit_source = (own(ctx.framebuffer(color_attachments=[color], depth_attachment=depth))
                                if extras else self.draw)
            resolve_depth = own(ctx.depth_renderbuffer(size))
            if reverse_z:
                raw.float_depth(resolve_depth, 0, *size)
            resolved_color = own(ctx.renderbuffer(size, components=4))
            self.resolve = own(ctx.framebuffer(color_attachments=[resolved_color], depth_attachment=resolve_depth))
            # The same colour storage without the depth: a frame whose outputs read no depth
            # resolves the colour alone (a blit to a framebuffer with depth resolves depth too).
            self.resolve_color = own(ctx.framebuffer(color_attachments=[resolved_color]))
            for o in extras:
                single = own(ctx.renderbuffer(size, o.storage[1], dtype=o.storage[0]))
                self.resolved[o.name] = own(ctx.framebuffer(color_attachments=[single]))

    def _own(self, obj):
        self.objects.append(obj)
        return obj

    def source_of(self, output: outputs.Output) -> tuple[object, int]:
        """(framebuffer, attachment index for ModernGL's read: -1 the depth attachment) of `output`."""
        if output.source == "attachment":
            if self.resolve is not None:
                return self.resolved[output.name], 0
            return self.draw, self.attachment[output.name]
        return (self.resolve if self.resolve is not None else self.draw), (-1 if output.source == "depth" else 0)


def uniform_values(prepared: PreparedFrame, draw, wanted=None, camera_only: bool = False) -> list[tuple[str, bytes]]:
    """(uniform name, bytes) for one draw: matrices through transforms.to_gl (the one
    float64 -> float32 place), colours and light arrays as float32, light kinds as int32.
    wanted: the names a program has (None: every name); no other value is computed.
    camera_only: only those of CAMERA_UNIFORMS (what a new camera changes)."""
    material = draw.material
    fields = [(name, field) for name, field in _MATRICES if wanted is None or name in wanted]
    values = list(zip([name for name, _ in fields], transforms.to_gl_each([getattr(draw, f) for _, f in fields])))
    if camera_only:
        return values + light_uniforms(prepared.lights, [n for n in _LIGHT_CAMERA_UNIFORMS if n in wanted])
    if wanted is None or "u_object_id" in wanted:                                # the object_id output
        values.append(("u_object_id", np.int32(draw.object_index + 1).tobytes()))
    # The colours in one float32 conversion, then each uniform's slice (the same bytes as one each).
    colours = np.concatenate([prepared.global_ambient, material.ambient, material.diffuse, material.specular,
                              material.emissive, (material.shininess, material.alpha)]).astype("f4")
    data = colours.tobytes()
    values += [(name, data[4 * start:4 * stop]) for name, start, stop in _COLOUR_SLICES
               if wanted is None or name in wanted]
    if material.texture is not None:
        values.append(("u_texture", np.int32(0).tobytes()))
    values += light_uniforms(prepared.lights, wanted)
    if wanted is None or not wanted.isdisjoint(_PRODUCTS):
        values += [(name, data) for name, data in colour_products(colours, prepared.lights)
                   if wanted is None or name in wanted]
    return values


def colour_products(colours: np.ndarray, lights) -> list[tuple[str, bytes]]:
    """The products lighting.glsl takes ready-made, from uniform_values' float32 colours
    (Ga, ka, kd, ks, ke, ...): ke + ka Ga, and per light kd Ld and ks Ls, each a float32
    operation on float32 operands (NumPy fuses none), as the shader would round it."""
    ambient, ka, kd, ks, ke = (colours[start:start + 3] for start in range(0, 15, 3))
    products = [("u_ambient_emissive", (ke + ka * ambient).tobytes())]
    if lights:
        diffuse = np.array([light.diffuse for light in lights], dtype="f4")
        specular = np.array([light.specular for light in lights], dtype="f4")
        products += [("u_diffuse_product", (kd * diffuse).tobytes()), ("u_specular_product", (ks * specular).tobytes())]
    return products


# (uniform, DrawItem field) of the matrices; u_world_normal_matrix serves the normal output.
_MATRICES = (("u_mvp", "mvp"), ("u_model_view", "model_view"), ("u_normal_matrix", "normal_matrix"),
             ("u_world_normal_matrix", "world_normal_matrix"))
_LIGHT_CAMERA_UNIFORMS = ("u_light_position", "u_light_axis")     # eye space: they move with the camera
# What a new camera changes; every other uniform of a draw depends on its material, lights' colours,
# object index and the scene's ambient only (_memo_key).
CAMERA_UNIFORMS = frozenset(name for name, _ in _MATRICES) | frozenset(_LIGHT_CAMERA_UNIFORMS)


def _memo_key(prepared: PreparedFrame, draw, output_defines: dict) -> tuple | None:
    """What a draw's program, vertex array and camera-free uniforms depend on: the mesh (by
    content), the material's and each light's numbers (by the identity of their arrays, which
    prepare makes once per set of numbers, read-only), the draw's and the frame's shader
    switches and the scene's ambient. None where an array may change (writable: made by hand)
    or is made anew every frame (a textured material)."""
    material = draw.material
    arrays = [material.ambient, material.diffuse, material.specular, material.emissive]
    for light in prepared.lights:
        arrays += (light.ambient, light.diffuse, light.specular, light.attenuation)
    if material.texture is not None or any(array.flags.writeable for array in arrays):
        return None
    return (draw.mesh.key, draw.shading, draw.two_sided, draw.plain_lengths, draw.object_index,
            material.shininess, material.alpha, prepared.blinn, prepared.viewer_at_infinity,
            tuple(output_defines.items()), prepared.global_ambient.tobytes(),
            tuple((light.kind, light.cos_cutoff, light.exponent) for light in prepared.lights),
            tuple(map(id, arrays)))


# Where each colour uniform lies in uniform_values' float32 array.
_COLOUR_SLICES = (("u_global_ambient", 0, 3), ("u_ka", 3, 6), ("u_kd", 6, 9), ("u_ke", 12, 15),
                  ("u_shininess", 15, 16), ("u_alpha", 16, 17))
_PRODUCTS = frozenset(("u_ambient_emissive", "u_diffuse_product", "u_specular_product"))

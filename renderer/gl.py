"""The GPU backend, the only module that draws with ModernGL.

A GLBackend owns one context for its lifetime and receives PreparedFrames only. It compiles a
prepared frame and its outputs once into a CompiledFrame: passes of immutable draw commands
(vertex array and program, texture, raster state, the offset of the draw's uniform block) and one
uniform buffer holding the std140 blocks of shaders/blocks.glsl (renderer/uniforms.py). A new
camera rewrites the blocks' camera parts; the same frame again re-issues the commands. Which
shader variant a draw needs is decided here, from the prepared frame's data. GPU objects are
kept by content key, least recently used released beyond a bound (docs/architecture.md, "Caches").
close() releases everything and is idempotent.
"""
from __future__ import annotations

import ctypes
import os
import weakref
from collections import OrderedDict
from contextlib import nullcontext
from typing import NamedTuple

import numpy as np

from . import limits, outputs, uniforms
from .context import ThreadGuard, create_context, forked_after_gl
from .errors import ContextError, SceneError
from .frame import Frame, linear_depth_from
from .lights import DEPTH_SLACK, LIGHT_DIRECTIONAL, LIGHT_KINDS, MAX_LIGHTS as _MAX_LIGHTS, NO_ATTENUATION
from .outputs import resolve as outputs_of
from .shaders import build_program
from .shading import OUTPUT_DEFINES
from .transforms import to_gl_each

SAMPLE_COUNTS = (1, 2, 4)
# How many of each GPU object a GLBackend keeps (the least recently used beyond are released; a
# frame that needs more keeps what it uses until another frame is compiled).
GPU_MESH_CAPACITY = 32       # meshes: vertex and index buffers, with their vertex arrays
GPU_TEXTURE_CAPACITY = 16
PROGRAM_CAPACITY = 64        # shader variants
FRAMEBUFFER_CAPACITY = 8     # (depth mode, output attachments): at most 2 x 4 exist
COMPILED_FRAME_CAPACITY = 16
SHADOW_MAP_CAPACITY = 8      # rendered shadow maps, by ShadowMap.key (kept while light and casters stay put)
FRAME_BINDING, DRAW_BINDING, SHADOW_BINDING = 0, 1, 2   # the uniform blocks' binding points
SHADOW_UNIT = 1              # light i's 2D map is on unit 1 + i, its cube map on 1 + MAX_LIGHTS + i
# A PBR draw's samplers after the base colour's (u_texture, unit 0), past the shadow maps' units:
# its other textures, then the environment's.
PBR_UNIT = SHADOW_UNIT + 2 * _MAX_LIGHTS
PBR_SAMPLERS = ("u_metallic_roughness_texture", "u_occlusion_texture", "u_emissive_texture", "u_normal_texture",
                "u_irradiance", "u_prefiltered", "u_brdf_lut", "u_environment_mipmaps")

# GL enums for the calls ModernGL does not wrap.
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
_GL_COLOR = 0x1800
_GL_FRAMEBUFFER = 0x8D40
_GL_DEPTH_ATTACHMENT = 0x8D00
_GL_TEXTURE_CUBE_MAP_POSITIVE_X = 0x8515
_GL_TEXTURE_CUBE_MAP = 0x8513
_GL_TEXTURE_COMPARE_MODE, _GL_TEXTURE_COMPARE_FUNC, _GL_COMPARE_REF_TO_TEXTURE = 0x884C, 0x884D, 0x884E
_GL_LEQUAL = 0x0203
_GL_TEXTURE_MIN_FILTER, _GL_TEXTURE_MAG_FILTER, _GL_NEAREST = 0x2801, 0x2800, 0x2600

_SOFTWARE_BIN = 64     # llvmpipe bins a frame in tiles of 64x64 pixels, one thread per tile at a time


class _RawGL:
    """The GL calls ModernGL does not wrap, resolved from the context's own loader."""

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
        # Sampler arrays' texture units (ModernGL's setter leaves an array of samplers at unit 0).
        self.use_program = function("glUseProgram", ctypes.c_uint)
        self.uniform_1iv = function("glUniform1iv", ctypes.c_int, ctypes.c_int, ctypes.POINTER(ctypes.c_int))
        # Texture parameters of a texture by name (GL 4.5): ModernGL sets compare mode and filter
        # on the 2D target only.
        self.texture_parameter = function("glTextureParameteri", ctypes.c_uint, ctypes.c_uint, ctypes.c_int)
        # A cube map face as the bound framebuffer's depth attachment (ModernGL attaches whole textures).
        self.framebuffer_texture_2d = function("glFramebufferTexture2D", ctypes.c_uint, ctypes.c_uint, ctypes.c_uint,
                                               ctypes.c_uint, ctypes.c_int)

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


# --- what the GPU is asked to do ----------------------------------------------------------------

def shader_variant(prepared, draw, output_defines: dict[str, int]) -> dict[str, object]:
    """The #defines of the program a draw needs: only the features it uses are compiled in
    (shaders/lighting.glsl lists them), plus the outputs' (outputs.shader_defines)."""
    lights = prepared.lights
    defines: dict[str, object] = {f"SHADING_{draw.shading.upper()}": True, "NUM_LIGHTS": len(lights)}
    kinds = {light.kind for light in lights}
    defines.update((kind.define, True) for kind in LIGHT_KINDS.values() if kind.define and kind.number in kinds)
    material = draw.material
    switches = {"HAS_ATTENUATION": any(tuple(light.attenuation) != NO_ATTENUATION for light in lights),
                "BLINN": prepared.blinn,
                "HAS_SPECULAR": bool((material.specular > 0).any()) and any((light.specular > 0).any()
                                                                             for light in lights),
                "TWO_SIDED": draw.two_sided, "HAS_VERTEX_COLOR": draw.mesh.colors is not None,
                "HAS_TEXTURE": material.texture is not None, "VIEWER_AT_INFINITY": prepared.viewer_at_infinity,
                "PLAIN_LENGTHS": draw.plain_lengths,
                "HAS_SHADOWS": bool(prepared.shadows) and draw.receives_shadows and bool(lights)}
    if switches["HAS_SHADOWS"]:
        maps = [shadow for shadow in prepared.shadows if shadow is not None]
        switches.update(HAS_SHADOW_2D=any(not m.cube for m in maps), HAS_SHADOW_CUBE=any(m.cube for m in maps),
                        HAS_SHADOW_POSITIONAL=any(m.kind != LIGHT_DIRECTIONAL for m in maps),
                        SHADOW_PCF=any(m.pcf_radius for m in maps))
    if material.model == "pbr":       # glTF metallic-roughness: its own switches, none of Phong's colour terms
        del switches["HAS_SPECULAR"]
        _, mr, occlusion, emissive, normal = material.pbr_textures()
        switches.update(PBR=True, ALPHA_MASK=material.alpha_mode == "mask", ALPHA_BLEND=material.alpha_mode == "blend",
                        HAS_MR_TEXTURE=mr is not None, HAS_OCCLUSION_TEXTURE=occlusion is not None,
                        HAS_EMISSIVE_TEXTURE=emissive is not None, HAS_NORMAL_TEXTURE=normal is not None,
                        UNLIT=material.unlit, HAS_ENVIRONMENT=prepared.environment is not None and not material.unlit,
                        PBR_TEXTURES=any(t is not None for t in material.pbr_textures()))
    defines.update((name, True) for name, on in switches.items() if on)
    if switches.get("HAS_ENVIRONMENT") and prepared.environment_samples:
        defines["ENVIRONMENT_SAMPLES"] = int(prepared.environment_samples)
    defines.update((OUTPUT_DEFINES[name], True) for name in (prepared.output_encoding, prepared.tonemap)
                   if name in OUTPUT_DEFINES)
    return {**defines, **output_defines}


class RasterState(NamedTuple):
    """The context state a draw needs; a draw sets what differs from the state in force."""
    reverse_z: bool = False      # depth GREATER and glClipControl's [0, 1] range; else LESS in [-1, 1]
    depth_test: bool = True
    depth_write: bool = True     # ModernGL keeps the depth mask per framebuffer: True between draws
    blend: bool = False          # SRC_ALPHA, ONE_MINUS_SRC_ALPHA (translucent draws, after the opaque)
    clockwise: bool = False      # front faces wind clockwise on screen (a mirroring model)
    cull_back: bool = False


class DrawCommand(NamedTuple):
    """One draw call: its vertex array (with its program), texture for unit 0 or None, raster
    state, and its Draw block: (the frame's uniform buffer, offset, size), or None where it reads none;
    a PBR draw's other textures as (unit, texture) pairs."""
    vertex_array: object
    texture: object
    state: RasterState
    block: tuple | None
    vertices: int = -1           # -1: every index of the vertex array's index buffer
    more_textures: tuple = ()


class Pass(NamedTuple):
    """Draw commands into one framebuffer, after clearing what `clear` names: (colour, depth,
    the output attachments to clear to their own values), or None."""
    framebuffer: object
    clear: tuple | None
    commands: tuple[DrawCommand, ...]


class CompiledFrame:
    """A prepared frame's passes, its output plan and framebuffers, and its uniform buffer: the
    Frame block at 0, one Draw block per draw after it, each on the driver's offset alignment.
    The camera-free parts (`rests`: the frame's, then each draw's, padded to the next block) are
    packed once; only `camera` changes after compiling: a weak reference to the PreparedFrame whose
    camera the buffer holds (weak: a kept frame does not keep a prepared frame's meshes alive)."""
    __slots__ = ("passes", "plan", "target", "buffer", "frame_block", "layouts", "rests", "camera",
                 "shadow_block", "shadow_layout", "shadow_rest", "shadow_textures")

    def write_camera(self, prepared) -> None:
        """Rewrite the camera parts of every block: the frame's, then each draw's matrices, then
        the Shadows block's eye-to-map matrices (where the frame has maps)."""
        frame_camera, draw_camera = self.layouts
        parts = [uniforms.frame_camera(prepared, frame_camera), self.rests[0]]
        for draw, rest in zip(prepared.draws, self.rests[1:]):
            parts += [uniforms.draw_camera(draw, draw_camera), rest]
        if self.shadow_block is not None:
            parts += [uniforms.shadow_camera(prepared, self.shadow_layout, DEPTH_SLACK), self.shadow_rest]
        self.buffer.write(b"".join(parts))
        self.camera = weakref.ref(prepared)


def _NO_CAMERA() -> None:          # a compiled frame's camera before its first write
    return None


def frame_key(prepared, names: tuple[str, ...]) -> tuple:
    """What a compiled frame depends on besides the camera, by content: the outputs, the depth
    mode, the frame's switches and colours, the lights' camera-free numbers, and each draw's mesh,
    material, shading state and object. Two prepared frames with one key differ in the camera's
    values alone (the matrices, the lights' eye-space positions and axes)."""
    return (names, prepared.reverse_z, prepared.blinn, prepared.viewer_at_infinity, prepared.background.tobytes(),
            prepared.output_encoding, prepared.tonemap, prepared.environment_background,
            None if prepared.environment is None else (prepared.environment.key, prepared.environment_intensity,
                                                       prepared.environment_rotation, prepared.environment_samples),
            prepared.global_ambient.tobytes(), tuple(light.key for light in prepared.lights),
            tuple((draw.mesh.key, draw.material.key, draw.shading, draw.two_sided, draw.cull_back, draw.mirrored,
                   draw.plain_lengths, draw.object_index, draw.receives_shadows) for draw in prepared.draws),
            tuple(None if shadow is None else (shadow.key, shadow.bias, shadow.texel, shadow.near, shadow.far)
                  for shadow in prepared.shadows))


class _Kept:
    """GPU objects by content key, least recently used first; `trim` releases those beyond the
    capacity that the frame in hand does not use."""

    def __init__(self, capacity: int, release=lambda obj: obj.release()):
        self.capacity, self.release = capacity, release
        self.objects: OrderedDict = OrderedDict()

    def get(self, key, build, used: set):
        found = self.objects.get(key)
        if found is None:
            found = self.objects[key] = build()
        else:
            self.objects.move_to_end(key)
        used.add(key)
        return found

    def trim(self, used: set) -> list:
        """Release the least recently used objects beyond the capacity, but none in `used`; the keys released."""
        released = []
        for key in list(self.objects):
            if len(self.objects) <= self.capacity:
                break
            if key not in used:
                self.release(self.objects.pop(key))
                released.append(key)
        return released

    def drop(self, keys) -> None:
        for key in keys:
            self.release(self.objects.pop(key))

    def clear(self) -> None:
        while self.objects:
            self.release(self.objects.popitem()[1])


class GLBackend:
    """The "gl" backend: `with GLBackend(640, 480) as gpu: frame = gpu.render_prepared(prepared)`.
    `context` picks the GL context: "auto" (EGL, then OSMesa), "egl" or "osmesa".

    Threads: a GLBackend serves one thread at a time, any thread. Its context is released from
    the calling thread after every frame, so threads may take turns; a call made while another
    thread is rendering with it raises RuntimeError instead of drawing garbage. For concurrent
    rendering give each thread its own Renderer, or call `renderer.render()` (thread-safe).
    Processes: in a fork() child of a process that used GL every call raises ContextError;
    start workers with the "spawn" or "forkserver" method.
    """

    name = "gl"                                  # the backend protocol (renderer.backends)

    def __init__(self, width: int = 640, height: int = 480, context: str | None = None, samples: int = 1,
                 device: int | None = None, require_gpu: bool = False):
        width, height = limits.check_size(width, height)
        if samples not in SAMPLE_COUNTS:
            raise ValueError(f"samples: must be one of {SAMPLE_COUNTS}, got {samples!r}")
        self.width, self.height, self.samples = int(width), int(height), int(samples)
        limits.check_image_size(self.width, self.height, self.samples)   # before any allocation
        self._guard = ThreadGuard("GLBackend")   # one thread at a time (see the class docstring)
        self._closed = True                      # until the context is fully set up
        self._gl = create_context(context, device=device, require_gpu=require_gpu)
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
        self._alignment = int(ctx.info["GL_UNIFORM_BUFFER_OFFSET_ALIGNMENT"])
        # The caches (docs/architecture.md): content key -> GPU object.
        self._meshes = _Kept(GPU_MESH_CAPACITY, lambda buffers: [b.release() for b in buffers])  # (vbo, ibo)
        self._arrays = _Kept(GPU_MESH_CAPACITY * 4)   # (mesh key, program key) -> VertexArray
        self._textures = _Kept(GPU_TEXTURE_CAPACITY)  # (image key, filter, wrap) -> Texture
        self._programs = _Kept(PROGRAM_CAPACITY)      # (vertex, fragment, sorted defines) -> Program
        self._targets = _Kept(FRAMEBUFFER_CAPACITY, lambda target: target.release())
        self._frames = _Kept(COMPILED_FRAME_CAPACITY, lambda frame: frame.buffer.release())   # frame_key -> CompiledFrame
        self._shadow_maps = _Kept(SHADOW_MAP_CAPACITY)   # ShadowMap.key -> _ShadowTexture (rendered)
        # The context is this backend's alone, so the state it set stays in force between frames:
        # set once here, then per draw only what differs (_use_state).
        ctx.provoking_vertex = ctx.LAST_VERTEX_CONVENTION
        ctx.blend_func = ctx.SRC_ALPHA, ctx.ONE_MINUS_SRC_ALPHA
        ctx.cull_face = "back"
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.BLEND | ctx.CULL_FACE)
        ctx.front_face = "ccw"
        ctx.depth_func = "<"
        if self._raw.clip_control is not None:
            self._raw.clip_control(_GL_LOWER_LEFT, _GL_NEGATIVE_ONE_TO_ONE)
        self._state = RasterState()
        self._blocks: dict[int, tuple] = {}      # binding point -> the (buffer, offset, size) bound there
        # `meanwhile` overlaps the rasterizing where that leaves it a core: always on a GPU; on a
        # software rasterizer (llvmpipe: a thread per CPU, 64x64-pixel bins) only while the frame
        # has fewer bins than there are CPUs, else its threads hold every core and the overlap
        # came out slower than running the CPU work first (docs/architecture.md).
        bins = -(-self.width // _SOFTWARE_BIN) * -(-self.height // _SOFTWARE_BIN)
        self._overlap = not self.info.software or bins < (os.cpu_count() or 1)
        # Mesa reads rows top first on request (GL_MESA_pack_invert): no flipped copy of the image.
        self._pack_invert = self._raw.pixel_store is not None and "GL_MESA_pack_invert" in ctx.extensions
        if self._pack_invert:
            self._raw.pixel_store(_GL_PACK_INVERT_MESA, 1)

    def _caches(self) -> tuple[_Kept, ...]:
        return self._frames, self._arrays, self._meshes, self._textures, self._programs, self._targets, self._shadow_maps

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
                    for cache in self._caches():
                        cache.clear()
            finally:
                for cache in self._caches():
                    cache.objects.clear()
                self._blocks.clear()
                self._gl.release()

    def __enter__(self) -> "GLBackend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def live_object_count(self) -> int:
        """GPU objects this backend holds (buffers, vertex arrays, textures, programs, framebuffers)."""
        return (2 * len(self._meshes.objects) + len(self._arrays.objects) + len(self._textures.objects)
                + len(self._programs.objects) + len(self._frames.objects)
                + sum(len(kept.objects) for kept in self._shadow_maps.objects.values())
                + sum(len(target.objects) for target in self._targets.objects.values()))

    # --- rendering ------------------------------------------------------------------------------
    def render_prepared(self, prepared, outputs=None, meanwhile=None) -> Frame:
        """Draw a PreparedFrame of this backend's size; the Frame holds the named `outputs`
        (renderer.outputs; default: colour only). `meanwhile()`, if given, is CPU work (the next
        view's prepare) that must not use GL: it runs after the draws are sent and before the
        read-back waits for them, overlapping the rasterizing, where that leaves it a core (a
        GPU, or a software frame of fewer 64x64 bins than CPUs); else before the draws."""
        names = outputs_of(outputs)
        guard = self._guard
        guard.acquire("render_prepared")
        try:
            if self._closed:
                raise RuntimeError("GLBackend: render after close()")
            if prepared.width != self.width or prepared.height != self.height:
                raise ValueError(f"prepared frame is {prepared.width}x{prepared.height}, "
                                 f"renderer is {self.width}x{self.height}")
            self._gl.make_current()
            try:
                return self._render(prepared, names, meanwhile)
            finally:
                self._gl.release_current()       # so the next frame may come from another thread
        finally:
            guard.release()

    def _render(self, prepared, names: tuple[str, ...], meanwhile) -> Frame:
        frames = self._frames.objects
        key, compiled = next(reversed(frames.items())) if frames else (None, None)
        # The frame used last holds this prepared frame's camera and outputs: this frame again, and
        # its key (one a camera was written under) is frame_key(prepared, names) without building it.
        if compiled is None or compiled.camera() is not prepared or key[0] != names:
            key = frame_key(prepared, names)
            compiled = frames.get(key)
            if compiled is None:
                compiled = self._compile(prepared, names, key)
            else:
                frames.move_to_end(key)
            if compiled.camera() is not prepared:
                compiled.write_camera(prepared)
        if meanwhile is not None and not self._overlap:
            meanwhile()                          # first: the rasterizer's threads will take every core
            meanwhile = None
        self._issue(compiled)
        return self._finish(prepared, names, compiled, meanwhile)

    def _issue(self, compiled: CompiledFrame) -> None:
        """Every pass of a compiled frame: clear, then each command with its state and blocks
        (each set where it differs from what is in force)."""
        blocks, triangles = self._blocks, self.ctx.TRIANGLES
        if blocks.get(FRAME_BINDING) != compiled.frame_block:
            self._bind(FRAME_BINDING, compiled.frame_block)
        if compiled.shadow_block is not None:
            if blocks.get(SHADOW_BINDING) != compiled.shadow_block:
                self._bind(SHADOW_BINDING, compiled.shadow_block)
            for unit, texture in compiled.shadow_textures:
                texture.use(unit)
        for step in compiled.passes:
            framebuffer = step.framebuffer
            framebuffer.use()                    # also sets the viewport, and its depth mask (True)
            if not self._state.depth_write:
                self._state = self._state._replace(depth_write=True)
            if step.clear is not None:
                colour, depth, attachments = step.clear
                framebuffer.clear(*colour, depth=depth)
                for index, output in attachments:
                    self._raw.clear_attachment(index, output)
            for command in step.commands:
                if command.state != self._state:
                    self._use_state(command.state, framebuffer)
                if command.block is not None and blocks.get(DRAW_BINDING) != command.block:
                    self._bind(DRAW_BINDING, command.block)
                if command.texture is not None:
                    command.texture.use(0)       # unit 0: every sampler's default
                for unit, texture in command.more_textures:
                    texture.use(unit)
                command.vertex_array.render(triangles, vertices=command.vertices)
            if not self._state.depth_write:      # the framebuffer's own mask stays True between passes
                self._use_state(self._state._replace(depth_write=True), framebuffer)
        target = compiled.target
        if target.colour is not target.draw:     # MSAA: the colour resolved by a blit
            self.ctx.copy_framebuffer(target.colour, target.draw)

    def _bind(self, binding: int, block: tuple) -> None:
        buffer, offset, size = block
        buffer.bind_to_uniform_block(binding, offset, size)
        self._blocks[binding] = block

    def _use_state(self, state: RasterState, framebuffer) -> None:
        """Set what differs between `state` and the state in force."""
        ctx, now = self.ctx, self._state
        if state.reverse_z != now.reverse_z:
            # Reverse-Z uses the [0, 1] clip range so that depth = n (f - z) / ((f - n) z) (n / z for
            # an infinite far plane) keeps float32's precision.
            self._raw.clip_control(_GL_LOWER_LEFT, _GL_ZERO_TO_ONE if state.reverse_z else _GL_NEGATIVE_ONE_TO_ONE)
            ctx.depth_func = ">" if state.reverse_z else "<"
        for flag, on, was in ((ctx.DEPTH_TEST, state.depth_test, now.depth_test), (ctx.BLEND, state.blend, now.blend),
                              (ctx.CULL_FACE, state.cull_back, now.cull_back)):
            if on != was:
                (ctx.enable if on else ctx.disable)(flag)
        if state.depth_write != now.depth_write:
            framebuffer.depth_mask = state.depth_write
        if state.clockwise != now.clockwise:
            ctx.front_face = "cw" if state.clockwise else "ccw"
        self._state = state

    def _finish(self, prepared, names: tuple[str, ...], compiled: CompiledFrame, meanwhile) -> Frame:
        """After the draws: `meanwhile`, the read-back and the Frame."""
        if meanwhile is not None:
            if self._raw.flush is not None:
                self._raw.flush()                # start rasterizing now, not at the read-back
            meanwhile()
        arrays = self._read(compiled.target, compiled.plan)
        if "linear_depth" in names:
            arrays["linear_depth"] = linear_depth_from(arrays["depth"], prepared.projection, prepared.reverse_z)
        if "depth" not in names:
            arrays.pop("depth", None)            # read only for linear_depth
        return Frame(**arrays, gl_renderer=self.info.renderer, projection=prepared.projection,
                     reverse_z=prepared.reverse_z)

    def _read(self, target: "_Target", plan: "_OutputPlan") -> dict[str, np.ndarray]:
        """Each output the GPU holds that the frame reads (plan.read) as a new array, row 0 at
        the top. GL's row 0 is the bottom: with GL_MESA_pack_invert the driver writes the rows
        top first straight into the result; elsewhere a flipped copy of the read."""
        arrays = {}
        for output in plan.read:
            shape = (self.height, self.width) + ((output.components,) if output.components > 1 else ())
            image = np.empty(shape, dtype=output.dtype)
            source, attachment = target.source_of(output)
            source.read_into(image, components=output.components, attachment=attachment,
                             dtype=output.read_dtype, alignment=1)
            arrays[output.name] = image if self._pack_invert else image[::-1].copy()
        return arrays

    # --- compiling --------------------------------------------------------------------------------
    def _compile(self, prepared, names: tuple[str, ...], key: tuple) -> CompiledFrame:
        """The passes and uniform buffer of a prepared frame and its outputs; then every cache
        trimmed to its bound (a compiled frame that read a released object is dropped)."""
        if prepared.reverse_z and self._raw.clip_control is None:
            raise ContextError(f"reverse_z: glClipControl (GL 4.5 / ARB_clip_control) is not available on "
                               f"{self.info.renderer}; without it reverse-Z gains little")
        self._check_shadow_sizes(prepared)
        used = {cache: set() for cache in self._caches()}
        plan = _OutputPlan(names)
        target = self._targets.get((prepared.reverse_z, plan.attachment_names), lambda: _Target(
            self.ctx, self._raw, self.width, self.height, self.samples, prepared.reverse_z, plan.extras),
            used[self._targets])
        lights = len(prepared.lights)
        compiled = CompiledFrame()
        compiled.layouts = (uniforms.layout(uniforms.FRAME_CAMERA, lights), uniforms.layout(uniforms.DRAW_CAMERA, lights))
        frame_rest, draw_rest = uniforms.layout(uniforms.FRAME_REST, lights), uniforms.layout(uniforms.DRAW_REST, lights)
        frame_size = compiled.layouts[0].struct.size + frame_rest.struct.size
        draw_size = compiled.layouts[1].struct.size + draw_rest.struct.size
        frame_stride, draw_stride = (-(-size // self._alignment) * self._alignment for size in (frame_size, draw_size))
        shadow_offset = frame_stride + draw_stride * len(prepared.draws)
        compiled.shadow_block, compiled.shadow_textures = None, ()
        shadow_size = 0
        if prepared.shadows:
            compiled.shadow_layout = uniforms.layout(uniforms.SHADOW_CAMERA, lights)
            shadow_rest = uniforms.layout(uniforms.SHADOW_REST, lights)
            compiled.shadow_rest = uniforms.shadow_rest(prepared, shadow_rest, DEPTH_SLACK)
            shadow_size = compiled.shadow_layout.struct.size + shadow_rest.struct.size
            compiled.shadow_textures = self._shadow_textures(prepared, used)
        buffer = compiled.buffer = self.ctx.buffer(reserve=shadow_offset + shadow_size)
        if shadow_size:
            compiled.shadow_block = (buffer, shadow_offset, shadow_size)
        compiled.frame_block = (buffer, 0, frame_size)
        compiled.rests = ((uniforms.frame_rest(prepared, frame_rest) + bytes(frame_stride - frame_size),)
                          + tuple(uniforms.draw_rest(prepared, draw, draw_rest) + bytes(draw_stride - draw_size)
                                  for draw in prepared.draws))
        offsets = range(frame_stride, frame_stride + draw_stride * len(prepared.draws), draw_stride)
        blocks = [(buffer, offset, draw_size) for offset in offsets]
        background = tuple(min(max(c, 0.0), 1.0) for c in prepared.output_background().tolist())  # scene validation keeps them so
        depth = 0.0 if prepared.reverse_z else 1.0
        clear = (background, depth, tuple(enumerate(plan.extras, start=1)))
        if target.outputs is target.draw:        # one sample: every output from one pass
            compiled.passes = (Pass(target.draw, clear, self._background_commands(prepared, plan.defines, used)
                                    + self._commands(prepared, blocks, plan.defines, used)),)
        else:
            # MSAA: depth, normals and IDs at each pixel centre, as at one sample, from a pass at one
            # sample (its colour is overwritten by the resolve), then the colour, multisampled.
            compiled.passes = ((self._outputs_pass(prepared, blocks, plan, target, clear, used),)
                               if plan.extras or plan.needs_depth else ())
            compiled.passes += (Pass(target.draw, (background, depth, ()), self._background_commands(prepared, {}, used)
                                     + self._commands(prepared, blocks, {}, used)),)
        compiled.plan, compiled.target, compiled.camera = plan, target, _NO_CAMERA
        self._frames.objects[key] = compiled
        used[self._frames].add(key)
        self._trim(used)
        return compiled

    def _commands(self, prepared, blocks: list, output_defines: dict, used: dict) -> tuple[DrawCommand, ...]:
        """A draw command per draw of the prepared frame, its program the variant it needs."""
        commands = []
        for draw, block in zip(prepared.draws, blocks):
            program_key, program = self._program("mesh.vert", "mesh.frag",
                                                 shader_variant(prepared, draw, output_defines), used)
            material = draw.material
            texture = None if material.texture is None else self._texture(material, used)
            more = () if material.model != "pbr" else tuple(
                (PBR_UNIT + k - 1, self._texture(material, used, image)) for k, image in enumerate(material.pbr_textures())
                if k > 0 and image is not None)
            if material.model == "pbr" and prepared.environment is not None and not material.unlit:
                more += self._environment_textures(prepared, used)
            transparent = draw.transparent
            state = RasterState(prepared.reverse_z, True, not transparent, transparent, draw.mirrored, draw.cull_back)
            commands.append(DrawCommand(self._vertex_array(draw.mesh, program_key, program, used), texture,
                                        state, block, more_textures=more))
        return tuple(commands)

    def _outputs_pass(self, prepared, blocks: list, plan: "_OutputPlan", target: "_Target", clear: tuple,
                      used: dict) -> Pass:
        """MSAA: the frame at one sample for its outputs other than colour, so that each is its pixel
        centre's, as at samples = 1, and all belong to one surface (a multisampled pass would give
        sample 0's, 0.4 px off the centre on llvmpipe). Depth alone needs only the opaque draws,
        depth only; normals and IDs need every draw with its outputs' variant."""
        if plan.extras:
            return Pass(target.outputs, clear, self._commands(prepared, blocks, plan.defines, used))
        program_key, program = self._program("depth.vert", "depth.frag", {"NUM_LIGHTS": len(prepared.lights)}, used)
        commands = tuple(DrawCommand(self._vertex_array(draw.mesh, program_key, program, used), None,
                                     RasterState(prepared.reverse_z, True, True, False, draw.mirrored, draw.cull_back),
                                     block)
                         for draw, block in zip(prepared.draws, blocks) if not draw.transparent)
        return Pass(target.outputs, clear, commands)

    def _check_shadow_sizes(self, prepared) -> None:
        """Every light's map within the GPU's largest texture (a cube map's: its largest cube map),
        before anything of the frame is made."""
        for index, shadow in enumerate(prepared.shadows):
            if shadow is None:
                continue
            name = "GL_MAX_CUBE_MAP_TEXTURE_SIZE" if shadow.cube else "GL_MAX_TEXTURE_SIZE"
            limit = int(self.ctx.info[name])
            if shadow.size > limit:
                raise SceneError(f"lights[{index}].shadow_map_size: {shadow.size} is above the GPU's largest "
                                 f"{'cube map' if shadow.cube else 'texture'} ({limit}, {self.info.renderer})")

    def _shadow_textures(self, prepared, used: dict) -> tuple:
        """(texture unit, rendered map) of each light's shadow map, rendered where not kept."""
        bound = []
        for index, shadow in enumerate(prepared.shadows):
            if shadow is None:
                continue
            kept = self._shadow_maps.get(shadow.key, lambda: self._render_shadow_map(prepared, shadow, used),
                                         used[self._shadow_maps])
            unit = SHADOW_UNIT + index + (_MAX_LIGHTS if shadow.cube else 0)
            bound.append((unit, kept.texture))
        return tuple(bound)

    def _render_shadow_map(self, prepared, shadow, used: dict) -> "_ShadowTexture":
        """A shadow map's depth passes: every caster meeting a face, depth only (the depth
        program, a Draw block per caster and face holding its light-space u_mvp), no culling."""
        ctx, size = self.ctx, shadow.size
        program_key, program = self._program("depth.vert", "depth.frag", {"NUM_LIGHTS": 0}, used)
        block_size = uniforms.layout(uniforms.DRAW_CAMERA, 0).struct.size + uniforms.layout(uniforms.DRAW_REST, 0).struct.size
        stride = -(-block_size // self._alignment) * self._alignment
        draws = [(face, k) for face, (_, meeting) in enumerate(shadow.faces) for k in meeting]
        matrices = to_gl_each([shadow.faces[face][0] @ prepared.casters[k].model for face, k in draws])
        buffer = ctx.buffer(b"".join(m + bytes(stride - len(m)) for m in matrices))
        kept = _ShadowTexture()
        try:
            if shadow.cube:
                texture = kept.own(ctx.depth_texture_cube((size, size)))
                framebuffer = kept.own(ctx.framebuffer(depth_attachment=kept.own(ctx.depth_renderbuffer((1, 1)))))
                framebuffer.viewport = (0, 0, size, size)
            else:
                texture = kept.own(ctx.depth_texture((size, size)))
                texture.repeat_x = texture.repeat_y = False
                framebuffer = kept.own(ctx.framebuffer(depth_attachment=texture))
            texture.compare_func = "<="          # shadow samplers: lit where the point's depth <= the stored one
            texture.filter = (ctx.NEAREST, ctx.NEAREST)
            if shadow.cube:                      # ModernGL sets these on the 2D target only: set on the cube's
                if self._raw.texture_parameter is None:
                    raise ContextError(f"shadows: point lights need glTextureParameteri (GL 4.5), not on "
                                       f"{self.info.renderer}")
                for name, value in ((_GL_TEXTURE_COMPARE_MODE, _GL_COMPARE_REF_TO_TEXTURE),
                                    (_GL_TEXTURE_COMPARE_FUNC, _GL_LEQUAL), (_GL_TEXTURE_MIN_FILTER, _GL_NEAREST),
                                    (_GL_TEXTURE_MAG_FILTER, _GL_NEAREST)):
                    self._raw.texture_parameter(texture.glo, name, value)
            kept.texture = texture
            state = RasterState()
            for face in range(len(shadow.faces)):
                framebuffer.use()
                self._state = self._state._replace(depth_write=True)
                if shadow.cube:
                    self._raw.framebuffer_texture_2d(_GL_FRAMEBUFFER, _GL_DEPTH_ATTACHMENT,
                                                     _GL_TEXTURE_CUBE_MAP_POSITIVE_X + face, texture.glo, 0)
                framebuffer.clear(depth=1.0)
                if state != self._state:
                    self._use_state(state, framebuffer)
                for slot, (drawn_face, k) in enumerate(draws):
                    if drawn_face != face:
                        continue
                    self._bind(DRAW_BINDING, (buffer, slot * stride, block_size))
                    self._vertex_array(prepared.casters[k].mesh, program_key, program, used).render(ctx.TRIANGLES)
            error = ctx.error                    # a map the driver could not allocate reads as all shadow
            if error != "GL_NO_ERROR":
                raise SceneError(f"lights[{shadow.light_index}].shadow_map_size: the GPU could not make a shadow map "
                                 f"of {size} ({error}, {self.info.renderer}); use a smaller one")
        except BaseException:
            kept.release()
            raise
        finally:
            buffer.release()
            self._blocks.pop(DRAW_BINDING, None)
        return kept

    def _trim(self, used: dict) -> None:
        """Each cache back to its bound. A vertex array goes with its mesh or program; a compiled
        frame that read anything released is dropped (all but the one in hand: they are rare)."""
        released_meshes = self._meshes.trim(used[self._meshes])
        released_programs = self._programs.trim(used[self._programs])
        self._arrays.drop([key for key in self._arrays.objects
                           if key[0] in released_meshes or key[1] in released_programs])
        released = [released_meshes, released_programs, self._arrays.trim(used[self._arrays]),
                    self._textures.trim(used[self._textures]), self._targets.trim(used[self._targets]),
                    self._shadow_maps.trim(used[self._shadow_maps])]
        if any(released):
            self._frames.drop([key for key in self._frames.objects if key not in used[self._frames]])
        else:
            self._frames.trim(used[self._frames])

    def _program(self, vertex: str, fragment: str, defines: dict, used: dict):
        key = (vertex, fragment, tuple(sorted(defines.items())))

        def build():
            program = build_program(self.ctx, vertex, fragment, defines)
            for name, binding in (("Frame", FRAME_BINDING), ("Draw", DRAW_BINDING), ("Shadows", SHADOW_BINDING)):
                if program.get(name, None) is not None:
                    program[name].binding = binding
            lights = int(defines.get("NUM_LIGHTS", 0))
            for name, first in (("u_shadow_maps", SHADOW_UNIT), ("u_shadow_cubes", SHADOW_UNIT + _MAX_LIGHTS)):
                samplers = program.get(name, None)
                if samplers is not None:          # each on its own unit: two sampler types never share one
                    self._raw.use_program(program.glo)
                    units = (ctypes.c_int * lights)(*range(first, first + lights))
                    self._raw.uniform_1iv(samplers.location, lights, units)
                    self._raw.use_program(0)
            for unit, sampler in enumerate(PBR_SAMPLERS, start=PBR_UNIT):
                if program.get(sampler, None) is not None:
                    program[sampler].value = unit
            return program
        return key, self._programs.get(key, build, used[self._programs])

    def _vertex_array(self, mesh, program_key, program, used: dict):
        def buffers():
            # Interleaved per vertex: position (3 floats), normal (3), then the RGBA colour (4), the
            # texture coordinates (2) and the tangent with its handedness (4) if any.
            columns = [mesh.positions, mesh.normals] + [a for a in (mesh.colors, mesh.uvs, mesh.tangents) if a is not None]
            interleaved = np.hstack(columns).astype("f4", copy=False)   # float32 already: no second copy
            return self.ctx.buffer(interleaved.tobytes()), self.ctx.buffer(mesh.indices.tobytes())
        vbo, ibo = self._meshes.get(mesh.key, buffers, used[self._meshes])

        def vertex_array():
            # An attribute the variant compiled out (in_normal without lights) is skipped, not bound.
            attributes = [("in_position", 3), ("in_normal", 3)] + ([("in_color", 4)] if mesh.colors is not None else []) \
                + ([("in_uv", 2)] if mesh.uvs is not None else []) + ([("in_tangent", 4)] if mesh.tangents is not None else [])
            bound = [name for name, _ in attributes if program.get(name, None) is not None]
            formats = " ".join(f"{size}f" if name in bound else f"{size}x4" for name, size in attributes)
            return self.ctx.vertex_array(program, [(vbo, formats, *bound)], index_buffer=ibo, index_element_size=4)
        return self._arrays.get((mesh.key, program_key), vertex_array, used[self._arrays])

    def _background_commands(self, prepared, output_defines: dict, used: dict) -> tuple:
        """background = "environment": a draw of one triangle over the viewport before the
        objects (shaders/background.frag), the environment at its full size on unit 0; else none."""
        if not prepared.environment_background:
            return ()
        defines = {"NUM_LIGHTS": len(prepared.lights), "ENVIRONMENT_BACKGROUND": True, **output_defines}
        defines.update((name, True) for name, on in (("VIEWER_AT_INFINITY", prepared.viewer_at_infinity),
                                                     ("REVERSE_Z", prepared.reverse_z)) if on)
        defines.update((OUTPUT_DEFINES[name], True) for name in (prepared.output_encoding, prepared.tonemap)
                       if name in OUTPUT_DEFINES)
        program_key, program = self._program("background.vert", "background.frag", defines, used)
        if program.get("u_size", None) is not None:
            program["u_size"].value = (float(self.width), float(self.height))
        array = self._arrays.get(("background", program_key), lambda: self.ctx.vertex_array(program, []),
                                 used[self._arrays])
        radiance = prepared.environment.radiance

        def upload():
            texture = self.ctx.texture((radiance.shape[1], radiance.shape[0]), 3,
                                       np.ascontiguousarray(radiance[::-1]).tobytes(), dtype="f4")
            texture.filter = (self.ctx.LINEAR, self.ctx.LINEAR)
            texture.repeat_x, texture.repeat_y = True, False
            return texture
        texture = self._textures.get(("environment", prepared.environment.key, "full"), upload, used[self._textures])
        state = RasterState(prepared.reverse_z, depth_test=False, depth_write=False)
        return (DrawCommand(array, texture, state, None, vertices=3),)

    def _environment_textures(self, prepared, used: dict) -> tuple:
        """The environment's irradiance map, prefiltered layers (a texture array) and BRDF table
        as float textures on units PBR_UNIT + 4 to + 6, bilinear, repeating in u and clamped in v, uploaded
        once per environment (the maps' rows reversed: GL's t = 0 is the bottom). With
        environment_samples, the radiance at its full size with GL-built mipmaps (trilinear) on
        PBR_UNIT + 7 instead of the prefiltered layers."""
        inputs, key = prepared.prefiltered, prepared.environment.key

        def upload(which):
            if which == "mipmapped":
                radiance = prepared.environment.radiance
                texture = self.ctx.texture((radiance.shape[1], radiance.shape[0]), 3,
                                           np.ascontiguousarray(radiance[::-1]).tobytes(), dtype="f4")
                texture.build_mipmaps()
                texture.filter = (self.ctx.LINEAR_MIPMAP_LINEAR, self.ctx.LINEAR)
                texture.repeat_x, texture.repeat_y = True, False
                return texture
            if which == "specular":
                layers = np.ascontiguousarray(inputs.specular[:, ::-1])
                texture = self.ctx.texture_array((layers.shape[2], layers.shape[1], layers.shape[0]), 3,
                                                  layers.tobytes(), dtype="f4")
            else:       # the table's rows are roughness upwards from t = 0 (not an image: not reversed)
                image = np.ascontiguousarray(inputs.irradiance[::-1] if which == "irradiance" else inputs.lut)
                texture = self.ctx.texture((image.shape[1], image.shape[0]), 3, image.tobytes(), dtype="f4")
            texture.filter = (self.ctx.LINEAR, self.ctx.LINEAR)
            texture.repeat_x, texture.repeat_y = which != "lut", False
            return texture
        return tuple((unit, self._textures.get(("environment", key, which), lambda w=which: upload(w),
                                               used[self._textures]))
                     for unit, which in ((PBR_UNIT + 4, "irradiance"),
                                         (PBR_UNIT + 7, "mipmapped") if prepared.environment_samples
                                         else (PBR_UNIT + 5, "specular"), (PBR_UNIT + 6, "lut")))

    def _texture(self, material, used: dict, image=None):
        """The material's texture (or its `image`, another of its textures) on the GPU, uploaded
        once per (content, filter, wrap). Row 0 of the image is its top; GL's first row is t = 0,
        the bottom, so the rows go up reversed."""
        image = material.texture if image is None else image

        def upload():
            rgba = image.rgba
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
            return texture
        key = (image.key, material.texture_filter, material.texture_wrap)
        return self._textures.get(key, upload, used[self._textures])


class _ShadowTexture:
    """A rendered shadow map: its depth texture (2D or cube) and the objects that drew it."""

    def __init__(self):
        self.objects: list = []
        self.texture = None

    def own(self, obj):
        self.objects.append(obj)
        return obj

    def release(self) -> None:
        for obj in reversed(self.objects):
            obj.release()

    def __len__(self) -> int:
        return len(self.objects)


class _OutputPlan:
    """What a set of resolved output names asks of a frame: the outputs with attachments of
    their own, their shader defines, whether depth is resolved, and the outputs read back
    (depth too where a derived output needs it)."""
    __slots__ = ("extras", "attachment_names", "defines", "needs_depth", "read")

    def __init__(self, names: tuple[str, ...]):
        self.extras = outputs.attachments(names)
        self.attachment_names = tuple(output.name for output in self.extras)
        self.defines = outputs.shader_defines(names)
        self.needs_depth = outputs.needs_depth(names)
        read = [outputs.OUTPUTS[name] for name in names if outputs.OUTPUTS[name].source != "derived"]
        if self.needs_depth and "depth" not in names:
            read.append(outputs.OUTPUTS["depth"])
        self.read = tuple(read)


class _Target:
    """The framebuffers of one (depth mode, set of outputs). At one sample, one framebuffer: the
    RGBA8 colour (attachment 0), each output's own colour attachment (1, 2, ...:
    outputs.attachments) and the depth buffer. With MSAA, the multisampled colour and depth the
    colour is drawn into (`draw`), and single-sample storage: the resolved colour (`colour`), and
    a framebuffer of the same colour storage with the outputs' attachments and a depth buffer
    (`outputs`) that the frame's pass at one sample draws into before the colour is resolved."""

    def __init__(self, ctx, raw: _RawGL, width: int, height: int, samples: int, reverse_z: bool,
                 extras: tuple[outputs.Output, ...]):
        size = (width, height)
        self.objects: list = []                  # every GL object here, for release and counting
        own = self._own

        def colour_and_depth(samples: int):
            depth = own(ctx.depth_renderbuffer(size, samples=samples))
            if reverse_z:
                raw.float_depth(depth, samples, *size)
            return own(ctx.renderbuffer(size, components=4, samples=samples)), depth

        colour, depth = colour_and_depth(0)
        storage = [own(ctx.renderbuffer(size, o.storage[1], dtype=o.storage[0])) for o in extras]
        self.outputs = own(ctx.framebuffer(color_attachments=[colour, *storage], depth_attachment=depth))
        self.attachment = {o.name: index for index, o in enumerate(extras, start=1)}
        if samples > 1:
            many_colour, many_depth = colour_and_depth(samples)
            self.draw = own(ctx.framebuffer(color_attachments=[many_colour], depth_attachment=many_depth))
            self.colour = own(ctx.framebuffer(color_attachments=[colour]))
        else:
            self.draw = self.colour = self.outputs

    def _own(self, obj):
        self.objects.append(obj)
        return obj

    def release(self) -> None:
        for obj in self.objects:
            obj.release()

    def source_of(self, output: outputs.Output) -> tuple[object, int]:
        """(framebuffer, attachment index for ModernGL's read: -1 the depth attachment) of `output`."""
        if output.source == "attachment":
            return self.outputs, self.attachment[output.name]
        return (self.outputs, -1) if output.source == "depth" else (self.colour, 0)

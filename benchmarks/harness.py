"""A bare harness around the renderer's own shaders, for measuring one saving at a time
(a shader variant, a resolve blit): the renderer's programs and uniform values with nothing
else of its frame loop. Not the floor: that one shares no code with the renderer.
"""
from __future__ import annotations

import numpy as np


def upload_uniforms(program, prepared, draw) -> None:
    """Write every uniform of one draw into `program` (no caching: programs outside a Renderer);
    a uniform the variant compiled out is absent and skipped."""
    from renderer.gl import uniform_values

    for name, data in uniform_values(prepared, draw):
        uniform = program.get(name, None)
        if uniform is not None:
            uniform.write(data)


class ShaderHarness:
    """The renderer's shader variant of each draw (or `defines(prepared, draw)`), uniforms set
    once; a frame is clear, draw, (resolve), read into a preallocated array (rows bottom first).
    `edit_fragment(source)`, if given, rewrites the expanded fragment shader (one change measured);
    `extra_uniforms(prepared, draw)`, (name, bytes) pairs, sets uniforms only the edit reads."""

    def __init__(self, prepared, backend=None, defines=None, uniform_frame=None, force_resolve: bool = False,
                 samples: int = 1, edit_fragment=None, extra_uniforms=None):
        from renderer.context import create_context
        from renderer.shaders import expand

        self.gl = create_context(backend)
        ctx = self.ctx = self.gl.ctx
        self.draws = []
        for draw in prepared.draws:
            variant = defines(prepared, draw) if defines else prepared.defines(draw)
            fragment = expand("mesh.frag", variant)[0]
            program = ctx.program(vertex_shader=expand("mesh.vert", variant)[0],
                                  fragment_shader=edit_fragment(fragment) if edit_fragment else fragment)
            upload_uniforms(program, uniform_frame or prepared, draw)
            for name, data in extra_uniforms(prepared, draw) if extra_uniforms else ():
                if program.get(name, None) is not None:
                    program[name].write(data)
            vbo = ctx.buffer(np.hstack([draw.mesh.positions, draw.mesh.normals]).astype("f4").tobytes())
            ibo = ctx.buffer(draw.mesh.indices.tobytes())
            layout = ((vbo, "3f 3f", "in_position", "in_normal") if program.get("in_normal", None) is not None
                      else (vbo, "3f 3x4", "in_position"))
            vao = ctx.vertex_array(program, [layout], index_buffer=ibo, index_element_size=4)
            self.draws.append((vao, ctx.DEPTH_TEST | (ctx.CULL_FACE if draw.cull_back else 0)))
        size, s = (prepared.width, prepared.height), (samples if samples > 1 else 0)
        self.fbo = ctx.framebuffer([ctx.renderbuffer(size, 4, samples=s)], ctx.depth_renderbuffer(size, samples=s))
        # Colour only, as the renderer resolves a colour frame (and the floor does).
        self.resolve = ctx.framebuffer([ctx.renderbuffer(size, 4)]) if force_resolve or s else None
        self.background = tuple(float(c) for c in prepared.background)
        self.out = np.empty((prepared.height, prepared.width, 4), np.uint8)

    def frame(self) -> np.ndarray:
        self.gl.make_current()
        self.fbo.use()
        self.fbo.clear(*self.background, depth=1.0)
        for vao, flags in self.draws:
            self.ctx.enable_only(flags)
            vao.render()
        source = self.fbo
        if self.resolve is not None:
            self.ctx.copy_framebuffer(self.resolve, self.fbo)
            source = self.resolve
        source.read_into(self.out, components=4, alignment=1)
        return self.out

    def close(self) -> None:
        self.gl.release()

"""The colour products lighting.glsl takes ready-made (ke + ka Ga, kd Ld, ks Ls: renderer.uniforms
forms them once per draw on the CPU, in the Draw block) against the same shaders forming them per
vertex or fragment themselves: the float32 colours of every pixel, before 8-bit rounding, bit for bit."""
from __future__ import annotations

import numpy as np
import pytest

import renderer
from renderer import uniforms
from renderer.gl import shader_variant
from renderer.prepare import prepare_frame
from renderer.scene import Scene
from renderer.shaders import expand

SIZE = 96

SPOT = {"type": "spot", "position": [0.3, 3.0, 0.2], "direction": [0.1, -1.0, 0.05], "cutoff": 25.0,
        "exponent": 8.0, "diffuse": [1.0, 0.7, 0.3], "specular": [0.9, 1.0, 0.8], "ambient": [0.05, 0.04, 0.03],
        "attenuation": [1.0, 0.05, 0.02]}
DIRECTIONAL = {"type": "directional", "direction": [-0.3, -1.0, -0.2], "diffuse": [0.3, 0.4, 0.9],
               "specular": [0.7, 0.6, 0.5], "ambient": [0.01, 0.02, 0.03]}
POINT = {"type": "point", "position": [-1.5, 1.2, 0.8], "ambient": [0.1, 0.1, 0.2], "diffuse": [1.0, 0.9, 0.8],
         "specular": [0.3, 1.0, 0.6], "attenuation": [0.2, 0.2, 0.25]}


def eight_points():
    rng = np.random.default_rng(1)
    return [{"type": "point", "position": (rng.uniform(-3, 3, 3) + [0, 3, 0]).tolist(),
             "ambient": rng.uniform(0, 0.1, 3).tolist(), "diffuse": rng.uniform(0, 1, 3).tolist(),
             "specular": rng.uniform(0, 1, 3).tolist()} for _ in range(8)]


def lit_scene(mesh="sphere", shading="phong", lighting="phong", lights=(POINT,), material=None) -> Scene:
    material = material or {"ambient": [0.1, 0.05, 0.05], "diffuse": [0.7, 0.5, 0.3], "specular": [0.9, 0.8, 0.9],
                            "emissive": [0.02, 0.0, 0.03], "shininess": 40.0}
    return Scene.from_dict({
        "background": [0, 0, 0, 0], "ambient": [0.05, 0.08, 0.05], "lighting": lighting,
        "camera": {"eye": [0.8, 1.6, 2.2], "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 60.0, "near": 0.5, "far": 20.0},
        "lights": list(lights), "materials": {"m": material},
        "objects": [{"mesh": mesh, "material": "m", "shading": shading}]})


def textured_plane(shading: str) -> Scene:
    """A plane with a texture and per-vertex colours: a base colour that varies, so that only
    ks Ls is taken ready-made."""
    rgba = np.random.default_rng(2).integers(0, 256, (8, 8, 4), dtype=np.uint8)
    rgba[..., 3] = 255
    colours = np.array([[255, 200, 100, 255], [90, 255, 30, 255], [255, 255, 255, 255], [10, 120, 250, 255]], np.uint8)
    mesh = renderer.Mesh([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], [[0, 1, 2], [0, 2, 3]],
                         normals=np.tile([0, 1, 0], (4, 1)), uvs=[[0, 0], [1, 0], [1, 1], [0, 1]], colors=colours)
    return lit_scene(mesh, shading, lights=[POINT, SPOT, DIRECTIONAL], material={
        "ambient": [0.1, 0.05, 0.05], "diffuse": [0.7, 0.5, 0.3], "specular": [0.9, 0.8, 0.9],
        "emissive": [0.02, 0.0, 0.03], "shininess": 40.0, "texture": rgba, "texture_filter": "nearest"})


def scenes() -> dict:
    """Name -> a function making the scene (made in the test, not at collection)."""
    from renderer.resources import default_scene_path
    from renderer.scene import as_scene

    made = {"teapot": lambda: as_scene(default_scene_path())}
    for shading in ("phong", "gouraud", "flat"):
        for lighting in ("phong", "blinn"):
            made[f"sphere {shading} {lighting}"] = lambda s=shading, l=lighting: lit_scene(shading=s, lighting=l)
            made[f"sphere {shading} {lighting}, spot + directional + point"] = (
                lambda s=shading, l=lighting: lit_scene(shading=s, lighting=l, lights=[SPOT, DIRECTIONAL, POINT]))
        made[f"sphere {shading}, eight lights"] = lambda s=shading: lit_scene(shading=s, lights=eight_points())
        made[f"textured plane {shading}"] = lambda s=shading: textured_plane(s)
    return made


SCENES = scenes()


# The products as the shaders form them, where they are used, and the operands only those forms read.
_PRODUCTS_IN_SHADER = (("= u_ambient_emissive;", "= u_ke + u_ka * u_global_ambient;"),
                       ("u_diffuse_product[i]", "(u_kd * u_light_diffuse[i])"),
                       ("u_specular_product[i]", "(u_ks * u_light_specular[i])"))
_PRODUCT_OPERANDS = ("layout(std140) uniform Draw {", "uniform vec3 u_ks;\n#if NUM_LIGHTS > 0\n"
                     "uniform vec3 u_light_specular[NUM_LIGHTS];\n#endif\nlayout(std140) uniform Draw {")


def products_in_shader(source: str) -> str:
    """A vertex or fragment shader `source` with the colour products formed where they are used."""
    for ready_made, formed in (_PRODUCT_OPERANDS, *_PRODUCTS_IN_SHADER):
        if ready_made not in source:
            raise ValueError(f"products_in_shader: the shader has no {ready_made!r}")
        source = source.replace(ready_made, formed)
    return source


def float_colours(ctx, prepared, in_shader_products: bool) -> np.ndarray:
    """Every draw of `prepared` into an RGBA32F attachment (the shaders' colours unrounded), its
    blocks packed as a GLBackend packs them. Nothing is released: the context is the test's own."""
    fbo = ctx.framebuffer([ctx.renderbuffer((SIZE, SIZE), 4, dtype="f4")], ctx.depth_renderbuffer((SIZE, SIZE)))
    fbo.use()
    fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
    ctx.provoking_vertex = ctx.LAST_VERTEX_CONVENTION
    count = len(prepared.lights)
    frame_camera, frame_rest, draw_camera, draw_rest = (uniforms.layout(part, count) for part in (
        uniforms.FRAME_CAMERA, uniforms.FRAME_REST, uniforms.DRAW_CAMERA, uniforms.DRAW_REST))
    ctx.buffer(uniforms.frame_camera(prepared, frame_camera) + uniforms.frame_rest(prepared, frame_rest)) \
        .bind_to_uniform_block(0)
    for draw in prepared.draws:
        sources = [expand(name, shader_variant(prepared, draw, {}))[0] for name in ("mesh.vert", "mesh.frag")]
        if in_shader_products:          # both stages: Gouraud and flat shade per vertex
            sources = [products_in_shader(source) for source in sources]
        program = ctx.program(vertex_shader=sources[0], fragment_shader=sources[1])
        program["Frame"].binding, program["Draw"].binding = 0, 1
        ctx.buffer(uniforms.draw_camera(draw, draw_camera) + uniforms.draw_rest(prepared, draw, draw_rest)) \
            .bind_to_uniform_block(1)
        operands = [("u_ks", draw.material.specular), ("u_light_specular", [light.specular for light in prepared.lights])]
        for name, value in operands if in_shader_products else ():
            if program.get(name, None) is not None:
                program[name].write(np.asarray(value, "f4").tobytes())
        mesh = draw.mesh
        attributes = [(name, array) for name, array in (("in_position", mesh.positions), ("in_normal", mesh.normals),
                                                        ("in_color", mesh.colors), ("in_uv", mesh.uvs))
                      if array is not None]
        used = [name for name, _ in attributes if program.get(name, None) is not None]
        formats = " ".join(f"{a.shape[1]}f" if name in used else f"{a.shape[1]}x4" for name, a in attributes)
        vbo = ctx.buffer(np.hstack([a for _, a in attributes]).astype("f4").tobytes())
        ibo = ctx.buffer(mesh.indices.astype("u4").tobytes())
        vao = ctx.vertex_array(program, [(vbo, formats, *used)], index_buffer=ibo, index_element_size=4)
        if draw.material.texture is not None:
            rgba = draw.material.texture.rgba
            texture = ctx.texture((rgba.shape[1], rgba.shape[0]), 4, np.ascontiguousarray(rgba).tobytes(), alignment=1)
            texture.filter = (ctx.NEAREST, ctx.NEAREST)
            texture.use(0)
        ctx.enable_only(ctx.DEPTH_TEST | (ctx.CULL_FACE if draw.cull_back else 0))
        vao.render()
    colours = np.empty((SIZE, SIZE, 4), np.float32)
    fbo.read_into(colours, components=4, dtype="f4", alignment=1)
    return colours


@pytest.mark.parametrize("name", SCENES)
def test_ready_made_products_give_the_shaders_own_bits(backend, gl_factory, name):
    ctx = gl_factory.context(backend).ctx
    prepared = prepare_frame(SCENES[name](), SIZE, SIZE)
    ready_made = float_colours(ctx, prepared, in_shader_products=False)
    formed_in_shader = float_colours(ctx, prepared, in_shader_products=True)
    drawn = ready_made[..., 3] > 0
    assert drawn.mean() > 0.2 and np.ptp(ready_made[drawn][:, :3]) > 0.3, "too little drawn, or flat"
    differing = (ready_made.view(np.uint32) != formed_in_shader.view(np.uint32)).any(axis=-1)
    assert not differing.any(), f"{int(differing.sum())} pixels differ; first at {np.argwhere(differing)[0]}"


def test_a_shader_without_a_product_is_an_error_not_an_unchanged_comparison():
    prepared = prepare_frame(lit_scene(), 8, 8)
    source = expand("mesh.frag", shader_variant(prepared, prepared.draws[0], {}))[0]
    assert products_in_shader(source).count("u_ks * u_light_specular[i]") == 2     # shade and shade_parts
    with pytest.raises(ValueError, match="has no 'u_diffuse_product"):
        products_in_shader(source.replace("u_diffuse_product[i]", "u_kd"))

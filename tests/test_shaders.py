"""Shader sources: #include expansion, #define injection after #version, #line mapping of
compiler messages back to files, and one program per variant."""
from __future__ import annotations

import pytest

from renderer import shaders
from renderer.errors import ShaderError
from renderer.shading import GLSL_CONSTANTS


@pytest.fixture
def shader_files(tmp_path, monkeypatch):
    """A private shaders/ folder."""
    monkeypatch.setattr(shaders, "shaders_dir", lambda: tmp_path)
    return tmp_path


def test_defines_follow_version_and_lines_point_at_files(shader_files):
    (shader_files / "common.glsl").write_text("float twice(float x) { return 2.0 * x; }\n")
    (shader_files / "a.vert").write_text('#version 330 core\n#include "common.glsl"\nvoid main() {}\n')
    source, files = shaders.expand("a.vert", {"NUM_LIGHTS": 2, "BLINN": True})
    lines = source.splitlines()
    n = len(GLSL_CONSTANTS) + 2                    # the shared constants join the variant's defines
    assert lines[0] == "#version 330 core"
    assert "#define BLINN" in lines[1:n + 1] and "#define NUM_LIGHTS 2" in lines[1:n + 1]
    assert lines[1:n + 1] == sorted(lines[1:n + 1], key=lambda line: line.split()[1])
    assert files == ["a.vert", "common.glsl"]
    # main file line 2 is the include: the included text is source string 1 from its line 1,
    # and main resumes at its line 3
    assert lines[n + 1] == "#line 2 0"
    assert lines[n + 2:n + 5] == ["#line 1 1", "float twice(float x) { return 2.0 * x; }", "#line 3 0"]


def test_glsl_constants_come_from_python_only():
    """The light kind numbers, MIN_LENGTH, POSITION_REL_EPS and the PBR constants reach every shader as defines made
    from the Python values, and no shader file defines them itself: GLSL and NumPy cannot drift."""
    from renderer import lights, shading

    assert GLSL_CONSTANTS == {"LIGHT_POINT": lights.LIGHT_POINT, "LIGHT_DIRECTIONAL": lights.LIGHT_DIRECTIONAL,
                              "LIGHT_SPOT": lights.LIGHT_SPOT, "MIN_LENGTH": shading.MIN_LENGTH,
                              "POSITION_REL_EPS": shading.POSITION_REL_EPS, "PBR_MIN_ALPHA": shading.PBR_MIN_ALPHA,
                              "PBR_DIELECTRIC_F0": shading.PBR_DIELECTRIC_F0,
                              "PREFILTER_LAYERS": shading.PREFILTER_LAYERS, "BRDF_LUT_SIZE": shading.BRDF_LUT_SIZE,
                              "ENVIRONMENT_LOD_BIAS": shading.ENVIRONMENT_LOD_BIAS}
    for name in ("mesh.vert", "mesh.frag"):
        source, _ = shaders.expand(name, {"NUM_LIGHTS": 1})
        for key, value in GLSL_CONSTANTS.items():
            defined = [line for line in source.splitlines() if line.startswith(f"#define {key} ")]
            assert defined == [f"#define {key} {value}"]
            assert float(defined[0].split()[2]) == value      # the literal reads back exactly
    for path in shaders.shaders_dir().glob("*.*"):
        text = path.read_text()
        assert not any(f"#define {key}" in text for key in GLSL_CONSTANTS), path.name


def test_compile_error_names_the_included_file_and_line(shader_files, renderer_for):
    (shader_files / "broken.glsl").write_text("float ok() { return 1.0; }\nfloat bad() { return undefined_name; }\n")
    (shader_files / "b.vert").write_text('#version 330 core\n#include "broken.glsl"\n'
                                         "void main() { gl_Position = vec4(bad()); }\n")
    (shader_files / "b.frag").write_text("#version 330 core\nout vec4 f_color;\nvoid main() { f_color = vec4(1.0); }\n")
    renderer = renderer_for(8, 8)
    renderer.backend._gl.make_current()          # another backend's context may be current
    ctx = renderer.backend.ctx
    with pytest.raises(ShaderError) as error:
        shaders.build_program(ctx, "b.vert", "b.frag", {"X": 1})
    message = str(error.value)
    assert "b.vert + b.frag" in message and "X=1" in message
    assert "broken.glsl:2" in message, message          # Mesa reports 1:2(...): file 1, line 2


def test_nested_include_and_missing_version_are_errors(shader_files):
    (shader_files / "inner.glsl").write_text("// nothing\n")
    (shader_files / "outer.glsl").write_text('#include "inner.glsl"\n')
    (shader_files / "c.vert").write_text('#version 330 core\n#include "outer.glsl"\n')
    with pytest.raises(ShaderError, match="nested #include"):
        shaders.expand("c.vert")
    (shader_files / "d.vert").write_text("void main() {}\n")
    with pytest.raises(ShaderError, match="#version"):
        shaders.expand("d.vert")


def test_shipped_shaders_compile_in_every_variant_the_renderer_uses(renderer_for):
    """Every combination of the defines PreparedFrame.defines can produce compiles and links."""
    import itertools

    renderer = renderer_for(8, 8)
    renderer.backend._gl.make_current()
    ctx = renderer.backend.ctx
    for shading, lights, flags in itertools.product(
            ("FLAT", "GOURAUD", "PHONG"), (0, 1, 8),
            itertools.product((False, True), repeat=3)):
        defines = {f"SHADING_{shading}": True, "NUM_LIGHTS": lights}
        for name, on in zip(("BLINN", "TWO_SIDED", "VIEWER_AT_INFINITY"), flags):
            if on:
                defines[name] = True
        if lights:
            defines.update(HAS_DIRECTIONAL=True, HAS_SPOT=True, HAS_ATTENUATION=True, HAS_SPECULAR=True)
        shaders.build_program(ctx, "mesh.vert", "mesh.frag", defines).release()

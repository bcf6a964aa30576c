"""GLSL sources: program text from shaders/ (found through renderer.resources).

Reads .vert/.frag files, expands `#include "file"`, puts `#define` lines (the variant's and
shading.GLSL_CONSTANTS) right after `#version` followed by `#line`, so compiler messages point at the right file and line,
and wraps compile errors in ShaderError with file, stage and log. The files are read for each
program built (a GLBackend keeps its programs).
"""
from __future__ import annotations

import re

from .errors import ShaderError
from .resources import shaders_dir
from .shading import GLSL_CONSTANTS

_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$')


def _read(name: str) -> str:
    path = shaders_dir() / name
    if not path.is_file():
        raise ShaderError(f"shaders: file not found: {path}")
    return path.read_text()


def expand(name: str, defines: dict[str, object] | tuple = ()) -> tuple[str, list[str]]:
    """Full source text of shader file `name` and the list of file names by GLSL source number.

    `#line L S` directives keep (line L, source string S) pointing at the original files;
    S indexes the returned list.
    """
    defines = {**GLSL_CONSTANTS, **dict(defines)}     # the constants every shader shares with NumPy
    files: list[str] = [name]
    lines = _read(name).splitlines()
    if not lines or not lines[0].startswith("#version"):
        raise ShaderError(f"shaders: {name}: the first line must be #version")
    out = [lines[0]]
    for key, value in sorted(dict(defines).items()):
        out.append(f"#define {key} {value}" if value is not None and value is not True else f"#define {key}")
    out.append("#line 2 0")
    for number, line in enumerate(lines[1:], start=2):
        match = _INCLUDE.match(line)
        if not match:
            out.append(line)
            continue
        included = match.group(1)
        if _INCLUDE.search(_read(included)):
            raise ShaderError(f"shaders: {included}: nested #include is not supported")
        files.append(included)
        out.append(f"#line 1 {len(files) - 1}")
        out.extend(_read(included).splitlines())
        out.append(f"#line {number + 1} 0")
    return "\n".join(out) + "\n", files


def _explain(log: str, files: list[str]) -> str:
    """Replace GLSL source numbers ('0:12(3)') in a compiler log by file names."""
    def name(match: re.Match) -> str:
        index = int(match.group(1))
        return f"{files[index] if index < len(files) else index}:{match.group(2)}"
    return re.sub(r"\b(\d+):(\d+)", name, log)


def build_program(ctx, vertex: str, fragment: str, defines: dict[str, object]):
    """Compile and link a program from shader files with the given defines (ModernGL Program)."""
    import moderngl

    vertex_source, vertex_files = expand(vertex, defines)
    fragment_source, fragment_files = expand(fragment, defines)
    try:
        return ctx.program(vertex_shader=vertex_source, fragment_shader=fragment_source)
    except moderngl.Error as error:   # carries the driver's compile or link log
        text = str(error)
        stage, files = ("vertex", vertex_files) if "vertex" in text.lower() else ("fragment", fragment_files)
        defined = ", ".join(f"{k}={v}" for k, v in sorted(defines.items()))
        raise ShaderError(f"shaders: {vertex} + {fragment} [{defined}] failed ({stage} stage?): "
                          f"{_explain(text, files).strip()}") from error

"""The command's bad options and closed streams are one line and exit 2, nothing written; its
warnings are one line each."""
from __future__ import annotations

import subprocess
import sys
import warnings

import pytest

from renderer.cli import MESSAGE_LIMIT, main


def one_error_line(capsys, command: str = "render") -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    line, = err.splitlines()
    assert line.startswith(f"renderer {command}: error: ") and len(line) <= MESSAGE_LIMIT, line
    return line.removeprefix(f"renderer {command}: error: ")


def scene_file(tmp_path, text: str):
    path = tmp_path / "scene.toml"
    path.write_text(text + '\n[[objects]]\nmesh = "cube"\n')
    return str(path)


ORTHO = '[camera]\nprojection = "ortho"\nleft = -1\nright = 1\nbottom = -1\ntop = 1'
INTRINSICS = '[camera]\nprojection = "intrinsics"\nfx = {fx}\nfy = 10\ncx = 8\ncy = 8'
FRUSTUM = '[camera]\nprojection = "frustum"\nleft = -1e300\nright = 1e300\nbottom = -1\ntop = 1'


@pytest.mark.parametrize("scene, options, expect", [
    (None, ["--backend", "reference", "--samples", "4"], "--samples: the reference backend renders one sample"),
    (ORTHO, ["--fovy", "30"], "--fovy: only for the perspective projection (the camera's is ortho)"),
    (INTRINSICS.format(fx=10), ["--fovy", "30"], "--fovy: only for the perspective projection (the camera's is intrinsics)"),
    (INTRINSICS.format(fx=1e-300), [], "camera: the projection matrix is singular in float32"),
    (FRUSTUM, [], "camera: the projection matrix is singular in float32"),
    ('[materials.m]\ntexture_filter = "nearest"', [], "materials.m.texture_filter: only with a texture"),
    ('[materials.m]\ntexture_wrap = "clamp"', [], "materials.m.texture_wrap: only with a texture"),
    (None, ["--turntable", "3", "--fps", "1e-300"], "--fps: must be a number in [1/60, 1000]"),
    (None, ["--turntable", "3", "--fps", "2000"], "--fps: must be a number in [1/60, 1000]"),
])
def test_options_that_cannot_be_used_are_one_line(tmp_path, capsys, scene, options, expect, default_backend):
    argv = ["render"] + ([scene_file(tmp_path, scene)] if scene else [])
    out = tmp_path / "out" / ("spin.gif" if "--turntable" in options else "image.png")
    out.parent.mkdir()
    assert main(argv + ["-o", str(out), "--width", "16", "--height", "12", *options]) == 2
    message = one_error_line(capsys)
    assert message.startswith(expect) or expect in message, message
    assert list(out.parent.iterdir()) == []


@pytest.mark.parametrize("suffix", [".gif", ".webp", ".png"])
def test_a_frame_a_minute_is_written_in_every_format(tmp_path, suffix, default_backend):
    assert main(["render", "--turntable", "2", "--fps", str(1 / 60), "--width", "8", "--height", "8",
                 "-o", str(tmp_path / f"spin{suffix}")]) == 0


def test_a_closed_standard_output_is_one_line(tmp_path, default_backend):
    result = subprocess.run([sys.executable, "-m", "renderer", "render", "-o", "-", "--width", "8", "--height", "8"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            preexec_fn=lambda: __import__("os").close(1))
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == "renderer render: error: --output: standard output is closed; give a file name instead of -"


def test_other_warnings_are_one_line_after_success_and_dropped_on_an_error(monkeypatch, tmp_path, capsys,
                                                                           default_backend):
    import renderer.cli as cli

    real = cli._cmd_render

    def noisy(args):
        warnings.warn("a library's warning\nover two lines", RuntimeWarning)
        return real(args)

    monkeypatch.setattr(cli, "_cmd_render", noisy)
    assert main(["render", "-o", str(tmp_path / "ok.png"), "--width", "8", "--height", "8"]) == 0
    assert capsys.readouterr().err.splitlines() == [
        "renderer render: warning: RuntimeWarning: a library's warning over two lines"]
    assert main(["render", "-o", str(tmp_path / "no" / "dir.png"), "--width", "8", "--height", "8"]) == 2
    one_error_line(capsys)                        # the error line alone


@pytest.mark.parametrize("size, expect", [
    (1e-20, "scene: the mesh's box is 1.73e-20 across: too small to frame"),
    (0.0, "scene: the mesh's box is a single point: too small to frame"),
    (1e37, "scene: the mesh is too large to frame"),
])
def test_a_mesh_file_that_cannot_be_framed_names_the_scene_not_the_camera(tmp_path, capsys, size, expect,
                                                                        default_backend):
    path = tmp_path / "odd.obj"
    path.write_text(f"v 0 0 0\nv {size} 0 0\nv 0 {size} 0\nv 0 0 {size}\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
    assert main(["render", str(path), "-o", str(tmp_path / "out.png"), "--width", "16", "--height", "12"]) == 2
    assert one_error_line(capsys).startswith(expect)
    assert not (tmp_path / "out.png").exists()


@pytest.mark.parametrize("command", ["render", "batch", "info", "compare", "check"])
def test_help_shows_default_values_not_constant_names(command, capsys):
    import re

    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = capsys.readouterr().out
    assert not re.search(r"\b[a-z_]+\.[A-Z][A-Z_]{2,}\b", text), text        # no module.CONSTANT
    if command == "compare":
        from renderer.compare import DEFAULT_MAX_ABS

        assert f"(default: {DEFAULT_MAX_ABS})" in " ".join(text.split())

"""Every bad input is exit 2 with one short line that names the field (issue 9, section 4).

The corpus: tests/bad_inputs/*.toml (each starts with `# expect: <first words of the
message>`, `*` standing for a path), plus the cases below that need a FIFO, a symlink, a
huge value or an environment variable made at run time. Add a case for every new defect.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from renderer.cli import MESSAGE_LIMIT, main
from renderer.errors import SceneError
from renderer.scene import Scene

CORPUS = Path(__file__).parent / "bad_inputs"
SCENE_CASES = sorted(CORPUS.glob("*.toml"))
SIZE = ["--width", "16", "--height", "12"]


def expected_words(path: Path) -> str:
    first = path.read_text(encoding="utf-8").splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name}: first line must be '# expect: ...'"
    return first.removeprefix("# expect: ")


def one_line_message(err: str, command: str = "render") -> str:
    """The message of the single error line the command printed (checked: one line, short)."""
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert len(lines[0]) <= MESSAGE_LIMIT, f"{len(lines[0])} characters: {lines[0][:400]}"
    prefix = f"renderer {command}: error: "
    assert lines[0].startswith(prefix), lines[0]
    return lines[0].removeprefix(prefix)


def assert_starts_with(message: str, expect: str, scene: str | None = None) -> None:
    if scene is not None:                     # validation messages start with the scene file
        message = message.removeprefix(f"{scene}: ")
    pattern = ".*".join(re.escape(part) for part in expect.split("*"))
    assert re.match(pattern, message), f"expected {expect!r}, got {message!r}"


def render_bad(argv: list[str], tmp_path: Path, capsys, expect: str, scene: str | None = None) -> str:
    out = tmp_path / "out" / "image.png"
    out.parent.mkdir(exist_ok=True)
    code = main(["render", *argv, "-o", str(out), *SIZE])
    captured = capsys.readouterr()
    assert code == 2, captured
    message = one_line_message(captured.err)
    assert_starts_with(message, expect, scene)
    assert list(out.parent.iterdir()) == []            # nothing written, no temporary file left
    return message


@pytest.mark.parametrize("case", SCENE_CASES, ids=[p.stem for p in SCENE_CASES])
def test_scene_corpus(case, tmp_path, capsys):
    message = render_bad([str(case)], tmp_path, capsys, expected_words(case), scene=str(case))
    assert "hunter2" not in message                    # a file's text is never echoed


def write_scene(tmp_path: Path, body: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(body, encoding="utf-8")
    return path


def _fifo(tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    os.mkfifo(path)
    return path


def _symlink_loop(tmp_path: Path, name: str) -> Path:
    stem, suffix = os.path.splitext(name)
    a, b = tmp_path / name, tmp_path / f"{stem}_other{suffix}"
    a.symlink_to(b.name)
    b.symlink_to(a.name)
    return a


def _directory(tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    path.mkdir()
    return path


# (id, how to make the file, scene field, expected first words)
FILE_KINDS = [
    ("fifo", _fifo, "a FIFO, not a regular file: *"),
    ("symlink_loop", _symlink_loop, "symbolic link loop: *"),
    ("directory", _directory, "a directory, not a regular file: *"),
]


@pytest.mark.parametrize("field, name", [("mesh", "x.obj"), ("bezier", "x.bpt")])
@pytest.mark.parametrize("kind, make, expect", FILE_KINDS, ids=[k[0] for k in FILE_KINDS])
def test_object_file_that_is_not_a_regular_file(tmp_path, capsys, field, name, kind, make, expect):
    make(tmp_path, name)
    scene = write_scene(tmp_path, f'[[objects]]\n{field} = "{name}"\n')
    render_bad([str(scene)], tmp_path, capsys, f"objects[0].{field}: {expect}", scene=str(scene))


@pytest.mark.parametrize("kind, make, expect", FILE_KINDS, ids=[k[0] for k in FILE_KINDS])
def test_scene_file_that_is_not_a_regular_file(tmp_path, capsys, kind, make, expect):
    scene = make(tmp_path, "scene.toml")
    render_bad([str(scene)], tmp_path, capsys, f"{scene}: scene file: {expect.removesuffix(': *')}")


def test_scene_path_with_a_nul_byte(tmp_path, capsys):
    render_bad([str(tmp_path / "a") + "\x00b.toml"], tmp_path, capsys,
               "*a\\0b.toml: scene file: the path contains a NUL byte")


def test_value_nested_deeper_than_the_toml_parser_goes(tmp_path, capsys):
    scene = write_scene(tmp_path, "background = " + "[" * 100_000 + "]" * 100_000 + "\n")
    render_bad([str(scene)], tmp_path, capsys, "TOML nested too deeply", scene=str(scene))


def test_huge_string_is_cut(tmp_path, capsys):
    """3 MB in a file (a 10 MB file is refused by its size, MAX_SCENE_FILE_BYTES) and 10 MB from Python."""
    scene = write_scene(tmp_path, 'lighting = "' + "x" * 3_000_000 + '"\n')
    message = render_bad([str(scene)], tmp_path, capsys, "lighting: unknown value 'xxx", scene=str(scene))
    assert message.count("x") < 100
    with pytest.raises(SceneError) as caught:
        Scene.from_dict({"lighting": "x" * 10_000_000})
    assert str(caught.value).startswith("lighting: unknown value 'xxx") and str(caught.value).count("x") < 100


def test_huge_key_is_cut(tmp_path, capsys):
    scene = write_scene(tmp_path, "[materials." + "k" * 3_000_000 + "]\nalpha = 2\n")
    message = render_bad([str(scene)], tmp_path, capsys, "materials.kkk", scene=str(scene))
    assert "alpha: must be in [0, 1]" in message


def test_ten_megabyte_scene_file_is_refused_by_its_size(tmp_path, capsys):
    scene = write_scene(tmp_path, 'lighting = "' + "x" * 10_000_000 + '"\n')
    render_bad([str(scene)], tmp_path, capsys, "scene file: the scene file is 10000014 bytes", scene=str(scene))


def test_long_scene_path_is_cut(tmp_path, capsys):
    deep = tmp_path
    for _ in range(40):
        deep = deep / ("d" * 50)
    render_bad([str(deep / "s.toml")], tmp_path, capsys, "...ddd")


def test_scene_with_a_byte_order_mark_is_accepted(tmp_path, capsys, backend):
    scene = tmp_path / "bom.toml"
    scene.write_bytes(b"\xef\xbb\xbfbackground = [0.5, 0, 0, 1]\n")
    out = tmp_path / "bom.png"
    assert main(["render", str(scene), "-o", str(out), *SIZE, "--backend", backend]) == 0, capsys.readouterr()
    from renderer.files import load_png

    assert tuple(load_png(out)[0, 0]) == (128, 0, 0, 255)


def test_unknown_backend_in_the_environment(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("RENDERER_GL_BACKEND", "bogus")
    render_bad([str(CORPUS.parent / "data" / "scenes" / "minimal.toml")], tmp_path, capsys,
               "RENDERER_GL_BACKEND: unknown GL backend 'bogus'")


def test_garbage_mesh_does_not_blame_an_optional_package(tmp_path, capsys):
    (tmp_path / "x.obj").write_bytes(bytes(range(256)) * 40)
    scene = write_scene(tmp_path, '[[objects]]\nmesh = "x.obj"\n')
    message = render_bad([str(scene)], tmp_path, capsys, "objects[0].mesh: no triangles in mesh file")
    assert "module" not in message


def test_multi_line_messages_become_one_line(capsys, monkeypatch, tmp_path):
    from renderer import gl
    from renderer.errors import ContextError

    def refuse(*args, **kwargs):
        raise ContextError("could not create a context; tried:\n  egl: no\n  osmesa: no")

    monkeypatch.setattr(gl.GLBackend, "__init__", refuse)
    render_bad([str(CORPUS.parent / "data" / "scenes" / "minimal.toml")], tmp_path, capsys,
               "could not create a context; tried: egl: no osmesa: no")



def test_spot_direction_of_1e_170_is_normalized_without_underflow():
    """1e-170 squared underflows to 0: the normalization scales by the largest component first."""
    import warnings

    import numpy as np

    from renderer import reference
    from renderer.prepare import prepare_frame
    from renderer.scene import Scene

    def frame(direction):
        scene = Scene.from_dict({
            "camera": {"eye": [0, 3, 6], "target": [0, 0, 0]},
            "lights": [{"type": "spot", "position": [0, 3, 0], "direction": direction,
                        "cutoff": 25.0, "exponent": 2.0}],
            "objects": [{"mesh": "plane", "scale": [3, 1, 3]}],
        })
        with warnings.catch_warnings():
            warnings.simplefilter("error")                 # no RuntimeWarning either
            prepared = prepare_frame(scene, 40, 30)
        return prepared.lights[0].axis, reference.render_prepared(prepared).color

    axis, image = frame([1e-170, -1e-170, -1e-170])
    unit_axis, unit_image = frame([1.0, -1.0, -1.0])
    np.testing.assert_array_equal(axis, unit_axis)
    assert np.array_equal(image, unit_image)
    assert len(np.unique(image.reshape(-1, 4), axis=0)) > 10          # the cone lights the plane


def test_tiny_up_and_rotation_axis_give_the_unit_frame():
    import numpy as np

    from renderer.prepare import prepare_frame
    from renderer.scene import Scene

    def prepared(up, axis, direction):
        return prepare_frame(Scene.from_dict({
            "camera": {"eye": [1, 2, 6], "up": up},
            "lights": [{"type": "directional", "direction": direction}],
            "objects": [{"mesh": "cube", "rotate": [30, *axis]}],
        }), 32, 24)

    tiny = prepared([0, 1e-170, 0], [0, 1e-170, 1e-170], [-1e-170, -1e-170, 0])
    unit = prepared([0, 1, 0], [0, 1, 1], [-1, -1, 0])
    np.testing.assert_allclose(tiny.view, unit.view, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tiny.draws[0].model_view, unit.draws[0].model_view, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(tiny.lights[0].position, unit.lights[0].position)


@pytest.mark.parametrize("suffix, problem", [(".ply", "is not a PLY file"), (".stl", "is neither a binary STL"),
                                             (".off", "is not an OFF file"), (".gltf", "is not a glTF file"),
                                             (".glb", "is not a GLB file"), (".obj", "no triangles")])
def test_unreadable_mesh_file_is_not_quoted(tmp_path, capsys, suffix, problem):
    (tmp_path / f"x{suffix}").write_text("ply\nformat hunter2 secret text of some other file\n")
    scene = write_scene(tmp_path, f'[[objects]]\nmesh = "x{suffix}"\n')
    message = render_bad([str(scene)], tmp_path, capsys, "objects[0].mesh: ")
    assert "hunter2" not in message and problem in message and f"x{suffix}" in message


@pytest.mark.parametrize("argv, expect", [
    (["render", "-o", "x.png", "--width", "-3"], "renderer render: error: argument --width: expected a positive"),
    (["render", "-o", "x.png", "--height", "x" * 5000], "renderer render: error: argument --height: expected a"),
    (["render", "-o", "x.png", "--samples", "3"], "renderer render: error: argument --samples: invalid choice"),
    (["render", "--width", "5"], "renderer render: error: the following arguments are required: -o/--output"),
    (["rendr"], "renderer: error: argument command: invalid choice: 'rendr'"),
    ([], "renderer: error: the following arguments are required: command"),
    (["compare", "a.png"], "renderer compare: error: the following arguments are required: expected"),
    (["render", "-o", "x.png", "--bogus"], "renderer: error: unrecognized arguments: --bogus"),
], ids=["negative-width", "huge-height", "samples", "no-output", "typo", "nothing", "one-image", "unknown"])
def test_bad_arguments_are_one_line_too(capsys, argv, expect):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and len(err.strip()) <= MESSAGE_LIMIT, err
    assert err.startswith(expect) and err.rstrip().endswith("--help)"), err

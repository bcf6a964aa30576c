"""The `renderer` command end to end: exit codes, one-line errors, atomic outputs."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from renderer.cli import main
from renderer.files import load_png

DATA = Path(__file__).parent / "data" / "scenes"
BAD = sorted(DATA.glob("bad_*.toml"))


def expectations(path: Path) -> tuple[str, str]:
    lines = path.read_text().splitlines()
    path_line = next(l for l in lines if l.startswith("# expect-path:"))
    value_line = next(l for l in lines if l.startswith("# expect-value:"))
    return path_line.split(":", 1)[1].strip(), value_line.split(":", 1)[1].strip()


def test_render_writes_png_of_the_right_size(tmp_path, backend, capsys):
    out = tmp_path / "out.png"
    code = main(["render", str(DATA / "minimal.toml"), "-o", str(out), "--width", "80", "--height", "60",
                 "--backend", backend])
    assert code == 0, capsys.readouterr().err
    image = load_png(out)
    assert image.shape == (60, 80, 4)
    assert len(np.unique(image.reshape(-1, 4), axis=0)) > 20       # not a uniform image


def test_render_depth_and_shading_options(tmp_path, backend):
    out, depth = tmp_path / "out.png", tmp_path / "depth.npy"
    assert main(["render", str(DATA / "minimal.toml"), "-o", str(out), "--width", "40", "--height", "30",
                 "--shading", "flat", "--samples", "4", "--depth", str(depth), "--backend", backend]) == 0
    values = np.load(depth)
    assert values.shape == (30, 40) and values.dtype == np.float32
    assert values.min() < 1.0 and values.max() == 1.0


@pytest.mark.parametrize("bad", BAD, ids=[p.stem for p in BAD])
def test_bad_scene_files_exit_2_naming_the_field(tmp_path, bad, capsys):
    out = tmp_path / "out.png"
    out.write_bytes(b"previous image")
    code = main(["render", str(bad), "-o", str(out)])
    err = capsys.readouterr().err
    field, value = expectations(bad)
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert field in err and value in err, err
    assert out.read_bytes() == b"previous image"          # never touched on bad input
    assert not any(p.name.startswith(".out.png") for p in tmp_path.iterdir())


def test_missing_scene_file_and_output_directory(tmp_path, capsys):
    assert main(["render", str(tmp_path / "nope.toml"), "-o", str(tmp_path / "a.png")]) == 2
    assert "nope.toml" in capsys.readouterr().err
    assert main(["render", str(DATA / "minimal.toml"), "-o", str(tmp_path / "no" / "dir" / "a.png")]) == 2
    assert "directory does not exist" in capsys.readouterr().err


def test_bad_arguments_exit_2():
    with pytest.raises(SystemExit) as exit_info:
        main(["render", "-o", "x.png", "--width", "-3"])
    assert exit_info.value.code == 2


def test_info_json(backend, capsys):
    assert main(["info", "--json", "--backend", backend]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["backend"] == backend
    for key in ("vendor", "renderer", "version", "max_samples", "software"):
        assert key in info
    assert info["software"] is ("llvmpipe" in info["renderer"])


def test_info_require_gpu_fails_on_software(backend, capsys):
    info = subprocess.run([sys.executable, "-m", "renderer", "info", "--json", "--backend", backend],
                          capture_output=True, text=True, check=True)
    if not json.loads(info.stdout)["software"]:
        pytest.skip("a hardware GL renderer is present: nothing to refuse")
    assert main(["info", "--require-gpu", "--backend", backend]) == 2
    err = capsys.readouterr().err
    assert "llvmpipe" in err or "software" in err


def test_python_dash_m_renders(tmp_path, default_backend):
    out = tmp_path / "m.png"
    result = subprocess.run([sys.executable, "-m", "renderer", "render", str(DATA / "minimal.toml"),
                             "-o", str(out), "--width", "32", "--height", "24"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert load_png(out).shape == (24, 32, 4)


def test_check_compares_gpu_with_reference(tmp_path, backend, capsys):
    diff = tmp_path / "diff.png"
    code = main(["check", "--width", "160", "--height", "120", "--backend", backend, "--diff", str(diff)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "reference (NumPy float64)" in out and "PASS" in out
    assert load_png(diff).shape == (120, 160, 4)


def test_check_bad_scene_exits_2(capsys):
    assert main(["check", str(DATA / "bad_near.toml")]) == 2
    assert "camera.near" in capsys.readouterr().err


# --------------------------------------------------------------------------- compare, --version, --help

def _pngs(tmp_path, a_shape=(12, 16), b_shape=(12, 16)):
    from renderer.files import save_png

    a, b = tmp_path / "a.png", tmp_path / "b.png"
    save_png(np.full(a_shape + (4,), 200, np.uint8), a)
    save_png(np.full(b_shape + (4,), 200, np.uint8), b)
    return str(a), str(b)


def test_compare_of_different_sizes_is_a_failed_comparison(tmp_path, capsys):
    a, b = _pngs(tmp_path, (12, 16), (12, 17))
    assert main(["compare", a, b]) == 1
    captured = capsys.readouterr()
    assert "size mismatch" in captured.out and "result: FAIL" in captured.out and captured.err == ""


def test_compare_flip_without_flip_evaluator_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "flip_evaluator", None)        # makes the import fail
    a, b = _pngs(tmp_path)
    assert main(["compare", a, b, "--flip", "0.1"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""                                      # no report, no FAIL
    assert captured.err.strip() == ("renderer compare: error: --flip: FLIP needs the flip-evaluator "
                                    "package: pip install 'renderer[flip]'")


def test_compare_identical_images_without_flip_claims_no_flip_figure(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "flip_evaluator", None)
    a, b = _pngs(tmp_path)
    assert main(["compare", a, b]) == 0
    out = capsys.readouterr().out
    flip_row = next(line for line in out.splitlines() if line.startswith("FLIP mean"))
    assert "unavailable" in flip_row and "0.00000" not in flip_row and "ok" not in flip_row


def test_compare_diff_into_a_missing_directory_is_found_before_the_report(tmp_path, capsys):
    a, b = _pngs(tmp_path)
    assert main(["compare", a, b, "--diff", str(tmp_path / "no" / "d.png")]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("renderer compare: error: --diff: directory does not exist")


def test_version(capsys):
    import renderer

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"renderer {renderer.__version__}"


def test_render_help_shows_the_defaults(capsys):
    import re

    with pytest.raises(SystemExit):
        main(["render", "--help"])
    options = capsys.readouterr().out.split("options:", 1)[1]
    for option, default in (("--width WIDTH", "640"), ("--height HEIGHT", "480"),
                            ("--samples {1,2,4}", "1")):
        assert re.search(re.escape(option) + r"\s+[^-]*\(default: " + default + r"\)", options), options


@pytest.mark.parametrize("columns", ["60", "100", "0", "wide"])
def test_help_is_as_wide_as_argparse_makes_it(monkeypatch, columns):
    """cli._help_formatter finds the width as shutil.get_terminal_size does: the help of every
    command is argparse's own, to the character."""
    import argparse

    import renderer.cli as cli

    def helps():
        parser = cli._parser()
        commands = parser._subparsers._group_actions[0].choices
        return [parser.format_help()] + [command.format_help() for command in commands.values()]

    monkeypatch.setenv("COLUMNS", columns)
    ours = helps()
    monkeypatch.setattr(cli, "_help_formatter", argparse.HelpFormatter)
    assert ours == helps()


def test_the_command_run_declares_its_arguments_as_the_full_parser_does():
    """cli._parser(argv) declares only the named subcommand's arguments: that subcommand's help
    and parse are the full parser's, and a command line naming none gets every subcommand."""
    import renderer.cli as cli

    def subcommands(parser):
        return parser._subparsers._group_actions[0].choices

    full = subcommands(cli._parser())
    for name in full:
        declared = subcommands(cli._parser([name, "--help"]))
        assert declared[name].format_help() == full[name].format_help()
        assert all(not command._actions[1:] for other, command in declared.items() if other != name)
    argv = ["render", "-o", "x.png", "--width", "8"]
    assert cli._parser(argv).parse_args(argv) == cli._parser().parse_args(argv)
    for argv in (["--help"], ["bogus"], []):
        assert all(command._actions[1:] for command in subcommands(cli._parser(argv)).values())

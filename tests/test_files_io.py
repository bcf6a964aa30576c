"""Files in and out (issue 9, section 5): outputs claimed before rendering and written
atomically through symlinks, never over a FIFO or device; formats from the extension;
inputs read only as regular files, a mesh's references only inside its own directory."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from renderer.cli import main
from renderer.errors import SceneError
from renderer.files import load_png

DATA = Path(__file__).parent / "data" / "scenes"
MINIMAL = DATA / "minimal.toml"
SIZE = ["--width", "16", "--height", "12"]
TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


@contextlib.contextmanager
def fails_after(seconds: int):
    """Turn a hang into a failure (SIGALRM), so a regression cannot block the whole run."""
    def expire(signum, frame):
        raise TimeoutError(f"still running after {seconds} s: a read blocked")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def error_line(capsys, command: str = "render") -> str:
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0].removeprefix(f"renderer {command}: error: ")


@pytest.fixture
def no_rendering(monkeypatch):
    """A Renderer must not even be created: the destination is checked first."""
    from renderer import gl

    def refuse(*args, **kwargs):
        raise AssertionError("a Renderer was created before the destination was checked")

    monkeypatch.setattr(gl.GLBackend, "__init__", refuse)


# ------------------------------------------------------------------ outputs

def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _directory(path: Path) -> None:
    path.mkdir()


def _device(path: Path) -> None:
    if os.geteuid() != 0:
        pytest.skip("making a device node needs root")
    os.mknod(path, 0o644 | 0o020000, os.makedev(1, 3))       # a character device like /dev/null


@pytest.mark.parametrize("make, kind", [(_fifo, "a FIFO"), (_directory, "a directory"),
                                        (_device, "a character device")])
@pytest.mark.parametrize("option", ["-o", "--depth"])
def test_existing_output_that_is_not_a_regular_file_is_refused(tmp_path, capsys, no_rendering,
                                                               make, kind, option):
    target = tmp_path / ("out.png" if option == "-o" else "out.npy")
    make(target)
    before = os.lstat(target)
    argv = ["render", str(MINIMAL), *SIZE, "-o", str(target) if option == "-o" else str(tmp_path / "x.png")]
    if option == "--depth":
        argv += ["--depth", str(target)]
    assert main(argv) == 2
    field = "--output" if option == "-o" else "--depth"
    assert error_line(capsys).startswith(f"{field}: {target} is {kind}; refusing to replace it")
    after = os.lstat(target)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)   # still the same node
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]       # no temporary left


def test_output_symlink_is_written_through_to_its_target(tmp_path, backend, capsys):
    real_dir, link_dir = tmp_path / "real", tmp_path / "links"
    real_dir.mkdir(), link_dir.mkdir()
    target = real_dir / "image.png"
    target.write_bytes(b"old")
    os.chmod(target, 0o640)
    link = link_dir / "image.png"
    link.symlink_to(target)
    assert main(["render", str(MINIMAL), "-o", str(link), *SIZE, "--backend", backend]) == 0, capsys.readouterr()
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert load_png(target).shape == (12, 16, 4)
    assert oct(os.stat(target).st_mode & 0o777) == oct(0o640)       # replacing keeps the permissions
    assert [p.name for p in real_dir.iterdir()] == ["image.png"]
    assert [p.name for p in link_dir.iterdir()] == ["image.png"]


def test_dangling_output_symlink_creates_its_target(tmp_path, backend):
    link, target = tmp_path / "link.png", tmp_path / "sub" / "new.png"
    target.parent.mkdir()
    link.symlink_to(target)
    assert main(["render", str(MINIMAL), "-o", str(link), *SIZE, "--backend", backend]) == 0
    assert link.is_symlink() and load_png(target).shape == (12, 16, 4)


def test_output_symlink_loop_and_missing_directory(tmp_path, capsys, no_rendering):
    (tmp_path / "a.png").symlink_to("b.png")
    (tmp_path / "b.png").symlink_to("a.png")
    assert main(["render", str(MINIMAL), "-o", str(tmp_path / "a.png"), *SIZE]) == 2
    assert error_line(capsys).startswith("--output: symbolic link loop:")
    assert main(["render", str(MINIMAL), "-o", str(tmp_path / "no" / "x.png"), *SIZE]) == 2
    assert error_line(capsys).startswith("--output: directory does not exist:")


def test_unwritable_directory_names_the_option(tmp_path, capsys, no_rendering, monkeypatch):
    from renderer import files

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(files, "new_file_beside", denied)
    assert main(["render", str(MINIMAL), "-o", str(tmp_path / "x.png"), *SIZE]) == 2
    assert error_line(capsys) == f"--output: cannot write in {tmp_path}: Permission denied"


def test_new_file_beside_is_a_new_private_file_and_never_an_existing_one(tmp_path, monkeypatch):
    """The temporary file of an output: created (O_EXCL) as tempfile.mkstemp creates it, mode
    0600, a name taken is drawn again, and it never writes through a symlink of that name."""
    from renderer import files

    fd, path = files.new_file_beside(tmp_path, ".out.png.", ".tmp.png")
    os.close(fd)
    name = Path(path).name
    assert Path(path).parent == tmp_path and name.startswith(".out.png.") and name.endswith(".tmp.png")
    assert len(name) == len(".out.png.") + 12 + len(".tmp.png")
    assert os.stat(path).st_mode & 0o777 == 0o600 and os.path.getsize(path) == 0
    draws = iter([b"\x00" * 6, b"\x00" * 6, b"\x01" * 6])        # the first name twice, then another
    monkeypatch.setattr(files.os, "urandom", lambda n: next(draws))
    taken = tmp_path / "x000000000000.tmp"
    taken.symlink_to(tmp_path / "elsewhere")                           # a dangling link of that name
    fd, path = files.new_file_beside(tmp_path, "x", ".tmp")
    os.close(fd)
    assert Path(path).name == "x010101010101.tmp"
    assert taken.is_symlink() and not (tmp_path / "elsewhere").exists()
    monkeypatch.setattr(files.os, "urandom", lambda n: b"\x00" * n)   # every name taken
    with pytest.raises(FileExistsError, match="no unused temporary name"):
        files.new_file_beside(tmp_path, "x", ".tmp")


def test_output_and_depth_may_not_be_one_file(tmp_path, capsys, no_rendering):
    out = tmp_path / "same.npy"
    (tmp_path / "same.png").symlink_to(out)           # the image and the depth meet in one file
    assert main(["render", str(MINIMAL), "-o", str(tmp_path / "same.png"), "--depth", str(out), *SIZE]) == 2
    assert error_line(capsys).startswith("--depth: the same file as --output")
    assert [p.name for p in tmp_path.iterdir()] == ["same.png"]
    assert main(["render", str(MINIMAL), "-o", "-", "--depth", "-", *SIZE]) == 2
    assert error_line(capsys).startswith("--depth: the same file as --output: -")


def test_bad_scene_leaves_no_temporary_file(tmp_path, capsys):
    (tmp_path / "bad.toml").write_text("lighting = 3\n")
    assert main(["render", str(tmp_path / "bad.toml"), "-o", str(tmp_path / "x.png"), *SIZE]) == 2
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]


@pytest.mark.parametrize("suffix, fmt", [(".png", "PNG"), (".jpg", "JPEG"), (".jpeg", "JPEG"),
                                         (".webp", "WEBP"), (".tif", "TIFF"), (".TIFF", "TIFF")])
def test_format_follows_the_extension(tmp_path, backend, suffix, fmt):
    out = tmp_path / f"out{suffix}"
    assert main(["render", str(MINIMAL), "-o", str(out), *SIZE, "--backend", backend]) == 0
    with Image.open(out) as image:
        assert image.format == fmt and image.size == (16, 12)
    if fmt in ("PNG", "WEBP", "TIFF"):                           # the lossless ones keep every pixel
        png = tmp_path / "ref.png"
        main(["render", str(MINIMAL), "-o", str(png), *SIZE, "--backend", backend])
        assert np.array_equal(load_png(out), load_png(png))


@pytest.mark.parametrize("name", ["out.bmp", "out", "out.png.gz"])
def test_unknown_extension_is_refused(tmp_path, capsys, no_rendering, name):
    assert main(["render", str(MINIMAL), "-o", str(tmp_path / name), *SIZE]) == 2
    assert error_line(capsys).startswith("--output: unsupported image extension")
    assert list(tmp_path.iterdir()) == []


def test_dash_writes_png_to_standard_output(tmp_path, backend, capsysbinary, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["render", str(MINIMAL), "-o", "-", *SIZE, "--backend", backend]) == 0
    captured = capsysbinary.readouterr()
    assert captured.out.startswith(b"\x89PNG\r\n\x1a\n")
    import io

    with Image.open(io.BytesIO(captured.out)) as image:
        assert image.size == (16, 12)
    assert b"wrote -" in captured.err
    assert list(tmp_path.iterdir()) == []                       # no file named "-"


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_removes_the_temporary_file(tmp_path, signum, code):
    out = tmp_path / "big.png"
    scene = Path(__file__).resolve().parents[1] / "scenes" / "teapots.toml"
    proc = subprocess.Popen([sys.executable, "-m", "renderer", "render", str(scene), "-o", str(out),
                             "--width", "1600", "--height", "1200"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".big.png.*.tmp.png")):          # the output is claimed ...
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.002)
    proc.send_signal(signum)                                       # ... and the run is stopped
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert b"Traceback" not in err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ inputs

def test_mesh_references_stay_inside_the_mesh_directory(tmp_path, monkeypatch):
    """A file the mesh names outside its folder tree (as written, or through a symlink) or missing
    is never opened: a warning names it and the faces get the default material; strict makes it
    the error. Inside the tree any spelling is read, `sub/../` and absolute paths included."""
    from renderer import named_files
    from renderer.inputs import show_path
    from renderer.named_files import shown
    from renderer.mesh_files import load_geometry, load_mesh_file

    mesh_dir = tmp_path / "a" / "b"
    mesh_dir.mkdir(parents=True)
    (tmp_path / "outside.mtl").write_text("newmtl m\nKd 1 0 0\n")
    (mesh_dir / "escape.mtl").symlink_to(tmp_path / "outside.mtl")
    (mesh_dir / "inside.mtl").write_text("newmtl m\nKd 0 1 0\n")
    (mesh_dir / "sub").mkdir()
    opened = []
    real_read = named_files.read_file

    def spy(path, *args, **kwargs):
        opened.append(Path(path))
        return real_read(path, *args, **kwargs)

    monkeypatch.setattr(named_files, "read_file", spy)
    refused = ("../../outside.mtl", "../../../../../../../../etc/passwd", "/etc/passwd", "escape.mtl", "missing.mtl")
    accepted = ("inside.mtl", "sub/../inside.mtl", "./sub/../../b/inside.mtl", str(mesh_dir / "inside.mtl"))
    for reference in refused + accepted:
        opened.clear()
        (mesh_dir / "m.obj").write_text(f"mtllib {reference}\nusemtl m\n{TRIANGLE}")
        loaded = load_geometry(mesh_dir / "m.obj", "objects[2].mesh")
        assert loaded.triangle_count == 1
        # read (or tried, for the missing one) only inside the mesh's directory
        assert all(p.resolve().is_relative_to(mesh_dir.resolve()) for p in opened), (reference, opened)
        assert (len(opened) == 1) == (reference in accepted + ("missing.mtl",)), (reference, opened)
        if reference in accepted:
            assert loaded.warnings == () and loaded.materials[0].diffuse == (0.0, 1.0, 0.0), reference
        else:
            assert loaded.materials == () and len(loaded.warnings) == 2, reference   # the library, the material
            assert loaded.warnings[0].startswith(f"{shown(show_path(mesh_dir / 'm.obj'), 80)} refers to {reference!r}: ")
            with pytest.raises(SceneError) as caught:
                load_mesh_file(mesh_dir / "m.obj", "objects[2].mesh", strict=True)
            message = str(caught.value)
            assert message.startswith("objects[2].mesh: ") and f"refers to {reference!r}: " in message
            assert "\n" not in message and len(message) <= 300


def test_named_files_refuse_what_is_outside_or_not_a_file(tmp_path):
    from renderer.inputs import FileProblem
    from renderer.named_files import NamedFiles

    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "ok.mtl").write_bytes(b"newmtl a\n")
    os.mkfifo(tmp_path / "sub" / "pipe.mtl")
    files = NamedFiles(tmp_path / "sub" / "m.obj", 0)
    assert files.read("ok.mtl", "material library")[1] == b"newmtl a\n"
    assert files.read("./x/../ok.mtl", "material library")[1] == b"newmtl a\n"
    assert files.read("..\\sub\\ok.mtl", "material library")[1] == b"newmtl a\n"    # written on Windows
    with fails_after(20):
        for name, why in (("../sub/../../etc/passwd", "outside the mesh file's folder"),
                          ("/etc/passwd", "outside the mesh file's folder"),
                          ("pipe.mtl", "a FIFO, not a regular file"), (".", "a directory, not a regular file"),
                          ("a\x00b", "outside the mesh file's folder"), ("missing.mtl", "file not found")):
            with pytest.raises(FileProblem, match=why):
                files.read(name, "material library")
    # what was tried is recorded for the caches: read ones with their stamp, the others as they are
    recorded = dict(files.files)
    assert recorded[str(tmp_path / "sub" / "ok.mtl")] is not None
    assert recorded[str(tmp_path / "sub" / "missing.mtl")] is None


def test_mtllib_fifo_does_not_hang(tmp_path):
    os.mkfifo(tmp_path / "pipe.mtl")
    (tmp_path / "m.obj").write_text(f"mtllib pipe.mtl\n{TRIANGLE}")
    (tmp_path / "s.toml").write_text('[[objects]]\nmesh = "m.obj"\n')
    command = [sys.executable, "-m", "renderer", "render", str(tmp_path / "s.toml"), "-o", str(tmp_path / "x.png"), *SIZE]
    # never a hang: one warning line naming the object, the mesh file and the FIFO it names; the
    # render goes on (exit 0), and --strict makes it the error (exit 2, nothing written)
    result = subprocess.run(command, capture_output=True, timeout=120)
    assert result.returncode == 0, result.stderr
    warning = result.stderr.decode().strip()
    assert "\n" not in warning and warning.startswith("renderer render: warning: objects[0].mesh: ")
    assert "refers to 'pipe.mtl': a FIFO, not a regular file" in warning
    (tmp_path / "x.png").unlink()
    result = subprocess.run(command + ["--strict"], capture_output=True, timeout=120)
    assert result.returncode == 2, result.stderr
    message = result.stderr.decode().strip()
    assert "\n" not in message and message.startswith("renderer render: error: ")
    assert "refers to 'pipe.mtl': a FIFO, not a regular file" in message
    assert not (tmp_path / "x.png").exists()


def test_fifo_swapped_in_after_the_check_is_caught_on_the_descriptor(tmp_path, monkeypatch):
    from renderer import inputs

    os.mkfifo(tmp_path / "late.obj")
    monkeypatch.setattr(inputs, "check_regular", lambda *args, **kwargs: None)   # the race won
    with fails_after(20), pytest.raises(SceneError, match="mesh: a FIFO, not a regular file"):
        inputs.read_regular(tmp_path / "late.obj", "mesh")


@pytest.mark.parametrize("which", ["A", "B"])
def test_compare_input_that_is_a_fifo(tmp_path, capsys, which):
    from renderer.files import save_png

    good = tmp_path / "good.png"
    save_png(np.zeros((4, 4, 4), np.uint8), good)
    os.mkfifo(tmp_path / "pipe.png")
    args = [str(tmp_path / "pipe.png"), str(good)] if which == "A" else [str(good), str(tmp_path / "pipe.png")]
    with fails_after(20):
        assert main(["compare", *args]) == 2
    assert error_line(capsys, "compare").startswith(f"{which} image {tmp_path / 'pipe.png'}: a FIFO")


@pytest.mark.parametrize("name", ["depth.png", "depth", "depth.npz"])
def test_depth_must_be_npy(tmp_path, capsys, no_rendering, name):
    assert main(["render", str(MINIMAL), "-o", str(tmp_path / "x.png"), "--depth", str(tmp_path / name),
                 *SIZE]) == 2
    assert error_line(capsys).startswith("--depth: writes a NumPy .npy file")
    assert list(tmp_path.iterdir()) == []


def test_compare_input_that_is_not_an_image(tmp_path, capsys):
    from renderer.files import save_png

    save_png(np.zeros((4, 4, 4), np.uint8), tmp_path / "good.png")
    (tmp_path / "text.png").write_text("hunter2 is not an image\n")
    assert main(["compare", str(tmp_path / "text.png"), str(tmp_path / "good.png")]) == 2
    line = error_line(capsys, "compare")
    assert line.endswith("cannot read as PNG (not an image format Pillow knows)") and "hunter2" not in line


def test_a_signal_during_a_claim_waits_until_the_claim_is_registered(tmp_path):
    from renderer import files

    stack = contextlib.ExitStack()
    with pytest.raises(SystemExit) as exit_info:
        with stack:
            with files.signals_deferred():
                output = files.OutputFile(tmp_path / "x.png", "--output")
                files.on_signal(signal.SIGTERM, None)             # arrives mid-claim: held
                stack.enter_context(output)                        # still reached
    assert exit_info.value.code == 143
    assert list(tmp_path.iterdir()) == []                          # the stack removed the temporary
    with pytest.raises(KeyboardInterrupt):
        files.on_signal(signal.SIGINT, None)                       # outside a claim: at once

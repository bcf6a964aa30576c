"""A built wheel carries shaders/ and scenes/ and renders from outside the source tree."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from gl_helpers import require_backend

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                             "-q", "-w", str(out), str(ROOT)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return next(out.glob("renderer-*.whl"))


def test_wheel_contains_shaders_and_scenes(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for required in ("renderer/shaders/mesh.vert", "renderer/shaders/mesh.frag", "renderer/shaders/lighting.glsl",
                     "renderer/scenes/teapot.toml", "renderer/scenes/teapot.bpt"):
        assert required in names, f"{required} missing from {wheel.name}"


def test_installed_wheel_renders_the_default_scene(wheel, tmp_path, default_backend):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
                   check=True, capture_output=True)
    out = tmp_path / "teapot.png"
    # -P and a foreign cwd keep the source tree off sys.path; PYTHONPATH puts the wheel's copy first
    script = ("import sys, renderer, renderer.cli as cli; "
              f"assert renderer.__file__.startswith({str(target)!r}), renderer.__file__; "
              f"sys.exit(cli.main(['render', '-o', {str(out)!r}, '--width', '64', '--height', '48']))")
    result = subprocess.run([sys.executable, "-P", "-c", script], cwd=tmp_path, capture_output=True, text=True,
                            env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin",
                                 **({"RENDERER_GL_BACKEND": v} if (v := __import__("os").environ.get(
                                     "RENDERER_GL_BACKEND")) else {})})
    assert result.returncode == 0, result.stderr
    from renderer.files import load_png

    image = load_png(out)
    assert image.shape == (48, 64, 4) and len({tuple(p) for p in image.reshape(-1, 4)}) > 10


def test_a_render_starts_no_subprocess(tmp_path, default_backend):
    """`renderer render` of the default scene runs no other program (find_library's ldconfig
    at import cost every cold start 5 ms, OSMesa or not), nor loads hashlib's OpenSSL bindings
    (4 ms; the content keys take blake2b from _blake2)."""
    code = ("import subprocess, sys\n"
            "started = []\n"
            "original = subprocess.Popen.__init__\n"
            "def record(self, *args, **kwargs):\n"
            "    started.append(args[0] if args else kwargs.get('args'))\n"
            "    return original(self, *args, **kwargs)\n"
            "subprocess.Popen.__init__ = record\n"
            "from renderer.cli import main\n"
            f"code = main(['render', '-o', {str(tmp_path / 'out.png')!r}])\n"
            "print('started', started, 'hashlib' in sys.modules, '_hashlib' in sys.modules)\n"
            "sys.exit(code)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "started [] False False" in result.stdout, result.stdout
    assert (tmp_path / "out.png").stat().st_size > 1000


def test_a_render_imports_no_process_or_temporary_file_modules(tmp_path):
    """`renderer render` on EGL imports neither subprocess, tempfile nor shutil (with ctypes.util,
    bz2, lzma and random: milliseconds of every cold start): the EGL loader is made without
    find_library, the output's temporary file without tempfile, argparse's help width without shutil.
    Nor does it import mesh-file, comparison, reference, shadow-map or test code, or hashlib's
    OpenSSL bindings (the content keys take blake2b from _blake2)."""
    require_backend("egl")
    code = ("import sys\n"
            "from renderer.cli import main\n"
            f"code = main(['render', '-o', {str(tmp_path / 'out.png')!r}, '--width', '64', '--height', '48'])\n"
            "print('imported', sorted(m for m in ('subprocess', 'tempfile', 'shutil', 'ctypes.util', 'random',"
            " 'trimesh', 'scipy', 'flip_evaluator', 'renderer.compare', 'renderer.reference', 'matplotlib',"
            " 'pyrr', 'hypothesis', 'glm', 'benchmarks', '_hashlib', 'renderer.shadows', 'renderer.raycast',"
            " 'renderer.obj_files', 'renderer.text_tables') if m in sys.modules))\n"
            "sys.exit(code)\n")
    env = {**os.environ, "RENDERER_GL_BACKEND": "egl"}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert result.returncode == 0, result.stderr
    assert "imported []" in result.stdout, result.stdout
    assert (tmp_path / "out.png").stat().st_size > 1000

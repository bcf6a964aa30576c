"""Every fenced block of README.md and docs/*.md runs as written, in an empty folder outside the
checkout, against the package installed from a wheel: `python` blocks as a script, `sh` blocks
with bash, `toml` blocks parsed and validated as (parts of) scenes. `text` blocks are not run.

A line `<!-- snippet: WORDS -->` right before a block says how to run it:
- `extra NAME`: it needs the optional extra NAME (`pip install 'renderer[NAME]'`); it runs where
  the extra is installed and is skipped, saying so, elsewhere;
- `pytest`: it is a test module, run with pytest (once with --renderer-update-baselines, which
  writes its baselines, then as a user's CI runs it);
- `checkout`: it runs in a source checkout (the fresh-clone commands, the documentation
  benchmark, the test suite); it is not run here, but every file or folder of the checkout it
  names must exist.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from importlib.util import find_spec
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LANGUAGES = ("python", "sh", "toml", "text")
EXTRAS = {"video": "imageio_ffmpeg", "progress": "tqdm", "ray": "ray", "flip": "flip_evaluator",
          "bench": "matplotlib", "test": "pytest"}
_BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
_MARKER = re.compile(r"<!-- snippet: (.*?) -->\s*$")
_CHECKOUT_PATH = re.compile(r"(?<![\w/.])((?:benchmarks|tests|docs|scripts|renderer|shaders|scenes)/[\w./-]*\w)")


def blocks():
    """(id, language, marker words, code) of every fenced block."""
    found = []
    for path in DOCUMENTS:
        text = path.read_text(encoding="utf-8")
        for match in _BLOCK.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            before = text[:match.start()].rstrip("\n").rsplit("\n", 1)[-1]
            marker = _MARKER.search(before)
            found.append((f"{path.relative_to(ROOT)}:{line}", match.group(1),
                          marker.group(1).split() if marker else [], match.group(2)))
    return found


BLOCKS = blocks()


def test_every_block_says_its_language():
    unlabelled = [block_id for block_id, language, _, _ in BLOCKS if language not in LANGUAGES]
    assert not unlabelled, f"label these blocks with one of {LANGUAGES}: {unlabelled}"


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The package installed from a freshly built wheel (its dependencies are this environment's)."""
    dist = tmp_path_factory.mktemp("dist")
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                            "-w", str(dist), str(ROOT)], capture_output=True, text=True)
    assert built.returncode == 0, built.stderr
    target = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                    str(next(dist.glob("renderer-*.whl")))], check=True, capture_output=True)
    return target


def _environment(site: Path) -> dict:
    """The wheel's package first on the path, this environment's interpreter and `renderer` command
    first on PATH, and none of the checkout."""
    keep = {k: v for k, v in os.environ.items() if k in ("HOME", "LANG", "RENDERER_GL_BACKEND", "CI", "TMPDIR")}
    return {**keep, "PYTHONPATH": str(site), "PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin",
            "PYTHONSAFEPATH": "1"}


def _run(argv, cwd: Path, env: dict, what: str) -> None:
    result = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{what} failed ({result.returncode}):\n{result.stdout[-2000:]}\n{result.stderr[-3000:]}"


RUNNABLE = [block for block in BLOCKS if block[1] in ("python", "sh", "toml")]


@pytest.mark.slow
@pytest.mark.parametrize("block_id, language, marker, code", RUNNABLE, ids=[b[0] for b in RUNNABLE])
def test_block_runs_as_written(block_id, language, marker, code, installed, tmp_path, default_backend):
    if marker[:1] == ["checkout"]:
        missing = [name for name in _CHECKOUT_PATH.findall(code) if not (ROOT / name).exists()]
        assert not missing, f"{block_id} names files the checkout does not have: {missing}"
        return
    if marker[:1] == ["extra"]:
        module = EXTRAS[marker[1]]
        if find_spec(module) is None:
            pytest.skip(f"{block_id} needs the {marker[1]!r} extra (pip install 'renderer[{marker[1]}]')")
    if language == "toml":
        from renderer.scene import Scene

        Scene.from_dict(tomllib.loads(code), base_dir=tmp_path)      # parses and validates
        return
    env = _environment(installed)
    work = tmp_path / "work"
    work.mkdir()
    if marker[:1] == ["pytest"]:
        (work / "test_snippet.py").write_text(code)
        base = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_snippet.py"]
        _run(base + ["--renderer-update-baselines"], work, env, f"{block_id} (writing baselines)")
        _run(base, work, env, block_id)
    elif language == "python":
        (work / "snippet.py").write_text(code)
        _run([sys.executable, "snippet.py"], work, env, block_id)
    else:
        _run(["bash", "-e", "-c", code], work, env, block_id)

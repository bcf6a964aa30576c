"""First image of a mesh file: `renderer render MODEL -o out.png` in fresh processes, for the same
model as OBJ, PLY, STL and GLB, against `renderer render -o out.png` of the default scene.

    python benchmarks/first_image.py [--model bunny.obj] [--runs 7]

The model (default: an icosphere of 81,920 triangles made by trimesh) is written in each other
format by trimesh into a temporary folder (its own format is the file itself). Each round runs every command once, in an order rotated from
round to round; the table gives each command's median wall time over the rounds (after one
untimed round that byte-compiles the modules) and its ratio to the default scene's median. A
mesh file is read without trimesh, so SciPy being installed (trimesh imports scipy.spatial) must
not matter: the table says whether SciPy is installed and whether a render imported trimesh.
Standalone: the standard library, and trimesh for writing the model's formats.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from importlib.util import find_spec
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
FORMATS = ("obj", "ply", "stl", "glb")


def _model_files(model: str | None, folder: Path) -> tuple[dict[str, Path], str, int]:
    """({format: path}, what the model is, its triangles): the model written in every format."""
    import trimesh

    if model is None:
        mesh, shown = trimesh.creation.icosphere(subdivisions=6), "icosphere (trimesh.creation, 6 subdivisions)"
    else:
        mesh, shown = trimesh.load(model, force="mesh", process=False), Path(model).name
    files = {}
    for kind in FORMATS:                      # the model's own file for its own format
        if model is not None and Path(model).suffix.lower() == f".{kind}":
            files[kind] = Path(model).resolve()
        else:
            files[kind] = folder / f"model.{kind}"
            mesh.export(files[kind])
    return files, shown, len(mesh.faces)


def _environment(folder: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    # Byte-compiled modules, as an installed package has them (as in cold_start.py): the untimed
    # round 0 compiles them into this temporary prefix, whatever the caller's environment says.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(folder / "pycache")
    return env


def _imports_trimesh(path: Path, out: Path, env: dict) -> bool:
    """Whether rendering the file imports trimesh (the cost this benchmark is about)."""
    code = ("import sys; from renderer.cli import main; "
            f"main(['render', {str(path)!r}, '-o', {str(out)!r}]); print('trimesh' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return result.stdout.strip().splitlines()[-1] == "True"


def first_image(model: str | None = None, runs: int = 7, width: int = 640, height: int = 480) -> str:
    """The markdown table (see the module docstring), printed and returned."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        env = _environment(folder)
        files, shown, triangles = _model_files(model, folder)
        out = folder / "out.png"
        size = ["--width", str(width), "--height", str(height)]
        base = [sys.executable, "-m", "renderer", "render"]
        commands = {"default scene": base + ["-o", str(out)] + size}
        commands.update({kind.upper(): base + [str(path), "-o", str(out)] + size for kind, path in files.items()})
        times: dict[str, list[float]] = {name: [] for name in commands}
        names = list(commands)
        for round_ in range(runs + 1):
            order = names[round_ % len(names):] + names[:round_ % len(names)]
            for name in order:
                start = time.perf_counter()
                subprocess.run(commands[name], capture_output=True, env=env, check=True)
                if round_:                                  # round 0 byte-compiles, untimed
                    times[name].append(time.perf_counter() - start)
        trimesh_seen = {kind.upper(): _imports_trimesh(path, out, env) for kind, path in files.items()}
    scipy = find_spec("scipy")
    default = statistics.median(times["default scene"])
    lines = [f"First image of `{shown}` ({triangles:,} triangles) at {width} x {height}: median wall time of "
             f"{runs} fresh processes each; SciPy {'installed' if scipy else 'not installed'}.", "",
             "| command | median s | min s | max s | ratio to the default scene | imports trimesh |",
             "|---|---:|---:|---:|---:|---|"]
    for name, values in times.items():
        median = statistics.median(values)
        imports = "" if name == "default scene" else ("yes" if trimesh_seen[name] else "no")
        lines.append(f"| {'`renderer render -o out.png`' if name == 'default scene' else f'`renderer render model.{name.lower()}`'} "
                     f"| {median:.3f} | {min(values):.3f} | {max(values):.3f} | {median / default:.2f} | {imports} |")
    text = "\n".join(lines)
    print(text)
    return text


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="a mesh file trimesh reads (default: an icosphere of 81,920 triangles)")
    parser.add_argument("--runs", type=int, default=7, help="timed rounds (default 7)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args(argv)
    first_image(args.model, args.runs, args.width, args.height)


if __name__ == "__main__":
    main()

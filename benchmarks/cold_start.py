"""Fresh processes, process start to PNG written: `renderer render` of the default scene against
scripts/bare_cold_start.py, and of one mesh file in four formats."""
from __future__ import annotations

import os
import subprocess
import sys
from functools import partial
from importlib.util import find_spec
from pathlib import Path

from benchmarks.timing import alternate, f, median_ms, table

REPO = Path(__file__).resolve().parent.parent


def _environment(bench, **variables) -> dict:
    """This checkout's package first, `variables` set, and modules byte-compiled as an installed
    package has them: the untimed first run of each command compiles them into a temporary prefix."""
    env = {key: value for key, value in os.environ.items() if key != "PYTHONDONTWRITEBYTECODE"}
    env.update(PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")])),
               PYTHONPYCACHEPREFIX=str(bench.tmp / "pycache"), **variables)
    return env


def _run_fresh(bench, env: dict, commands: dict[str, list[str]]) -> dict[str, list[float]]:
    """Seconds from start to exit of each command in a fresh process, alternating."""
    return alternate({name: partial(subprocess.run, argv, env=env, cwd=bench.tmp, check=True, stdout=subprocess.DEVNULL)
                      for name, argv in commands.items()}, bench.config.cold_repeats)


def cold_start(bench) -> str:
    # The installed command where this interpreter has one (what a user types), else python -m.
    script = Path(sys.executable).parent / "renderer"
    ours, shown = (([str(script)], "renderer") if script.is_file() and os.access(script, os.X_OK)
                   else ([sys.executable, "-m", "renderer"], "python -m renderer"))
    commands = {"ours": ours + ["render", "-o", str(bench.tmp / "ours.png")],
                "bare": [sys.executable, str(REPO / "scripts" / "bare_cold_start.py"), str(bench.tmp / "bare.png")]}
    repeats = bench.config.cold_repeats
    times = _run_fresh(bench, _environment(bench, RENDERER_GL_BACKEND="egl"), commands)   # the bare script's backend
    ours_ms, bare_ms = median_ms(times["ours"]), median_ms(times["bare"])
    rows = [[f"`{shown} render -o out.png` (default scene, 640x480)", f(ours_ms, 1)],
            ["`python scripts/bare_cold_start.py out.png` (640x480)", f(bare_ms, 1)],
            ["ratio", f"**{ours_ms / bare_ms:.2f}**"]]
    return f"""Process start to PNG written, ms: medians of {repeats} alternating runs, after an untimed one compiling
the modules (into a temporary PYTHONPYCACHEPREFIX, as installed packages have them). The bare script imports numpy,
moderngl and PIL, makes an EGL context, draws a Phong-lit sphere (64 x 32 segments) at 640x480 and writes it.

{table(["command", "ms"], rows)}"""


def _imports_trimesh(path: Path, out: Path, env: dict) -> bool:
    """Whether rendering the file imports trimesh: a mesh file is read without it, so whether SciPy
    is installed (trimesh imports scipy.spatial) must not matter."""
    code = ("import sys; from renderer.cli import main; "
            f"main(['render', {str(path)!r}, '-o', {str(out)!r}]); print('trimesh' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return result.stdout.strip().splitlines()[-1] == "True"


def first_image(bench) -> str:
    import trimesh

    width, height = 640, 480
    mesh = trimesh.creation.icosphere(subdivisions=6)
    files = {kind: bench.tmp / f"model.{kind}" for kind in ("obj", "ply", "stl", "glb")}
    for path in files.values():
        mesh.export(path)
    out = bench.tmp / "out.png"
    inputs = {"`renderer render -o out.png`": [], **{f"`renderer render model.{kind}`": [str(path)]
                                                      for kind, path in files.items()}}
    options = ["-o", str(out), "--width", str(width), "--height", str(height)]
    env = _environment(bench)
    times = _run_fresh(bench, env, {name: [sys.executable, "-m", "renderer", "render", *argv, *options]
                                    for name, argv in inputs.items()})
    imports = ["", *("yes" if _imports_trimesh(path, out, env) else "no" for path in files.values())]
    default = median_ms(times["`renderer render -o out.png`"])
    rows = [[name, f(median_ms(seconds) / 1e3, 3), f(min(seconds), 3), f(max(seconds), 3),
             f(median_ms(seconds) / default), trimesh_imported]
            for (name, seconds), trimesh_imported in zip(times.items(), imports, strict=True)]
    return f"""First image of `icosphere (trimesh.creation, 6 subdivisions)` ({len(mesh.faces):,} triangles) at \
{width} x {height}: median wall time of {bench.config.cold_repeats} fresh processes each; SciPy \
{'installed' if find_spec('scipy') else 'not installed'}.

{table(["command", "median s", "min s", "max s", "ratio to the default scene", "imports trimesh"], rows,
       right=(1, 2, 3, 4))}"""

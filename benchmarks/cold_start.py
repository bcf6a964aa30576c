"""Cold start: `renderer render -o out.png` of the default scene against scripts/bare_cold_start.py
(numpy, moderngl and PIL only: one lit sphere to a PNG), alternating."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from benchmarks.timing import alternate, f, median_ms, table

REPO = Path(__file__).resolve().parent.parent
BARE_SCRIPT = REPO / "scripts" / "bare_cold_start.py"


def _environment(bench) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    # Byte-compiled modules, as an installed package has them (pip compiles at install time);
    # the untimed first run of each command compiles them into this temporary prefix.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(bench.tmp / "pycache")
    env["RENDERER_GL_BACKEND"] = "egl"          # the bare script's backend
    return env


def cold_start(bench) -> str:
    env = _environment(bench)
    ours_png, bare_png = bench.tmp / "ours.png", bench.tmp / "bare.png"
    # The installed command where this interpreter has one (what a user types), else python -m;
    # PYTHONPATH puts this checkout's package first either way.
    script = Path(sys.executable).parent / "renderer"
    ours, shown = (([str(script)], "renderer") if script.is_file() and os.access(script, os.X_OK)
                   else ([sys.executable, "-m", "renderer"], "python -m renderer"))
    commands = {"renderer render": ours + ["render", "-o", str(ours_png)],
                "bare script": [sys.executable, str(BARE_SCRIPT), str(bare_png)]}

    def launcher(argv):
        return lambda: subprocess.run(argv, env=env, cwd=bench.tmp, check=True, stdout=subprocess.DEVNULL)

    repeats = bench.config.cold_repeats
    times = alternate({name: launcher(argv) for name, argv in commands.items()}, repeats)
    ours_ms, bare_ms = median_ms(times["renderer render"]), median_ms(times["bare script"])
    bench.results["cold_start"] = {"ours_ms": ours_ms, "bare_ms": bare_ms, "ratio": ours_ms / bare_ms}
    rows = [[f"`{shown} render -o out.png` (default scene, 640x480)", f(ours_ms, 1)],
            ["`python scripts/bare_cold_start.py out.png` (640x480)", f(bare_ms, 1)],
            ["ratio", f"**{ours_ms / bare_ms:.2f}**"]]
    return f"""Process start to PNG written: medians of {repeats} alternating runs of each (ms), after one
untimed run of each that byte-compiles the modules (into a temporary PYTHONPYCACHEPREFIX, as an
installed package has them). The bare script imports numpy, moderngl and PIL, creates an EGL
context, draws one Phong-lit sphere (64 x 32 segments) into a 640x480 framebuffer and writes it.

{table(["command", "ms"], rows)}"""

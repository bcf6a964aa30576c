"""Cold start: `renderer render -o out.png` of the default scene against scripts/bare_cold_start.py
(numpy, moderngl and PIL only: one lit sphere to a PNG), alternating, and an import profile.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from benchmarks.timing import alternate, f, median_ms, table

REPO = Path(__file__).resolve().parent.parent
BARE_SCRIPT = REPO / "scripts" / "bare_cold_start.py"
# Imported by a render only if something is wrong: mesh-file, comparison and test code,
# hashlib's OpenSSL bindings (the content keys take blake2b from _blake2), and the process and
# temporary-file modules (tests/test_package.py says why none is needed).
UNWANTED = ("trimesh", "scipy", "flip_evaluator", "renderer.compare", "renderer.reference",
            "matplotlib", "pyrr", "hypothesis", "glm", "benchmarks", "_hashlib", "subprocess", "tempfile",
            "shutil")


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
    if bench.machine["backend"] != "egl":
        return f"Not measured: the bare script uses EGL and this run's backend is {bench.machine['backend']}."
    env = _environment(bench)
    ours_png, bare_png = bench.tmp / "ours.png", bench.tmp / "bare.png"
    # The installed command where this interpreter has one (what a user types), else python -m;
    # PYTHONPATH puts this checkout's package first either way.
    script = Path(sys.executable).parent / "renderer"
    ours, shown = (([str(script)], "renderer") if script.is_file() and os.access(script, os.X_OK)
                   else ([sys.executable, "-m", "renderer"], "python -m renderer"))
    commands = {
        "renderer render": ours + ["render", "-o", str(ours_png)],
        "bare script": [sys.executable, str(BARE_SCRIPT), str(bare_png)],
        "bare script, again": [sys.executable, str(BARE_SCRIPT), str(bare_png)],     # the A/A control
    }

    def launcher(argv):
        return lambda: subprocess.run(argv, env=env, cwd=bench.tmp, check=True, stdout=subprocess.DEVNULL)

    repeats = bench.config.cold_repeats
    times = alternate({name: launcher(argv) for name, argv in commands.items()}, repeats)
    ours_ms, bare_ms = median_ms(times["renderer render"]), median_ms(times["bare script"])
    again_ms = median_ms(times["bare script, again"])
    bench.results["cold_start"] = {"ours_ms": ours_ms, "bare_ms": bare_ms, "ratio": ours_ms / bare_ms,
                                   "again_ms": again_ms}
    rows = [[f"`{shown} render -o out.png` (default scene, 640x480)", f(ours_ms, 1)],
            ["`python scripts/bare_cold_start.py out.png` (640x480)", f(bare_ms, 1)],
            ["ratio", f"**{ours_ms / bare_ms:.2f}**"],
            ["the bare script again, as a third command (the A/A control)", f(again_ms, 1)],
            ["its ratio to the bare script", f"{again_ms / bare_ms:.2f}"]]
    return f"""Process start to PNG written: medians of {repeats} alternating runs of each (ms), after one
untimed run of each that byte-compiles the modules (into a temporary PYTHONPYCACHEPREFIX, as an
installed package has them). The bare script imports numpy, moderngl and PIL, creates an EGL
context, draws one Phong-lit sphere (64 x 32 segments) into a 640x480 framebuffer and writes it.
The bare script also runs a second time in each round, as a command of its own: the spread between
its two medians is this run's noise.

{table(["command", "ms"], rows)}

{import_profile(bench, ([sys.executable, str(script)] if shown == "renderer" else ours) + commands["renderer render"][len(ours):], shown, env)}"""


def parse_importtime(stderr: str) -> list[tuple[int, int, str]]:
    """(cumulative microseconds, nesting depth, module) of each line of `python -X importtime`."""
    entries = []
    for line in stderr.splitlines():
        match = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)", line)
        if match:
            depth = (len(match.group(3)) - 1) // 2       # one space after '|' at the top, two more a level
            entries.append((int(match.group(2)), depth, match.group(4)))
    return entries


def import_profile(bench, argv: list[str], shown: str, env: dict) -> str:
    """One render under `python -X importtime` (argv starts with the interpreter): the largest
    imports and any that should not be there."""
    result = subprocess.run([argv[0], "-X", "importtime"] + argv[1:], env=env, cwd=bench.tmp,
                            capture_output=True, text=True, check=True)
    entries = parse_importtime(result.stderr)
    loaded = {name for _, _, name in entries}
    total_ms = sum(us for us, depth, _ in entries if depth == 0) / 1e3
    present = [name for name in UNWANTED if name in loaded]
    bench.results["imports"] = {"present_unwanted": present, "total_ms": total_ms}
    largest = sorted((e for e in entries if e[1] <= 2 and e[0] >= 2000), reverse=True)[:20]
    rows = [[f"`{name}`", depth, f(us / 1e3, 1)] for us, depth, name in largest]
    verdict = ("none of " + ", ".join(f"`{n}`" for n in UNWANTED) + " is imported" if not present
               else "imported although a render does not need them: " + ", ".join(f"`{n}`" for n in present))
    command = "python -X importtime " + ("$(which renderer)" if shown == "renderer" else "-m renderer")  # as timed
    return f"""Import profile of one such render (`{command} render ...`; one run,
{total_ms:.0f} ms of imports in all; cumulative ms of every import of 2 ms or more, nesting depth
0 = imported by the command itself): {verdict}.

{table(["module", "nesting depth", "cumulative ms"], rows)}"""

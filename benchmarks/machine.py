"""What the run detects about the machine it runs on (CPU, load, GL context, versions); the
Markdown and the sentence about the machine are built from these values alone."""
from __future__ import annotations

import os
import platform
from pathlib import Path

from benchmarks.timing import table


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def detect(info) -> dict:
    """info: the renderer's ContextInfo (its context kind as `backend`, GL strings, software flag)."""
    import moderngl
    import numpy as np

    try:
        load = f"{os.getloadavg()[0]:.2f}"
    except (AttributeError, OSError):
        load = "unknown"
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = os.cpu_count() or 1
    return {"cpu": cpu_model(), "cpus": os.cpu_count() or 1, "usable_cpus": usable, "load": load,
            "os": platform.platform(), "context": info.backend, "gl_renderer": info.renderer,
            "gl_version": info.version, "gl_vendor": info.vendor, "software": bool(info.software),
            "versions": f"{platform.python_version()} / {np.__version__} / {moderngl.__version__}"}


def markdown(machine: dict) -> str:
    """The table of what was detected and one sentence about it."""
    rows = [["CPU", machine["cpu"]], ["logical CPUs (usable)", f"{machine['cpus']} ({machine['usable_cpus']})"],
            ["1-minute load average at the start", machine["load"]], ["OS", machine["os"]],
            ["GL context", machine["context"]], ["GL_RENDERER", machine["gl_renderer"]],
            ["GL_VERSION", machine["gl_version"]], ["GL_VENDOR", machine["gl_vendor"]],
            ["Python / NumPy / ModernGL", machine["versions"]]]
    cpus = f"{machine['cpus']} logical CPUs"
    if machine["usable_cpus"] != machine["cpus"]:
        cpus += f" ({machine['usable_cpus']} usable by this process)"
    raster = ("a software rasterizer, so every frame below is rasterized on those CPUs" if machine["software"]
              else "a hardware renderer")
    return (table(["", ""], rows) + f"\n\n{machine['cpu']}, {cpus}; the 1-minute load average was {machine['load']} "
            f"when the run started. The {machine['context']} context's GL_RENDERER is {machine['gl_renderer']}: {raster}.")

"""What the run detects about the machine it runs on: CPU, load, GL context, versions.

The Markdown and the sentence about the machine are built from these values alone.
"""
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


def usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def detect(info) -> dict:
    """info: the renderer's ContextInfo (backend, GL strings, software flag)."""
    import moderngl
    import numpy as np

    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = None
    try:
        niceness = os.nice(0)
    except (AttributeError, OSError):
        niceness = None
    return {"cpu": cpu_model(), "cpus": os.cpu_count() or 1, "usable_cpus": usable_cpus(), "load": load,
            "niceness": niceness,
            "os": platform.platform(), "backend": info.backend, "gl_renderer": info.renderer,
            "gl_version": info.version, "gl_vendor": info.vendor, "software": bool(info.software),
            "versions": f"{platform.python_version()} / {np.__version__} / {moderngl.__version__}"}


def describe(machine: dict) -> str:
    """One sentence about the machine, from what was detected."""
    cpus = f"{machine['cpus']} logical CPUs"
    if machine["usable_cpus"] != machine["cpus"]:
        cpus += f" ({machine['usable_cpus']} usable by this process)"
    load = (f"; the 1-minute load average was {machine['load']:.2f} when the run started"
            if machine["load"] is not None else "")
    raster = ("a software rasterizer, so every frame below is rasterized on those CPUs"
              if machine["software"] else "a hardware renderer")
    return (f"{machine['cpu']}, {cpus}{load}. The {machine['backend']} context's GL_RENDERER is "
            f"{machine['gl_renderer']}: {raster}.")


def markdown(machine: dict) -> str:
    rows = [["CPU", machine["cpu"]], ["logical CPUs (usable)", f"{machine['cpus']} ({machine['usable_cpus']})"],
            ["1-minute load average at the start", "unknown" if machine["load"] is None else f"{machine['load']:.2f}"],
            ["niceness of the benchmark process", "unknown" if machine["niceness"] is None else machine["niceness"]],
            ["OS", machine["os"]], ["GL backend", machine["backend"]], ["GL_RENDERER", machine["gl_renderer"]],
            ["GL_VERSION", machine["gl_version"]], ["GL_VENDOR", machine["gl_vendor"]],
            ["Python / NumPy / ModernGL", machine["versions"]]]
    return table(["", ""], rows) + "\n\n" + describe(machine)

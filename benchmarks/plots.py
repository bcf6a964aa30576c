"""PNG plots of a run's tessellation, shading and frame figures (matplotlib, the `bench` extra)."""
from __future__ import annotations

import sys
from pathlib import Path


def plot(results: dict, directory: Path) -> list[Path]:
    """The plots of `results` written into `directory`; none (and a note) without matplotlib."""
    try:
        import matplotlib
    except ImportError:
        print("benchmarks: matplotlib is not installed (pip install -e '.[bench]'): no plots", file=sys.stderr)
        return []
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    tess = results.get("tessellation", [])
    if tess:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for kind, marker in (("uniform", "o-"), ("tolerance", "s-")):
            pts = [x for x in tess if x["kind"] == kind]
            ax.loglog([x["cpu_ms"] + x["gpu_ms"] for x in pts], [x["error"] for x in pts], marker,
                      label="uniform n" if kind == "uniform" else "error-bounded (tolerance)")
            for x in pts:
                ax.annotate(x["label"].split("= ")[1], (x["cpu_ms"] + x["gpu_ms"], x["error"]), fontsize=7)
        _label(ax, "tessellation + frame time (ms)", "measured geometric error (object units)", "Teapot: error vs time")
        written.append(_save(plt, fig, directory / "tessellation.png"))
    shade = results.get("shading", [])
    if shade:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for shading, marker in (("gouraud", "o-"), ("phong", "s-")):
            pts = [x for x in shade if x["shading"] == shading]
            ax.semilogy([x["ms"] for x in pts], [max(x["mean_error"], 1e-3) for x in pts], marker, label=shading)
            for x in pts:
                ax.annotate(f"n={x['n']}", (x["ms"], max(x["mean_error"], 1e-3)), fontsize=7)
        _label(ax, "frame time (ms)", "mean abs error vs the reference image (8-bit levels)", "Gouraud vs Phong")
        written.append(_save(plt, fig, directory / "shading.png"))
    frames = results.get("small_viewport", []) + results.get("warm_frames", [])
    if frames:
        fig, ax = plt.subplots(figsize=(7.5, 4.4))
        labels = [f"{x['case']}\n{x['size']}" + (f" x{x['samples']}" if x.get("samples", 1) > 1 else "")
                  for x in frames]
        ax.bar(range(len(frames)), [x["ratio"] for x in frames], label="renderer")
        ax.axhline(1.0, color="black", linewidth=0.5)
        ax.set_xticks(range(len(frames)), labels, fontsize=5, rotation=70)
        ax.set_ylabel("renderer / floor (median frame time)")
        ax.set_title("Frame time relative to the plain ModernGL floor")
        written.append(_save(plt, fig, directory / "frames.png"))
    return written


def _label(ax, xlabel: str, ylabel: str, title: str) -> None:
    """Axis labels, title, a log grid and the legend of a line plot."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

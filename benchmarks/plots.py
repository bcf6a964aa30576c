"""PNG plots of a run's tessellation, shading, shadow and frame figures (matplotlib, the `bench` extra)."""
from __future__ import annotations

import sys
from pathlib import Path

SHADOW_SERIES = [((kind, filter_), marker + style, f"{kind}, {filter_}")
                 for kind, marker in (("directional", "o"), ("spot", "s"), ("point", "^"))
                 for filter_, style in (("hard", "-"), ("pcf", "--"))]
# Each curve plot: the results it draws, a point's series, the series (key, marker, label), a point's
# x, y and note, the axes' scale, the notes' font size, and the x label, y label and title.
CURVES = (
    ("tessellation", lambda x: x["kind"], (("uniform", "o-", "uniform n"), ("tolerance", "s-", "error-bounded (tolerance)")),
     lambda x: x["cpu_ms"] + x["gpu_ms"], lambda x: x["error"], lambda x: x["label"].split("= ")[1], "loglog", 7,
     ("tessellation + frame time (ms)", "measured geometric error (object units)", "Teapot: error vs time")),
    ("shading", lambda x: x["shading"], (("gouraud", "o-", "gouraud"), ("phong", "s-", "phong")),
     lambda x: x["ms"], lambda x: max(x["mean_error"], 1e-3), lambda x: f"n={x['n']}", "semilogy", 7,
     ("frame time (ms)", "mean abs error vs the reference image (8-bit levels)", "Gouraud vs Phong")),
    ("shadows", lambda x: (x["kind"], x["filter"]), SHADOW_SERIES, lambda x: x["kept_ms"] / x["off_ms"],
     lambda x: max(100 * x["error"], 1e-3), lambda x: str(x["size"]), "semilogy", 6,
     ("frame time / frame without shadows (map kept)", "misclassified pixels (%) vs the exact reference",
      "Shadow maps: run time against error")),
)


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

    def save(fig, ax, name: str, xlabel: str, ylabel: str, title: str) -> None:
        ax.set_xlabel(xlabel), ax.set_ylabel(ylabel), ax.set_title(title)
        if name != "frames":
            ax.grid(True, which="both", alpha=0.3)
            ax.legend()
        fig.tight_layout()
        fig.savefig(directory / f"{name}.png", dpi=110)
        plt.close(fig)
        written.append(directory / f"{name}.png")

    for name, series_of, series, xs, ys, notes, scale, fontsize, labels in CURVES:
        points = results.get(name, [])
        if points:
            fig, ax = plt.subplots(figsize=(6.4, 4.2))
            for key, marker, label in series:
                chosen = [x for x in points if series_of(x) == key]
                getattr(ax, scale)([xs(x) for x in chosen], [ys(x) for x in chosen], marker, label=label)
                for x in chosen:
                    ax.annotate(notes(x), (xs(x), ys(x)), fontsize=fontsize)
            save(fig, ax, name, *labels)
    frames = results.get("small_viewport", []) + results.get("warm_frames", [])
    if frames:
        fig, ax = plt.subplots(figsize=(7.5, 4.4))
        ax.bar(range(len(frames)), [x["ratio"] for x in frames])
        ax.axhline(1.0, color="black", linewidth=0.5)
        ax.set_xticks(range(len(frames)), [f"{x['case']}\n{x['size']}" + (f" x{x['samples']}" if x.get("samples", 1) > 1
                                                                           else "") for x in frames],
                      fontsize=5, rotation=70)
        save(fig, ax, "frames", "", "renderer / floor (median frame time)", "Frame time relative to the plain ModernGL floor")
    return written

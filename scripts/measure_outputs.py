"""Figures for the normal and object_id outputs against the NumPy reference (docs/outputs.md).

Prints, for the shipped scenes and a Gouraud sphere at several sizes and sample counts: pixels
off the reference's edge mask, object IDs that differ there, the largest normal error per
component there, and how many pixels exceed 1e-3 and 0.1. Usage: python scripts/measure_outputs.py [--backend egl]
"""
import argparse

import numpy as np

import renderer
from renderer.resources import scenes_dir
from renderer.scene import Scene

OUTPUTS = ("color", "normal", "object_id")


def sphere(segments: int) -> Scene:
    return Scene.from_dict({
        "camera": {"eye": [0.3, 0.5, 6], "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 40.0, "near": 1, "far": 20},
        "lights": [{"type": "point", "position": [3, 4, 5], "diffuse": [1, 1, 1]}],
        "materials": {"m": {"diffuse": [0.7, 0.7, 0.7]}},
        "objects": [{"mesh": "sphere", "segments": segments, "material": "m", "shading": "gouraud",
                     "translate": [0, -0.6, 1], "scale": [0.6, 0.6, 0.6]}]})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--backend", default=None)
    args = parser.parse_args()
    cases = [("teapot.toml", scenes_dir() / "teapot.toml", (320, 240)),
             ("teapots.toml", scenes_dir() / "teapots.toml", (320, 240))]
    cases += [(f"sphere, {n} segments", sphere(n), size) for n in (32, 128) for size in ((96, 72), (320, 240))]
    print("| scene | size | samples | GPU | pixels off the edge mask | IDs differing | max normal error | pixels > 1e-3 | pixels > 0.1 |")
    print("|---|---|---:|---|---:|---:|---:|---:|---:|")
    for label, scene, (width, height) in cases:
        with renderer.Renderer(width, height, backend="reference") as numpy_reference:
            expected = numpy_reference.render(scene, outputs=OUTPUTS)
        off = ~expected.edge_mask
        for samples in (1, 2, 4):
            with renderer.Renderer(width, height, backend=args.backend, samples=samples) as gpu:
                frame = gpu.render(scene, outputs=OUTPUTS)
            ids = int(((frame.object_id != expected.object_id) & off).sum())
            error = np.abs(frame.normal.astype(np.float64) - expected.normal).max(axis=-1)[off]
            print(f"| {label} | {width}x{height} | {samples} | {frame.gl_renderer} | {int(off.sum())} | {ids} "
                  f"| {error.max():.2g} | {int((error > 1e-3).sum())} | {int((error > 0.1).sum())} |")


if __name__ == "__main__":
    main()

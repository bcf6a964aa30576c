"""Numerical-precision studies behind docs/stability.md: depth resolution and large coordinates.

Owns the two-plane depth-separation study (`depth_separation_table`, rendered through a real
Renderer for each depth mapping) and the float32 vertex-displacement simulation that compares
a naive world-space float32 pipeline with this project's camera-relative one
(`vertex_displacement`). Both are plain functions so the tests and the docs use one code path.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from renderer import mesh as meshes
from renderer import transforms
from renderer.prepare import prepare_frame
from renderer.scene import Scene

__all__ = [
    "DepthMapping",
    "DEPTH_MAPPINGS",
    "two_plane_scene",
    "near_plane_wins",
    "smallest_separated_gap",
    "depth_separation_table",
    "format_depth_table",
    "vertex_displacement",
]

NEAR_COLOR = (1.0, 0.0, 0.0)   # emissive colour of the nearer plane
FAR_COLOR = (0.0, 1.0, 0.0)    # emissive colour of the farther plane
# Relative distance offsets each gap is tried at (see smallest_separated_gap).
JITTER = np.array([1.0, 1.0 + 1.0 / 7.0, 1.0 + 2.0 / 7.0, 1.0 + 3.0 / 7.0, 1.0 + 4.0 / 7.0])


@dataclass(frozen=True)
class DepthMapping:
    """One depth mapping of the study: a name, the far plane (may be inf) and reverse-Z."""
    name: str
    far: float
    reverse_z: bool


DEPTH_MAPPINGS = (
    DepthMapping("standard, far = 1e7 (D24)", 1e7, False),
    DepthMapping("standard, far = inf (D24)", math.inf, False),
    DepthMapping("reverse-Z, far = inf (D32F)", math.inf, True),
)


def two_plane_scene(distance: float, gap: float, mapping: DepthMapping, near: float = 0.01,
                    fovy: float = 30.0) -> Scene:
    """Two camera-facing squares at eye distances `distance` and `distance + gap` (world units).

    The camera sits at the origin looking down -z. Both squares cover the whole view (the
    farther one is entirely behind the nearer), are unlit (emissive red near, green far) and
    the farther one is drawn FIRST, so the nearer one must pass a strict depth test (LESS, or
    GREATER for reverse-Z) to show: equal stored depths leave the far plane visible.
    """
    if not (distance > 0 and gap > 0):
        raise ValueError(f"distance, gap: must be > 0, got distance={distance!r}, gap={gap!r}")
    half = math.tan(math.radians(fovy) / 2.0)

    def square(z, material):
        # Built-in plane (xz, normal +y) turned to face +z; 3x the view's half-width per side.
        size = 3.0 * z * half
        return dict(mesh="plane", material=material, rotate=[90.0, 1.0, 0.0, 0.0],
                    scale=[size, 1.0, size], translate=[0.0, 0.0, -z])

    return Scene.from_dict(dict(
        camera=dict(eye=[0.0, 0.0, 0.0], target=[0.0, 0.0, -1.0], fovy=fovy, aspect=1.0,
                    near=near, far=mapping.far, reverse_z=mapping.reverse_z),
        materials=dict(near=dict(ambient=[0, 0, 0], diffuse=[0, 0, 0], emissive=list(NEAR_COLOR)),
                       far=dict(ambient=[0, 0, 0], diffuse=[0, 0, 0], emissive=list(FAR_COLOR))),
        objects=[square(distance + gap, "far"), square(distance, "near")],
    ))


def near_plane_wins(renderer, distance: float, gap: float, mapping: DepthMapping,
                    near: float = 0.01) -> bool:
    """True when every pixel of renderer.render(two_plane_scene(...)) shows the nearer plane."""
    frame = renderer.render(two_plane_scene(distance, gap, mapping, near))
    rgb = frame.color[..., :3]
    return bool(np.all(rgb == np.round(np.asarray(NEAR_COLOR) * 255).astype(np.uint8)))


def smallest_separated_gap(renderer, distance: float, mapping: DepthMapping, rel_gaps,
                           near: float = 0.01) -> float | None:
    """Smallest relative gap (gap / distance) of the ladder `rel_gaps` from which on (towards
    larger gaps) the nearer plane wins at every rung; None if it loses even at the largest.

    rel_gaps: positive floats. The ladder is walked from the largest gap down and stops at
    the first loss, so a lucky win below a loss does not count. Each rung is tried at the
    distances distance * JITTER: a camera-facing plane has one depth value, so a single
    try can win by the luck of where the two depths fall between quantization steps.
    """
    best = None
    for rel in sorted((float(g) for g in rel_gaps), reverse=True):
        if not all(near_plane_wins(renderer, d, rel * d, mapping, near)
                   for d in distance * JITTER):
            break
        best = rel
    return best


def depth_separation_table(renderer, distances, rel_gaps, mappings=DEPTH_MAPPINGS,
                           near: float = 0.01) -> dict[str, list[float | None]]:
    """{mapping name: [smallest separated relative gap at each distance]} (see above)."""
    return {m.name: [smallest_separated_gap(renderer, d, m, rel_gaps, near) for d in distances]
            for m in mappings}


def format_depth_table(distances, table: dict[str, list[float | None]]) -> str:
    """The study as a Markdown table: one row per distance, one column per mapping."""
    names = list(table)
    lines = ["| distance d | " + " | ".join(names) + " |",
             "|---:|" + "---:|" * len(names)]
    for i, d in enumerate(distances):
        cells = []
        for name in names:
            g = table[name][i]
            cells.append("not separated" if g is None else f"{g:.0e}")
        lines.append(f"| {d:.0e} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def vertex_displacement(offset: float, size_px: int = 1024, distance: float = 5.0,
                        fovy: float = 45.0, segments: int = 32) -> dict[str, float]:
    """Largest on-screen vertex error (pixels) of a unit sphere and camera both moved by offset.

    The sphere sits at (offset, offset, offset), the camera `distance` in front of it,
    on a size_px x size_px image. The exact window position of every vertex is computed in
    float64 from the same float32 object-space vertices the GPU gets. Returns
      "naive": a plain float32 renderer: world-space vertices stored as float32, V and P
               uploaded as float32, clip = P (V x_world) evaluated in float32;
      "ours":  this project's path: prepare_frame's float64 MVP (V @ M cancels the offset
               before the cast) uploaded as float32, clip = MVP x_object in float32.
    """
    sphere = meshes.sphere(segments)
    p32 = sphere.positions                                     # (V, 3) float32, object space
    ones = np.ones((len(p32), 1))
    t = np.full(3, float(offset))
    eye = t + np.array([0.0, 0.0, distance])
    scene = Scene.from_dict(dict(
        camera=dict(eye=eye.tolist(), target=t.tolist(), fovy=fovy, near=0.1, far=100.0),
        objects=[dict(mesh="sphere", segments=segments, translate=t.tolist())]))
    prepared = prepare_frame(scene, size_px, size_px)
    draw = prepared.draws[0]
    model = transforms.translate(t)

    def window(clip):
        return transforms.clip_to_window(np.asarray(clip, dtype=np.float64), size_px, size_px)

    exact = window(np.hstack([p32.astype(np.float64), ones]) @ draw.mvp.T)
    # Naive: the translated vertices are stored in float32 (rounded to 1/16 at 1e6), the
    # matrices too, and the products are float32 (as a vertex shader evaluates them).
    world32 = (np.hstack([p32.astype(np.float64), ones]) @ model.T).astype(np.float32)
    v32 = prepared.view.astype(np.float32)
    p32m = prepared.projection.astype(np.float32)
    naive = window((world32 @ v32.T) @ p32m.T)
    mvp32 = draw.mvp.astype(np.float32)
    ours = window(np.hstack([p32, np.ones((len(p32), 1), np.float32)]) @ mvp32.T)
    return {"naive": float(np.max(np.linalg.norm(naive - exact, axis=1))),
            "ours": float(np.max(np.linalg.norm(ours - exact, axis=1)))}

"""Every shipped scene renders on both backends, is a real picture, and matches its baseline."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from renderer.scene import load_scene

SCENES = sorted((Path(__file__).resolve().parents[1] / "scenes").glob("*.toml"))


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_scene_matches_baseline(renderer_for, path, image_baseline):
    frame = renderer_for(320, 240).render(load_scene(path))
    colours = np.unique(frame.color.reshape(-1, 4), axis=0)
    assert len(colours) > 100, f"{path.name} renders almost uniform ({len(colours)} colours)"
    background = frame.color[0, 0]
    covered = (frame.color != background).any(-1).mean()
    assert 0.05 < covered < 0.95, f"{path.name}: {covered:.0%} of the image covered"
    image_baseline(frame, path.stem)

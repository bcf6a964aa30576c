"""`renderer render --turntable N`: frame 0 is the still render pixel for pixel (APNG, WebP),
frame N - 1 is one orbit step before it, GIF within its palette, MP4 through the video extra;
bad requests are one-line errors (exit 2) that write nothing."""
from __future__ import annotations

import sys

import numpy as np
import pytest
from PIL import Image

from renderer.cli import main
from renderer.files import load_png
from renderer.resources import default_scene_path
from renderer.scene import as_scene
from renderer.views import orbit, with_camera

W, H, N = 80, 60, 6


def frames_of(path) -> list[np.ndarray]:
    with Image.open(path) as image:
        frames = []
        for index in range(image.n_frames):
            image.seek(index)
            frames.append(np.asarray(image.convert("RGBA")).copy())
        return frames


def run(argv, capsys) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def still(tmp_path, default_backend, capsys):
    path = tmp_path / "still.png"
    assert run(["render", "-o", str(path), "--width", str(W), "--height", str(H)], capsys)[0] == 0
    return load_png(path)


@pytest.mark.parametrize("suffix", [".png", ".webp"])
def test_lossless_turntables_start_with_the_still(tmp_path, still, capsys, gl_factory, suffix):
    path = tmp_path / f"spin{suffix}"
    code, out, _ = run(["render", "--turntable", str(N), "--fps", "10", "-o", str(path),
                        "--width", str(W), "--height", str(H)], capsys)
    assert code == 0 and f"{N} frames" in out
    frames = frames_of(path)
    assert len(frames) == N
    assert np.array_equal(frames[0], still)                        # frame 0: the still, pixel for pixel
    scene = as_scene(default_scene_path())
    last = orbit(scene, N)[-1]                                     # one step before the scene's camera
    expected = gl_factory.renderer(None, W, H).render(with_camera(scene, last)).color
    assert np.array_equal(frames[-1], expected)
    assert len({f.tobytes() for f in frames}) == N
    with Image.open(path) as image:
        assert image.info["loop"] == 0
        if suffix == ".png":
            assert image.info["duration"] == pytest.approx(100.0)


def test_gif_turntable_within_its_palette(tmp_path, still, capsys):
    path = tmp_path / "spin.gif"
    assert run(["render", "--turntable", str(N), "-o", str(path), "--width", str(W), "--height", str(H)],
               capsys)[0] == 0
    frames = frames_of(path)
    assert len(frames) == N
    error = np.abs(frames[0][..., :3].astype(int) - still[..., :3])
    assert error.max() <= 8 and error.mean() < 0.5, (error.max(), error.mean())
    with Image.open(path) as image:
        assert image.info["duration"] == 40                        # the default 25 fps


def test_mp4_turntable(tmp_path, default_backend, capsys):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the video extra: pip install -e '.[video]'")
    path = tmp_path / "spin.mp4"
    assert run(["render", "--turntable", "4", "--fps", "8", "-o", str(path), "--width", "81", "--height", "60"],
               capsys)[0] == 0
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert meta["size"] == (82, 60) and meta["fps"] == 8.0        # odd width padded for 4:2:0
    decoded = [np.frombuffer(f, np.uint8) for f in reader]
    assert len(decoded) == 4 and decoded[0].reshape(60, 82, 3)[..., :81].mean() > 5


def test_mp4_without_the_video_extra_names_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)       # import fails as if not installed
    path = tmp_path / "spin.mp4"
    code, _, err = run(["render", "--turntable", "4", "-o", str(path)], capsys)
    assert code == 2 and not path.exists()
    assert err.strip() == ("renderer render: error: --output: .mp4 needs the optional video extra: "
                           "pip install 'renderer[video]' (imageio-ffmpeg)")


@pytest.mark.parametrize("argv, message", [
    (["--turntable", "4", "-o", "{tmp}/spin.avi"], "--output: an animation is .gif, .png, .webp, .mp4"),
    (["--turntable", "4", "--fps", "0", "-o", "{tmp}/spin.gif"], "--fps: must be a number in [1/60, 1000]"),
    (["--turntable", "4", "--fps", "nan", "-o", "{tmp}/spin.gif"], "--fps: must be a number in [1/60, 1000]"),
    (["--fps", "12", "-o", "{tmp}/spin.png"], "--fps: only with --turntable"),
    (["--turntable", "4", "--depth", "{tmp}/d.npy", "-o", "{tmp}/spin.gif"], "--depth: not with --turntable"),
    (["--turntable", "4", "--normal", "{tmp}/n.png", "-o", "{tmp}/spin.gif"],
     "--normal: not with --turntable (renderer batch --outputs normal"),
    (["--turntable", "100001", "-o", "{tmp}/spin.gif"], "--turntable: must be in [1, 100000] (MAX_VIEWS)"),
    (["--turntable", "4000", "--width", "512", "--height", "512", "-o", "{tmp}/spin.gif"],
     "--turntable: 4000 frames of 512 x 512 take 4194304000 bytes"),
    (["--turntable", "4", "-o", "{tmp}/missing/spin.gif"], "--output: directory does not exist"),
])
def test_bad_turntables_are_one_line_errors(tmp_path, capsys, argv, message):
    code, out, err = run(["render"] + [a.format(tmp=tmp_path) for a in argv], capsys)
    assert code == 2 and out == "", (out, err)
    line = err.strip()
    assert "\n" not in line and len(line) <= 300 and message in line, line
    assert list(tmp_path.iterdir()) == []                         # nothing written


def test_camera_options_move_the_turntable_too(tmp_path, default_backend, capsys):
    size = ["--width", str(W), "--height", str(H), "--eye", "0", "3", "8", "--fovy", "30"]
    assert run(["render", "-o", str(tmp_path / "still.png"), *size], capsys)[0] == 0
    assert run(["render", "--turntable", "3", "-o", str(tmp_path / "spin.png"), *size], capsys)[0] == 0
    still = load_png(tmp_path / "still.png")
    assert np.array_equal(frames_of(tmp_path / "spin.png")[0], still)
    assert run(["render", "-o", str(tmp_path / "default.png"), "--width", str(W), "--height", str(H)], capsys)[0] == 0
    assert not np.array_equal(load_png(tmp_path / "default.png"), still)

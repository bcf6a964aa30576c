"""A dataset's files under faults and hostile files (renderer.datafiles): --resume keeps a view
only when its files decode completely and renders the rest again, saying how many and why; a FIFO
in the folder is refused without a hang; two batches into one folder keep each other's scenes in
cameras.json (merged under a lock); a camera file in the format batch writes renders again
(--cameras), its bad entries one-line errors naming the index and the key."""
from __future__ import annotations

import contextlib
import copy
import fcntl
import io
import json
import math
import os
import shutil
import signal
import struct
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import renderer
from helpers import copied_scenes, run_command as run, tree
from renderer.datafiles import npz_bytes
from renderer.resources import default_scene_path
from renderer.scene import Camera
from renderer.views import camera_from_record, camera_record

W, H = 32, 24
SCENES = default_scene_path().parent


def one_line_error(code, out, err, message) -> None:
    line = err.strip()
    assert code == 2 and out == "" and "\n" not in line and len(line) <= 300 and message in line, line


class Hung(BaseException):
    """Raised by `deadline` (a BaseException: no `except Exception` in the code under test takes it)."""


@contextlib.contextmanager
def deadline(seconds: float):
    """Hung raised in the main thread after `seconds`: a blocking open() of a FIFO is interrupted
    by the signal and the test fails instead of waiting for ever."""
    def expire(signum, frame):
        raise Hung(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


# --------------------------------------------------------------------------- --resume

def png_with_damaged_pixels(data: bytes) -> bytes:
    """The PNG with one byte in the middle of its first IDAT chunk's data changed."""
    start = data.index(b"IDAT") + 4
    length = struct.unpack(">I", data[start - 8:start - 4])[0]
    middle = start + length // 2
    return data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1:]


def npz_with_a_wrong_crc(data: bytes) -> bytes:
    """The .npz with the CRC-32 of its member changed in the central directory (what zipfile checks)."""
    at = data.index(b"PK\x01\x02") + 16
    (crc,) = struct.unpack("<I", data[at:at + 4])
    return data[:at] + struct.pack("<I", crc ^ 1) + data[at + 4:]


def png_of(image: np.ndarray, mode: str) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(image, mode).save(buffer, format="PNG")
    return buffer.getvalue()


def npz_pickled() -> bytes:
    """An .npz whose depth member is a pickled object array (np.load refuses it without allow_pickle)."""
    member = io.BytesIO()
    np.lib.format.write_array(member, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        archive.writestr("depth.npy", member.getvalue())
    return buffer.getvalue()


DEPTH = np.zeros((H, W), np.float32)
# view -> (what is done to its files, the reason the summary gives); view 0 is left complete.
DAMAGE = {
    1: (lambda png, npz: (png[:100], npz), "its PNG does not decode"),
    2: (lambda png, npz: (png_with_damaged_pixels(png), npz), "its PNG does not decode"),
    3: (lambda png, npz: (b"", npz), "its PNG does not decode"),
    4: (lambda png, npz: (png, npz_with_a_wrong_crc(npz)), "its .npz does not decode"),
    5: (lambda png, npz: (png, npz[:len(npz) // 2]), "its .npz does not decode"),
    6: (lambda png, npz: (png, npz_pickled()), "its .npz does not decode"),
    7: (lambda png, npz: (png, npz_bytes({"depth": np.zeros((2, 2), np.float32)})),
        "its .npz holds an array of another shape or dtype"),
    8: (lambda png, npz: (png, npz_bytes({"depth": DEPTH.astype(np.float64)})),
        "its .npz holds an array of another shape or dtype"),
    9: (lambda png, npz: (png, npz_bytes({"depth": DEPTH, "normal": np.zeros((H, W, 3), np.float32)})),
        "its .npz holds other outputs"),
    10: (lambda png, npz: (png_of(np.zeros((H // 2, W, 4), np.uint8), "RGBA"), npz),
         "its PNG is of another size or mode"),
    11: (lambda png, npz: (png_of(np.zeros((H, W, 3), np.uint8), "RGB"), npz), "its PNG is of another size or mode"),
    12: (lambda png, npz: (None, npz), "its PNG is missing"),
    13: (lambda png, npz: (png, None), "its .npz is missing"),
    14: (lambda png, npz: (None, None), None),              # nothing there: rendered, not redone
}


def test_resume_renders_again_every_view_whose_files_do_not_decode(tmp_path, default_backend, capsys):
    scene = copied_scenes(tmp_path)[0]
    out = tmp_path / "out"
    options = ["batch", scene, "--views", len(DAMAGE) + 1, "--out", out, "--width", W, "--height", H,
               "--outputs", "color,depth"]
    assert run(options, capsys)[0] == 0
    written = tree(out)
    for view, (damage, _) in DAMAGE.items():
        png, npz = out / f"teapot/{view:04d}.png", out / f"teapot/{view:04d}.npz"
        for path, data in zip((png, npz), damage(png.read_bytes(), npz.read_bytes())):
            path.unlink()
            if data is not None:
                path.write_bytes(data)
    kept = {name: (out / name).stat().st_mtime_ns for name in ("teapot/0000.png", "teapot/0000.npz")}

    code, printed, _ = run(options + ["--resume"], capsys)
    reasons: dict[str, int] = {}
    for _, reason in DAMAGE.values():
        if reason is not None:
            reasons[reason] = reasons.get(reason, 0) + 1
    shown = ", ".join(f"{count} {reason}" for reason, count in sorted(reasons.items()))
    assert code == 0 and (f"{len(DAMAGE)} views rendered ({sum(reasons.values())} redone: {shown}), "
                          f"1 already complete in ") in printed, printed
    assert tree(out) == written                        # every file as the first batch wrote it
    assert {name: (out / name).stat().st_mtime_ns for name in kept} == kept
    result = renderer.batch([scene], len(DAMAGE) + 1, out, width=W, height=H, outputs=("color", "depth"),
                            resume=True, progress=None)
    assert (result.rendered, result.skipped, result.redone) == (0, len(DAMAGE) + 1, {})


@pytest.mark.parametrize("fifo, flag", [("teapot/0001.png", "--resume"), ("teapot/0001.npz", "--resume"),
                                         ("teapot/0001.png", "--overwrite"), ("cameras.json", "--resume"),
                                         ("cameras.json", "--overwrite")])
def test_a_fifo_in_the_folder_is_refused_without_a_hang(tmp_path, default_backend, capsys, fifo, flag):
    scene = copied_scenes(tmp_path)[0]
    out = tmp_path / "out"
    options = ["batch", scene, "--views", 3, "--out", out, "--width", W, "--height", H, "--outputs", "color,depth"]
    assert run(options, capsys)[0] == 0
    (out / fifo).unlink()
    os.mkfifo(out / fifo)
    before = tree(out)
    with deadline(20):
        code, printed, err = run(options + [flag], capsys)
    one_line_error(code, printed, err, f"--out: {out / fifo} is a FIFO, not a regular file")
    assert tree(out) == before


def test_a_folder_where_a_view_file_goes_is_refused(tmp_path, default_backend, capsys):
    scene = copied_scenes(tmp_path)[0]
    out = tmp_path / "out"
    options = ["batch", scene, "--views", 2, "--out", out, "--width", W, "--height", H]
    assert run(options, capsys)[0] == 0
    (out / "teapot/0001.png").unlink()
    (out / "teapot/0001.png").mkdir()
    one_line_error(*run(options + ["--resume"], capsys),
                   f"--out: {out}/teapot/0001.png is a directory, not a regular file")
    shutil.rmtree(out / "teapot")
    (out / "teapot").write_text("")
    one_line_error(*run(options + ["--overwrite"], capsys), f"--out: {out}/teapot is there and is not a folder")


# --------------------------------------------------------------------------- two batches, one folder

def listed(out: Path) -> list[tuple[str, int]]:
    return [(entry["scene"], entry["view"]) for entry in json.loads((out / "cameras.json").read_text())["images"]]


def test_a_second_batch_into_the_folder_keeps_the_first_ones_scenes(tmp_path, default_backend, capsys):
    teapot, teapots = copied_scenes(tmp_path)
    out = tmp_path / "out"
    size = ["--width", W, "--height", H, "--out", out]
    assert run(["batch", teapot, "--views", 2, *size], capsys)[0] == 0
    first = tree(out)
    one_line_error(*run(["batch", teapots, "--views", 3, *size], capsys), "--out: the folder")
    assert tree(out) == first

    assert run(["batch", teapots, "--views", 3, "--resume", *size], capsys)[0] == 0
    assert listed(out) == [("teapot", 0), ("teapot", 1), ("teapots", 0), ("teapots", 1), ("teapots", 2)]
    index = json.loads((out / "cameras.json").read_text())["images"]
    assert index[:2] == json.loads(first["cameras.json"])["images"]          # the first batch's entries as they were
    # --overwrite with fewer views: its scene's entries replaced, the other scene's kept.
    assert run(["batch", teapot, "--views", 1, "--overwrite", *size], capsys)[0] == 0
    assert listed(out) == [("teapot", 0), ("teapots", 0), ("teapots", 1), ("teapots", 2)]
    # A scene that fails before anything of it is written keeps its entries (alone in its batch,
    # that is bad input: exit 2, nothing written).
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "teapot.toml").write_text("[camera]\nfovy = 400\n")
    assert run(["batch", tmp_path / "broken" / "teapot.toml", "--views", 1, "--resume", *size], capsys)[0] == 2
    assert listed(out) == [("teapot", 0), ("teapots", 0), ("teapots", 1), ("teapots", 2)]


def test_an_index_of_other_outputs_or_no_index_is_refused(tmp_path, default_backend, capsys):
    teapot, teapots = copied_scenes(tmp_path)
    out = tmp_path / "out"
    size = ["--width", W, "--height", H, "--out", out]
    assert run(["batch", teapot, teapots, "--views", 1, *size], capsys)[0] == 0
    before = tree(out)
    one_line_error(*run(["batch", teapot, "--views", 1, "--resume", "--outputs", "color,depth", *size], capsys),
                   "--out: cameras.json lists the outputs color for scenes this batch does not render (teapots), "
                   "not color,depth: use another folder")
    assert tree(out) == before
    # Every scene of the index rendered again with the new outputs: one index, one set of outputs.
    assert run(["batch", teapot, teapots, "--views", 1, "--overwrite", "--outputs", "color,depth", *size], capsys)[0] == 0
    assert json.loads((out / "cameras.json").read_text())["outputs"] == ["color", "depth"]

    (out / "cameras.json").write_text('{"images": 3}')
    one_line_error(*run(["batch", teapot, "--views", 1, "--resume", "--outputs", "color,depth", *size], capsys),
                   f"--out: {out}/cameras.json is not an index batch writes (no list of images): move it away, "
                   f"or pass --overwrite to replace it")
    assert run(["batch", teapot, "--views", 1, "--overwrite", "--outputs", "color,depth", *size], capsys)[0] == 0
    assert listed(out) == [("teapot", 0)]


def test_a_batch_waits_for_the_folder_lock_and_merges_what_the_holder_wrote(tmp_path, default_backend):
    teapot, teapots = copied_scenes(tmp_path)
    out, other = tmp_path / "out", tmp_path / "other"
    renderer.batch([teapot], 2, other, width=W, height=H, progress=None)
    out.mkdir()
    results = []
    holder = os.open(out, os.O_RDONLY)               # another batch, holding the lock while it merges
    try:
        fcntl.flock(holder, fcntl.LOCK_EX)
        batch = threading.Thread(target=lambda: results.append(
            renderer.batch([teapots], 2, out, width=W, height=H, resume=True, progress=None)))
        batch.start()
        limit = time.monotonic() + 60
        while len(list((out / "teapots").glob("*.png"))) < 2 and time.monotonic() < limit:
            time.sleep(0.02)
        batch.join(timeout=0.5)                      # time enough to merge and end, were it not locked
        assert batch.is_alive() and not (out / "cameras.json").exists()       # waiting for the lock
        shutil.copy(other / "cameras.json", out / "cameras.json")           # what the holder merges
    finally:
        os.close(holder)
    batch.join(timeout=60)
    assert results and results[0].ok
    assert listed(out) == [("teapot", 0), ("teapot", 1), ("teapots", 0), ("teapots", 1)]


# --------------------------------------------------------------------------- --cameras

CAMERAS = [
    Camera(eye=(1.0, 2.0, 5.0), target=(0.2, 0.1, -0.3), fovy=50.0, near=0.5, far=40.0),
    Camera(eye=(-3.0, 1.0, 2.0), aspect=2.0, reverse_z=True, far=math.inf),
    Camera(eye=(0.0, 4.0, 3.0), far=math.inf),
    Camera(eye=(2.0, 0.5, 3.0), projection="frustum", left=-0.1, right=0.3, bottom=-0.05, top=0.2, near=0.2, far=30.0),
    Camera(eye=(1.0, 1.0, 1.0), up=(0.0, 0.0, 1.0), projection="intrinsics", fx=40.0, fy=38.0, cx=14.5, cy=13.0,
           near=0.1, far=9.0, reverse_z=True),
    Camera(eye=(0.0, 0.0, 6.0), projection="ortho", left=-2.0, right=1.0, bottom=-1.5, top=1.25, near=-1.0, far=12.0),
    Camera(eye=(5.0, -2.0, 1.0), projection="ortho", left=-1.0, right=1.0, bottom=-0.75, top=0.75, near=0.5,
           far=20.0, reverse_z=True),
]


@pytest.mark.parametrize("camera", CAMERAS, ids=range(len(CAMERAS)))
def test_a_camera_record_gives_its_camera_back(camera):
    record = json.loads(json.dumps(camera_record(camera, W, H)))        # through JSON, as a file holds it
    again = camera_record(camera_from_record(record, W, H, Camera()), W, H)
    for key in ("world_to_camera", "camera_to_world", "projection"):
        np.testing.assert_allclose(again[key], record[key], rtol=1e-12, atol=1e-12, err_msg=key)
    assert (again["K"] is None) == (record["K"] is None)
    if record["K"] is not None:
        np.testing.assert_allclose(again["K"], record["K"], rtol=1e-12)


def test_k_without_a_projection_takes_near_and_far_from_the_scene():
    record = camera_record(CAMERAS[0], W, H)
    del record["projection"], record["camera_to_world"]
    scene_camera = Camera(near=0.25, far=7.0, reverse_z=True)
    camera = camera_from_record(record, W, H, scene_camera)
    assert (camera.near, camera.far, camera.reverse_z) == (0.25, 7.0, True)
    np.testing.assert_allclose(camera_record(camera, W, H)["world_to_camera"], record["world_to_camera"], atol=1e-12)
    np.testing.assert_allclose(camera_record(camera, W, H)["K"], record["K"], rtol=1e-12)


def test_a_dataset_renders_again_from_its_cameras_with_other_outputs(tmp_path, default_backend, capsys):
    scenes = copied_scenes(tmp_path)
    first, again = tmp_path / "first", tmp_path / "again"
    assert run(["batch", *scenes, "--views", 3, "--out", first, "--width", 40, "--height", 30,
                "--outputs", "color,depth"], capsys)[0] == 0
    # The size comes from the file; the cameras map onto the scenes by name.
    code, printed, _ = run(["batch", *scenes, "--cameras", first / "cameras.json", "--out", again,
                            "--outputs", "color,depth,object_id"], capsys)
    assert code == 0 and "6 views rendered" in printed
    old, new = tree(first), tree(again)
    for name in old:
        if name.endswith(".png"):
            assert new[name] == old[name], name                     # the same float32 matrices: the same pixels
        elif name.endswith(".npz"):
            with np.load(first / name) as a, np.load(again / name) as b:
                assert sorted(b) == ["depth", "object_id"] and np.array_equal(a["depth"], b["depth"]), name
    old_index = json.loads(old["cameras.json"])["images"]
    new_index = json.loads(new["cameras.json"])["images"]
    assert [(e["file"], e["width"], e["height"]) for e in new_index] == [(e["file"], 40, 30) for e in old_index]
    for a, b in zip(old_index, new_index):
        for key in ("K", "world_to_camera", "camera_to_world", "projection"):
            np.testing.assert_allclose(b[key], a[key], rtol=1e-12, atol=1e-12)


def test_cameras_without_a_scene_are_every_scenes_and_views_name_the_files(tmp_path, default_backend):
    scenes = copied_scenes(tmp_path)
    records = [camera_record(camera, W, H) for camera in CAMERAS[:2]]
    document = {"images": [{**records[0], "view": 7}, {**records[1], "view": 2}]}
    result = renderer.batch(scenes, cameras=document, out=tmp_path / "out", width=W, height=H, progress=None)
    assert result.ok and result.rendered == 4
    assert sorted(tree(tmp_path / "out")) == ["cameras.json", "teapot/0002.png", "teapot/0007.png",
                                              "teapots/0002.png", "teapots/0007.png"]
    # Entries naming a scene are that scene's only; a scene given without any is refused.
    named = {"images": [{**records[0], "scene": "teapot"}, {**records[1], "scene": "elsewhere"}]}
    with pytest.raises(renderer.errors.RendererError,
                       match=r"cameras: no camera for scene 'teapots' \(entries name elsewhere, teapot;"):
        renderer.batch(scenes, cameras=named, out=tmp_path / "named", width=W, height=H, progress=None)
    assert not (tmp_path / "named").exists()
    result = renderer.batch(scenes[:1], cameras=named, out=tmp_path / "named", width=W, height=H, progress=None)
    assert result.rendered == 1 and sorted(tree(tmp_path / "named")) == ["cameras.json", "teapot/0000.png"]


def _edit(path: list, value):
    """An edit of images[1]: set the key at `path` (None as the value deletes it)."""
    def apply(document):
        target = document["images"][1]
        for key in path[:-1]:
            target = target[key]
        if value is None:
            del target[path[-1]]
        else:
            target[path[-1]] = value(target[path[-1]]) if callable(value) else value
        return document
    return apply


def _scaled(matrix, factor):
    return [[x * factor for x in row] for row in matrix]


BAD_ENTRIES = [
    (_edit(["K"], None), "--cameras: images[1].K: missing (every entry needs K and world_to_camera)"),
    (_edit(["world_to_camera"], None), "--cameras: images[1].world_to_camera: missing"),
    (_edit(["K"], [[1, 2], [3, 4]]),
     "--cameras: images[1].K: expected a 3x3 matrix of finite numbers, got [[1, 2], [3, 4]]"),
    (_edit(["K", 0, 1], 0.5), "--cameras: images[1].K: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0"),
    (_edit(["K", 1, 1], -3.0), "--cameras: images[1].K: expected [[fx, 0, cx]"),
    (_edit(["K", 0, 2], "a"), "--cameras: images[1].K: expected a 3x3 matrix of finite numbers"),
    (_edit(["world_to_camera", 0, 3], math.nan),
     "--cameras: images[1].world_to_camera: expected a 4x4 matrix of finite numbers"),
    (_edit(["world_to_camera"], lambda m: _scaled(m, 2.0)),
     "--cameras: images[1].world_to_camera: not a rigid transform"),
    (_edit(["world_to_camera", 3, 0], 1.0), "--cameras: images[1].world_to_camera: not a rigid transform"),
    (_edit(["world_to_camera"], "identity"), "--cameras: images[1].world_to_camera: expected a 4x4 matrix"),
    (_edit(["camera_to_world", 0, 3], 9.0), "--cameras: images[1].camera_to_world: not the inverse of world_to_camera"),
    (_edit(["projection", 0, 0], lambda x: x * 1.1), "--cameras: images[1].projection: does not match K"),
    (_edit(["projection", 3, 2], 0.0),
     "--cameras: images[1].projection: K is a perspective camera's, the projection is not"),
    (_edit(["K"], lambda k: None),
     "--cameras: images[1].K: null (an orthographic camera) needs an orthographic projection"),
    (_edit(["view"], -1), "--cameras: images[1].view: expected an integer in [0, 99999], got -1"),
    (_edit(["view"], 1.5), "--cameras: images[1].view: expected an integer in [0, 99999], got 1.5"),
    (_edit(["view"], True), "--cameras: images[1].view: expected an integer in [0, 99999], got True"),
    (_edit(["view"], 0), "--cameras: images[1].view: view 0 of scene 'teapot' is also images[0]'s"),
    (_edit(["width"], 10), "--cameras: images[1].width: 10, but the batch renders 32 pixels"),
    (_edit(["height"], 0), "--cameras: images[1].height: expected an integer >= 1, got 0"),
    (_edit(["scene"], 3), "--cameras: images[1].scene: expected a scene name, got 3"),
    (_edit(["scene"], ""), "--cameras: images[1].scene: expected a scene name, got ''"),
    (lambda d: {"images": [d["images"][0], [1, 2]]}, "--cameras: images[1]: expected an object, got list"),
    (lambda d: {"images": []}, '--cameras: the list "images" is empty'),
    (lambda d: d["images"], '--cameras: expected an object with a list "images" (the format batch writes), got list'),
]


def test_bad_camera_entries_are_one_line_errors_naming_the_index_and_the_key(tmp_path, capsys):
    scene = copied_scenes(tmp_path)[0]
    records = [camera_record(camera, W, H) for camera in CAMERAS[:2]]
    valid = {"images": [{"scene": "teapot", "view": v, "width": W, "height": H, **r} for v, r in enumerate(records)]}
    path, out = tmp_path / "cameras.json", tmp_path / "out"
    for edit, message in BAD_ENTRIES:
        path.write_text(json.dumps(edit(copy.deepcopy(valid))))
        one_line_error(*run(["batch", scene, "--cameras", path, "--out", out, "--width", W, "--height", H], capsys),
                       message)
        assert not out.exists(), message
    path.write_text("{not json")
    one_line_error(*run(["batch", scene, "--cameras", path, "--out", out], capsys), f"--cameras: {path} is not JSON")
    one_line_error(*run(["batch", scene, "--cameras", tmp_path / "none.json", "--out", out], capsys),
                   f"--cameras: file not found: {tmp_path / 'none.json'}")
    path.unlink()
    os.mkfifo(path)
    with deadline(20):
        one_line_error(*run(["batch", scene, "--cameras", path, "--out", out], capsys),
                       f"--cameras: a FIFO, not a regular file: {path}")
    assert not out.exists()

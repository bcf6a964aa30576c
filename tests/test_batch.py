"""renderer.batch and `renderer batch`: the files of every view (PNG, .npz of the other outputs,
cameras.json), the same bytes in one process, in spawned workers and on Ray (scenes of mesh files
and renderer.Mesh included), failures reported while the rest goes on, --resume, progress, workers
that end with a killed batch, and one-line errors for bad requests. (The dataset's files under
faults: test_batch_files.py.)"""
from __future__ import annotations

import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import renderer
import renderer.errors
import renderer.outputs
from helpers import copied_scenes, run_command as run, tree, write_tetra
from renderer.files import load_png
from renderer.resources import default_scene_path
from renderer.scene import Scene, as_scene
from renderer.views import orbit, with_camera

W, H, VIEWS = 64, 48, 3
SCENES = default_scene_path().parent


def test_batch_writes_each_view_its_arrays_and_cameras(tmp_path, default_backend, gl_factory):
    out = tmp_path / "out"
    result = renderer.batch(copied_scenes(tmp_path), VIEWS, out, width=W, height=H, outputs=("color", "depth"),
                            progress=None)
    assert result.ok and (result.rendered, result.skipped) == (2 * VIEWS, 0)
    assert sorted(tree(out)) == ["cameras.json"] + [f"{s}/{v:04d}.{e}" for s in ("teapot", "teapots")
                                                    for v in range(VIEWS) for e in ("npz", "png")]
    fresh = gl_factory.new_renderer(None, W, H)
    scene = as_scene(SCENES / "teapot.toml")
    for view, camera in enumerate(orbit(scene, VIEWS)):
        frame = fresh.render(with_camera(scene, camera), outputs=("color", "depth"))
        assert np.array_equal(load_png(out / f"teapot/{view:04d}.png"), frame.color)
        with np.load(out / f"teapot/{view:04d}.npz") as arrays:
            assert sorted(arrays) == ["depth"] and np.array_equal(arrays["depth"], frame.depth)
        assert np.mean(frame.depth < 1.0) > 0.05                       # the teapot is in the view

    document = json.loads((out / "cameras.json").read_text())
    assert "looking down -z" in document["convention"] and document["outputs"] == ["color", "depth"]
    images = document["images"]
    assert [(i["file"], i["arrays"], i["view"]) for i in images[:2]] == \
        [("teapot/0000.png", "teapot/0000.npz", 0), ("teapot/0001.png", "teapot/0001.npz", 1)]
    assert len(images) == 2 * VIEWS and all((i["width"], i["height"]) == (W, H) for i in images)
    # The file alone places a world point on the image: OpenCV's K and frame against GL's projection.
    point = np.array([0.4, 1.1, -0.3, 1.0])
    for entry in images:
        world_to_camera, K = np.array(entry["world_to_camera"]), np.array(entry["K"])
        np.testing.assert_allclose(np.array(entry["camera_to_world"]) @ world_to_camera, np.eye(4), atol=1e-12)
        opencv = (np.diag([1.0, -1.0, -1.0, 1.0]) @ world_to_camera @ point)[:3]
        u, v = (K @ (opencv / opencv[2]))[:2]
        clip = np.array(entry["projection"]) @ world_to_camera @ point
        x_w, y_w = (clip[:2] / clip[3] + 1.0) * [W / 2, H / 2]
        np.testing.assert_allclose([u + 0.5, H - v - 0.5], [x_w, y_w], atol=1e-9)


ALL_OUTPUTS = tuple(renderer.outputs.OUTPUTS)


DARK = {"camera": {"eye": [2, 2, 3]}, "lights": [], "objects": [{"mesh": "cube"}]}     # a RendererWarning


def mixed_scenes(tmp_path) -> dict:
    """A scene file, a mesh file (its Mesh, FileMaterial and Texture go to the workers pickled),
    a Scene of a renderer.Mesh with vertex colours under a texture given as an array, and a scene
    that nothing lights (a warning)."""
    mesh = renderer.Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], [[0, 1, 2], [1, 3, 2]],
                         colors=[[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], uvs=[[0, 0], [1, 0], [0, 1], [1, 1]])
    checker = (np.indices((4, 4)).sum(0) % 2 * 200 + 55).astype(np.uint8)[..., None].repeat(3, axis=2)
    arrays = Scene.from_dict({"camera": {"eye": [0.5, 0.5, 2.5], "target": [0.5, 0.5, 0]},
                              "lights": [{"type": "directional", "direction": [0, 0, -1], "space": "camera"}],
                              "materials": {"checked": {"ambient": [0.3, 0.3, 0.3], "texture": checker}},
                              "objects": [{"mesh": mesh, "material": "checked", "two_sided": True}]})
    return {"teapots": copied_scenes(tmp_path)[1], "tetra": write_tetra(tmp_path), "arrays": arrays, "dark": DARK}


def test_every_mode_writes_the_same_bytes(tmp_path, default_backend):
    scenes = mixed_scenes(tmp_path)
    runs = {}
    for name, mode in (("here", {}), ("spawned", {"workers": 2})):
        # A warning of a worker's is issued by the batch, once for its scene.
        with pytest.warns(renderer.RendererWarning) as warned:
            runs[name] = renderer.batch(scenes, VIEWS, tmp_path / name, width=W, height=H, outputs=ALL_OUTPUTS,
                                        progress=None, **mode)
        assert [str(w.message)[:40] for w in warned] == ["scene 'dark': lights: nothing lights the"], name
    here, spawned = runs["here"], runs["spawned"]
    assert here.ok and spawned.ok and spawned.rendered == 4 * VIEWS, spawned.failed
    assert tree(tmp_path / "here") == tree(tmp_path / "spawned")
    with np.load(tmp_path / "here" / "teapots" / "0001.npz") as arrays:
        assert sorted(arrays) == sorted(set(ALL_OUTPUTS) - {"color"})
        assert set(np.unique(arrays["object_id"])) == set(range(7))     # the background and six teapots
    for name in ("tetra", "arrays"):                                     # textures seen, not black
        for view in range(VIEWS):
            image = load_png(tmp_path / "here" / name / f"{view:04d}.png")
            assert len({tuple(p) for p in image[..., :3].reshape(-1, 3)}) > 20, (name, view)


def test_the_command_passes_outputs_by_name(tmp_path, default_backend, capsys):
    code, out, _ = run(["batch", SCENES / "teapots.toml", "--views", "2", "--out", tmp_path / "out", "--width", W,
                        "--height", H, "--outputs", "color,depth,normal,object_id"], capsys)
    assert code == 0 and "2 views rendered" in out
    with np.load(tmp_path / "out" / "teapots" / "0000.npz") as arrays:
        assert sorted(arrays) == ["depth", "normal", "object_id"]
        assert arrays["normal"].shape == (H, W, 3) and arrays["object_id"].dtype == np.int32


@pytest.mark.slow
def test_ray_on_a_local_two_cpu_cluster_writes_the_same_bytes(tmp_path, default_backend):
    ray = pytest.importorskip("ray", reason="the ray extra: pip install -e '.[ray]'")
    scenes = mixed_scenes(tmp_path)
    with pytest.warns(renderer.RendererWarning, match="scene 'dark': lights: nothing lights"):
        here = renderer.batch(scenes, VIEWS, tmp_path / "here", width=W, height=H, outputs=ALL_OUTPUTS,
                              progress=None)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        with pytest.warns(renderer.RendererWarning) as warned:    # the actors' warning, issued here once
            on_ray = renderer.batch(scenes, VIEWS, tmp_path / "ray", width=W, height=H, outputs=ALL_OUTPUTS,
                                    ray=True, progress=None)
        assert [str(w.message)[:40] for w in warned] == ["scene 'dark': lights: nothing lights the"]
        assert ray.is_initialized()                # a session the caller started is left running
    finally:
        ray.shutdown()
    assert here.ok and on_ray.ok and on_ray.rendered == 4 * VIEWS, on_ray.failed
    assert tree(tmp_path / "here") == tree(tmp_path / "ray")


@pytest.mark.slow
def test_the_command_starts_and_stops_a_local_ray_cluster(tmp_path, default_backend, capsys):
    ray = pytest.importorskip("ray", reason="the ray extra: pip install -e '.[ray]'")
    scenes = [*copied_scenes(tmp_path), write_tetra(tmp_path)]          # a mesh file: its Mesh goes to the actors
    options = ["--views", VIEWS, "--width", W, "--height", H, "--outputs", "color,depth"]
    assert run(["batch", *scenes, "--out", tmp_path / "here", *options], capsys)[0] == 0
    code, out, _ = run(["batch", *scenes, "--out", tmp_path / "ray", "--ray", *options], capsys)
    assert code == 0 and f"{3 * VIEWS} views rendered" in out
    assert not ray.is_initialized()                # the cluster it started is gone again
    assert tree(tmp_path / "here") == tree(tmp_path / "ray")


def test_a_failing_scene_is_reported_and_the_rest_go_on(tmp_path, default_backend, capsys):
    good, _ = copied_scenes(tmp_path)
    broken = tmp_path / "broken.toml"
    broken.write_text("[camera]\nfovy = 400\n")
    code, out, err = run(["batch", str(broken), str(good), "--views", "2", "--out", str(tmp_path / "out"),
                          "--width", str(W), "--height", str(H)], capsys)
    assert code == 1 and out == ""
    report = next(line for line in err.splitlines() if line.startswith("batch: scene 'broken' failed: "))
    assert "broken.toml: camera.fovy: must be in (0, 180)" in report, report
    assert err.strip().splitlines()[-1].startswith("renderer batch: 1 of 2 scenes failed; 2 views rendered")
    assert sorted(tree(tmp_path / "out")) == ["cameras.json", "teapot/0000.png", "teapot/0001.png"]
    listed = json.loads((tmp_path / "out" / "cameras.json").read_text())["images"]
    assert [entry["scene"] for entry in listed] == ["teapot", "teapot"]


def test_strict_fails_a_scene_with_a_warning_and_the_rest_go_on(tmp_path, default_backend, capsys):
    good = copied_scenes(tmp_path)[0]
    dark = tmp_path / "dark.toml"
    dark.write_text('lights = []\n[camera]\neye = [2, 2, 3]\n[[objects]]\nmesh = "cube"\n')
    options = ["batch", dark, good, "--views", 2, "--width", W, "--height", H]
    code, _, err = run(options + ["--out", tmp_path / "lenient"], capsys)
    assert code == 0 and err.count("renderer batch: warning: scene 'dark': lights: nothing lights the") == 1, err
    code, _, err = run(options + ["--out", tmp_path / "strict", "--strict"], capsys)
    assert code == 1 and "batch: scene 'dark' failed: lights: nothing lights the" in err and "warning" not in err
    assert sorted(tree(tmp_path / "strict")) == ["cameras.json", "teapot/0000.png", "teapot/0001.png"]


def test_a_scene_that_fails_while_rendering_stops_alone(tmp_path, default_backend):
    mesh = tmp_path / "gone.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    # A camera of its own: nothing reads the mesh before its views are rendered (a scene without
    # one is framed, which reads it).
    vanishing = Scene.from_dict({"camera": {}, "objects": [{"mesh": str(mesh)}]})
    mesh.unlink()                                  # valid when loaded, missing when rendered
    good = as_scene(SCENES / "teapot.toml")
    log = io.StringIO()
    result = renderer.batch({"vanishing": vanishing, "good": good}, 10, tmp_path / "out", width=W, height=H,
                            progress=log)
    assert list(result.failed) == ["vanishing"] and "file not found" in result.failed["vanishing"]
    assert result.rendered == 10 and "scene 'vanishing' failed" in log.getvalue()
    assert sorted(p.name for p in (tmp_path / "out" / "vanishing").iterdir()) == []


def test_resume_renders_only_what_is_missing(tmp_path, default_backend):
    scenes = copied_scenes(tmp_path)[:1]
    out = tmp_path / "out"
    renderer.batch(scenes, 4, out, width=W, height=H, outputs=("color", "depth"), progress=None)
    before = tree(out)
    (out / "teapot/0002.png").unlink()
    (out / "teapot/0003.npz").unlink()
    (out / "teapot/0000.npz").write_bytes(b"not a zip")           # not what --resume calls complete
    stamps = {name: (out / name).stat().st_mtime_ns for name in ("teapot/0001.png", "teapot/0001.npz")}
    result = renderer.batch(scenes, 4, out, width=W, height=H, outputs=("color", "depth"), resume=True,
                            progress=None)
    assert (result.rendered, result.skipped) == (3, 1)
    assert tree(out) == before
    assert {name: (out / name).stat().st_mtime_ns for name in stamps} == stamps
    # Another size is another dataset: nothing of the old one counts as complete.
    again = renderer.batch(scenes, 4, out, width=W + 2, height=H, resume=True, progress=None)
    assert (again.rendered, again.skipped) == (4, 0)


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_plain_lines_and_a_bar_on_a_terminal(tmp_path, default_backend):
    scenes = copied_scenes(tmp_path)[:1]
    log = io.StringIO()
    renderer.batch(scenes, 2, tmp_path / "a", width=W, height=H, progress=log)
    assert log.getvalue().startswith("batch: 2/2 views, ") and "s left" in log.getvalue()
    pytest.importorskip("tqdm", reason="the progress extra: pip install -e '.[progress]'")
    terminal = _Terminal()
    renderer.batch(scenes, 2, tmp_path / "b", width=W, height=H, progress=terminal)
    assert "batch: 100%" in terminal.getvalue() and "2/2" in terminal.getvalue()


@pytest.mark.parametrize("argv, message", [
    (["--views", "2", "--outputs", "color,bogus"], "--outputs: unknown output 'bogus'"),
    (["--views", "100001"], "--views: must be in [1, 100000] (MAX_VIEWS)"),
    (["--views", "0"], "argument --views: expected a positive integer"),
    (["--views", "2", "--workers", "2", "--ray"], "argument --ray: not allowed with argument --workers"),
    (["--views", "2", "--width", "9000", "--height", "9000"], "--width x --height: 9000 x 9000"),
    (["--views", "2", "--outputs", ","], "--outputs: expected comma-separated output names (renderer.outputs), got ','"),
    (["--views", "2", "--outputs", "color,,depth"], "--outputs: expected comma-separated output names"),
    (["--views", "2", "--outputs", "depth,color,depth"], "--outputs: 'depth' is named twice"),
    (["--views", "2", "--resume", "--overwrite"], "argument --overwrite: not allowed with argument --resume"),
    (["--views", "2", "--cameras", "cameras.json"], "argument --cameras: not allowed with argument --views"),
    ([], "one of the arguments --views --cameras is required"),
    (["--views", "2", "--ray", ""], "--ray: expected True or a cluster address, got ''"),
    (["--views", "2", "--out", ""], "--out: expected a folder, got ''"),
])
def test_bad_batches_are_one_line_errors(tmp_path, capsys, argv, message):
    code, out, err = run(["batch", str(SCENES / "teapot.toml"), "--out", str(tmp_path / "out")] + argv, capsys)
    line = err.strip()
    assert code == 2 and out == "" and "\n" not in line and len(line) <= 300 and message in line, line
    assert not (tmp_path / "out").exists()


def test_bad_python_arguments_are_refused_before_any_work(tmp_path):
    cases = [(dict(backend="vulkan"), "backend: unknown backend 'vulkan'"),
             (dict(shading="toon"), "shading: expected one of flat, gouraud, phong, got 'toon'"),
             (dict(workers=0), "workers: expected a positive integer, got 0"),
             (dict(ray=3), "ray: expected True or a cluster address, got 3"),
             (dict(outputs=("color", "bogus")), "outputs: unknown output 'bogus'"),
             (dict(outputs=()), "outputs: expected at least one output name, got none"),
             (dict(outputs=["depth", "depth"]), "outputs: 'depth' is named twice"),
             (dict(ray=""), "ray: expected True or a cluster address, got ''"),
             (dict(resume=True, overwrite=True), "resume: not with overwrite"),
             (dict(cameras={"images": []}), "views: give either views (an orbit of N views) or cameras (a camera "
                                            "file), not both"),
             (dict(views=None), "views: give either views (an orbit of N views) or cameras (a camera file), "
                                "not neither")]
    for options, message in cases:
        with pytest.raises(renderer.errors.RendererError, match=re.escape(message)):
            renderer.batch([SCENES / "teapot.toml"], options.pop("views", 2), tmp_path / "out", **options)
    with pytest.raises(renderer.errors.RendererError, match=re.escape("out: expected a folder, got None")):
        renderer.batch([SCENES / "teapot.toml"], 2)
    with pytest.raises(renderer.errors.RendererError, match=r"scenes\[0\]: a scene without a file"):
        renderer.batch([Scene()], 2, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "out").write_text("a file")
    code, _, err = run(["batch", SCENES / "teapot.toml", "--views", "2", "--out", tmp_path / "out"], capsys)
    assert code == 2 and err.startswith("renderer batch: error: --out: cannot make the folder "), err


def test_two_scenes_with_one_name_are_refused(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    paths = [shutil.copy(SCENES / "teapot.toml", tmp_path / d / "teapot.toml") for d in ("a", "b")]
    code, _, err = run(["batch", *paths, "--views", "2", "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and "scenes: two scenes named 'teapot'" in err and not (tmp_path / "out").exists()


def test_ray_without_the_extra_names_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    code, _, err = run(["batch", str(SCENES / "teapot.toml"), "--views", "2", "--ray", "--out",
                        str(tmp_path / "out")], capsys)
    assert code == 2 and err.strip() == ("renderer batch: error: --ray: needs the optional Ray extra: "
                                         "pip install 'renderer[ray]'")
    assert not (tmp_path / "out").exists()


def test_ray_at_an_address_where_nothing_listens_is_one_line(tmp_path, capsys, monkeypatch):
    import socket
    import types

    monkeypatch.setitem(sys.modules, "ray", types.ModuleType("ray"))   # the extra, as far as import goes

    with socket.socket() as probe:             # a port that was free a moment ago
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    code, _, err = run(["batch", SCENES / "teapot.toml", "--views", "2", "--ray", f"127.0.0.1:{port}",
                        "--out", tmp_path / "out"], capsys)
    assert code == 2 and err.startswith(f"renderer batch: error: --ray: cannot reach the cluster at "
                                        f"'127.0.0.1:{port}': "), err
    assert not (tmp_path / "out").exists()


def test_a_mesh_file_is_a_scene_framed_as_render_frames_it(tmp_path, default_backend, capsys):
    mesh = tmp_path / "tetra.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    assert run(["render", mesh, "-o", tmp_path / "still.png", "--width", W, "--height", H], capsys)[0] == 0
    assert run(["batch", mesh, "--views", "2", "--out", tmp_path / "out", "--width", W, "--height", H], capsys)[0] == 0
    first = load_png(tmp_path / "out" / "tetra" / "0000.png")
    assert np.array_equal(first, load_png(tmp_path / "still.png")) and np.mean(first[..., :3].sum(-1) > 30) > 0.02


def test_the_function_and_its_module_have_different_names():
    import importlib.util

    import renderer.dataset
    from renderer.dataset import BatchResult

    # No module renderer.batch: importing one would set the package's attribute `batch` to it.
    assert importlib.util.find_spec("renderer.batch") is None
    assert callable(renderer.batch) and renderer.batch is renderer.dataset.batch
    assert renderer.BatchResult is BatchResult and {"BatchResult", "batch"} <= set(renderer.__all__)


def test_a_non_empty_folder_needs_resume_or_overwrite(tmp_path, default_backend, capsys):
    scene = copied_scenes(tmp_path)[0]
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    options = ["batch", scene, "--views", 2, "--out", out, "--width", W, "--height", H]
    code, _, err = run(options, capsys)
    assert code == 2 and err.startswith(f"renderer batch: error: --out: the folder {out} is not empty: pass "
                                        f"--resume") and "\n" not in err.strip(), err
    assert tree(out) == {"notes.txt": b"mine"}
    with pytest.raises(renderer.errors.RendererError, match="out: the folder .* is not empty"):
        renderer.batch([scene], 2, out, width=W, height=H, progress=None)

    assert run(options + ["--overwrite"], capsys)[0] == 0
    first = tree(out)
    inodes = {name: (out / name).stat().st_ino for name in first}
    code, printed, _ = run(options + ["--overwrite"], capsys)
    assert code == 0 and "2 views rendered" in printed
    assert tree(out) == first and first["notes.txt"] == b"mine"
    assert all((out / name).stat().st_ino != inodes[name] for name in ("teapot/0000.png", "teapot/0001.png"))
    result = renderer.batch([scene], 2, out, width=W, height=H, overwrite=True, progress=None)
    assert (result.rendered, result.skipped) == (2, 0) and tree(out) == first


def _children(pid: int) -> set[int]:
    """The processes whose parent is `pid` (from /proc)."""
    found = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = Path(f"/proc/{entry}/stat").read_text().rpartition(")")[2].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.add(int(entry))
    return found


def _alive(pid: int) -> bool:
    """Whether `pid` runs (a zombie that no one has reaped yet does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the workers in /proc")
def test_workers_end_when_the_batch_is_killed(tmp_path, default_backend):
    mesh = write_tetra(tmp_path)                   # and `renderer batch MESH --workers 2` renders
    out = tmp_path / "out"
    command = [sys.executable, "-m", "renderer", "batch", str(mesh), "--views", "2000", "--width", "16",
               "--height", "16", "--workers", "2", "--out", str(out)]
    batch = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path)
    workers: set[int] = set()
    try:
        _first_view(batch, out / "tetra", seconds=60)
        workers = _children(batch.pid)             # two workers and multiprocessing's resource tracker
        assert len(workers) == 3, workers
        batch.kill()
        batch.wait()
        # Standard error ends (as a `| tee` needs) once no process holds it any more.
        reader = threading.Thread(target=batch.stderr.read, daemon=True)
        reader.start()
        reader.join(timeout=10)
        assert not reader.is_alive(), f"standard error still held by {[p for p in workers if _alive(p)]}"
        assert _gone(workers, seconds=5) == []
    finally:
        if batch.poll() is None:
            batch.kill()
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)        # leave nothing behind when the test fails
        batch.stderr.close()


@pytest.mark.slow
def test_ray_actors_end_when_the_batch_is_killed(tmp_path, default_backend):
    """The actors of the cluster the command started end with it. (Ray's own dashboard and
    runtime-env agents outlive a killed driver by about a minute; they are ended here.)"""
    pytest.importorskip("ray", reason="the ray extra: pip install -e '.[ray]'")
    mesh = write_tetra(tmp_path)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "renderer", "batch", str(mesh), "--views", "20000", "--width", "16",
               "--height", "16", "--ray", "--out", str(out)]          # an actor per CPU
    batch = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path)
    started: set[int] = set()
    try:
        _first_view(batch, out / "tetra", seconds=120)
        started = _descendants(batch.pid)
        actors = [pid for pid in started if _command_line(pid).startswith("ray::_RayWorker")]
        assert actors, "no Ray actor found"
        batch.kill()
        batch.wait()
        assert _gone(actors, seconds=10) == []
    finally:
        if batch.poll() is None:
            batch.kill()
        for pid in started:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        batch.stderr.close()


def _first_view(batch: subprocess.Popen, folder: Path, seconds: float) -> None:
    """Wait until the running batch has written a view into `folder` (its workers are up)."""
    deadline = time.monotonic() + seconds
    while not list(folder.glob("*.png")):
        assert batch.poll() is None, batch.stderr.read().decode()
        assert time.monotonic() < deadline, f"no view written in {seconds} s"
        time.sleep(0.05)


def _gone(pids, seconds: float) -> list[int]:
    """The processes of `pids` still running after up to `seconds`."""
    deadline = time.monotonic() + seconds
    while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [pid for pid in pids if _alive(pid)]


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        children = _children(todo.pop())
        todo.extend(children - found)
        found |= children
    return found


def _command_line(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def test_a_batch_of_no_scene_that_can_be_read_is_refused_writing_nothing(tmp_path, capsys):
    from renderer.cli import main

    out = tmp_path / "data"
    assert main(["batch", str(tmp_path / "missing.obj"), "--views", "2", "--out", str(out)]) == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith("renderer batch: error: scenes: no scene can be rendered; 'missing': ")
    assert not out.exists()

"""Batches of views for datasets: each scene seen by `views` cameras on renderer.orbit, written as
OUT/<scene stem>/<view:04d>.png (the colour), OUT/<scene stem>/<view:04d>.npz (the other outputs)
and OUT/cameras.json (each image's K and camera matrices), rendered in this process, in K spawned
worker processes or on Ray actors (each owning one Renderer). Every mode writes the same bytes.
"""
from __future__ import annotations

import io
import json
import math
import numbers
import os
import sys
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from . import limits
from .errors import RendererError
from .files import atomic_write
from .heap import keep_freed_memory
from .outputs import resolve as outputs_of
from .backends import BACKENDS
from .scene import MESH_EXTENSIONS, SHADINGS, Camera, Scene, as_scene
from .views import camera_record, check_views, orbit

__all__ = ["batch", "BatchResult", "CAMERAS_FILE", "CONVENTION"]

CAMERAS_FILE = "cameras.json"
RAY_EXTRA = "pip install 'renderer[ray]'"
# Views one task renders: a worker renders them with render_views (meshes from its caches) and
# sends their files back together; small enough that the progress moves and K workers share
# the tail of the batch evenly.
CHUNK = 8
# The zip date of every .npz member: np.savez stamps the time of writing, which would make two
# runs of the same batch differ.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)

CONVENTION = (
    "Matrices act on column vectors (p_camera = world_to_camera @ p_world, homogeneous). The camera "
    "frame is OpenGL's: x right, y up, the camera looking down -z. K is OpenCV's intrinsics of the "
    "image (pixels, pixel centres at integer coordinates, x right, y down; null for an orthographic "
    "camera); OpenCV's camera frame is diag(1, -1, -1, 1) @ world_to_camera. projection is the "
    "OpenGL clip matrix (NDC z in [-1, 1], or [0, 1] with reverse_z). Images are PNG RGBA, row 0 at "
    "the top; the .npz beside an image holds its other outputs as float32/int32 arrays of the same "
    "height and width.")


@dataclass(frozen=True)
class _Job:
    """What every worker needs to know besides its tasks (picklable)."""
    width: int
    height: int
    backend: str | None
    outputs: tuple[str, ...]
    shading: str | None


@dataclass(frozen=True)
class _Task:
    """Some views of one scene, rendered by one worker."""
    scene_name: str
    scene: Scene
    views: tuple[int, ...]
    cameras: tuple[Camera, ...]


@dataclass
class BatchResult:
    """What a batch did: views rendered now, views found complete (resume), failed scenes."""
    out: Path
    rendered: int = 0
    skipped: int = 0
    failed: dict[str, str] = field(default_factory=dict)     # scene name -> its error, one line
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed

    @property
    def views_per_second(self) -> float:
        return self.rendered / self.seconds if self.seconds > 0 else math.nan

    def summary(self) -> str:
        text = f"{self.rendered} views rendered"
        if self.skipped:
            text += f", {self.skipped} already complete"
        text += f" in {self.seconds:.1f} s ({self.views_per_second:.1f} views/s)"
        if self.failed:
            text += f"; {len(self.failed)} scene{'s' if len(self.failed) > 1 else ''} failed: {', '.join(self.failed)}"
        return text


# --------------------------------------------------------------------------- what a worker does

# zlib level of the batch's PNGs: at 256 x 256 the teapot took 2.7 ms and 20.6 KB at level 3
# against 5.9 ms and 17.3 KB at Pillow's default 6, which cost as much as rendering the view.
PNG_LEVEL = 3


def png_bytes(color: np.ndarray) -> bytes:
    """The view's colour as an RGBA PNG (the same pixels as `renderer render -o x.png`)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(color), "RGBA").save(buffer, format="PNG", compress_level=PNG_LEVEL)
    return buffer.getvalue()


# zlib level of the .npz members: a 256 x 256 depth took 2.1 ms and 51.0 KB at level 1 against
# 8.2 ms and 49.7 KB at zlib's default 6.
NPZ_LEVEL = 1


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """np.savez_compressed's format (np.load reads it) without the time of writing in it."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", allowZip64=True) as archive:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            archive.writestr(info, member.getvalue(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=NPZ_LEVEL)
    return buffer.getvalue()


def _files_of(job: _Job, task: _Task, renderer) -> list[tuple[str, bytes]]:
    """Render the task's views; the (relative path, bytes) of every file they make."""
    extra = [name for name in job.outputs if name != "color"]
    files = []
    frames = renderer.render_views(task.scene, task.cameras, shading=job.shading, outputs=job.outputs)
    for view, frame in zip(task.views, frames, strict=True):
        stem = f"{task.scene_name}/{view:04d}"
        files.append((stem + ".png", png_bytes(frame.color)))
        if extra:
            files.append((stem + ".npz", npz_bytes({name: getattr(frame, name) for name in extra})))
    return files


def _run_task(job: _Job, task: _Task, renderer) -> tuple[str, list | None, str | None]:
    """(scene name, files, None), or (scene name, None, the error) for bad input: the batch
    reports it and goes on with the other scenes."""
    try:
        return task.scene_name, _files_of(job, task, renderer), None
    except (RendererError, ValueError, OSError) as error:
        return task.scene_name, None, _one_line(error)


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or type(error).__name__
    return text if len(text) <= 240 else text[:237] + "..."


def _open_renderer(job: _Job, device: int | None = None):
    from .pipeline import Renderer

    return Renderer(job.width, job.height, backend=job.backend, device=device)


# One Renderer per worker process, made by its first task (a process that cannot start GL
# reports the ContextError for each task it gets, like a bad scene).
_worker_renderer = None


def _process_task(job: _Job, task: _Task):
    global _worker_renderer
    try:
        if _worker_renderer is None:
            _worker_renderer = _open_renderer(job)
    except RendererError as error:
        return task.scene_name, None, _one_line(error)
    return _run_task(job, task, _worker_renderer)


class _RayWorker:
    """A Ray actor's state: one Renderer for every task it is given, made by the first (a node
    that cannot start GL reports the ContextError for each task, like a bad scene). An actor
    given a GPU renders on it: Ray's GPU id is taken as the EGL device index (on NVIDIA machines
    EGL lists the GPUs in CUDA's order)."""

    def __init__(self, job: _Job):
        self.job = job
        self.renderer = None

    def run(self, task: _Task):
        if self.renderer is None:
            import ray

            gpus = ray.get_gpu_ids()
            try:
                self.renderer = _open_renderer(self.job, device=int(gpus[0]) if gpus else None)
            except RendererError as error:
                return task.scene_name, None, _one_line(error)
        return _run_task(self.job, task, self.renderer)


# --------------------------------------------------------------------------- the three modes

def _run_here(job: _Job, tasks: list[_Task], failed: dict):
    if not tasks:
        return
    with _open_renderer(job) as renderer:
        for task in tasks:
            if task.scene_name not in failed:      # the rest of a failed scene is not rendered
                yield _run_task(job, task, renderer)


def _run_processes(job: _Job, tasks: list[_Task], failed: dict, workers: int):
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    if not tasks:
        return
    # spawn: a fork child of a process that used GL could not render (context.forked_after_gl).
    context = multiprocessing.get_context("spawn")
    queue = list(reversed(tasks))
    # The workers are processes of their own, rendering only: freed memory stays in them (renderer.heap).
    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=context,
                               initializer=keep_freed_memory)
    try:
        pending = set()
        while queue or pending:
            # Two tasks a worker in flight: each has the next one queued while it renders.
            while queue and len(pending) < 2 * workers:
                task = queue.pop()
                if task.scene_name not in failed:
                    pending.add(pool.submit(_process_task, job, task))
            if not pending:
                break
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
    finally:                                # on an error or Ctrl-C: no new task starts
        pool.shutdown(wait=True, cancel_futures=True)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise RendererError(f"ray: needs the optional Ray extra: {RAY_EXTRA}") from None
    return ray


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """RendererError unless something listens at a "host:port" (or "ray://host:port") address:
    ray.init would otherwise retry an unreachable cluster for minutes. Other forms ("auto") are
    left to Ray."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or not host:
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as error:
        raise RendererError(f"ray: cannot reach the cluster at {address[:100]!r}: "
                            f"{error.strerror or error}") from None


def _run_ray(job: _Job, tasks: list[_Task], failed: dict, address: str | None, actors: int | None):
    ray = _import_ray()
    if not tasks:
        return
    started = not ray.is_initialized()
    if started:
        try:
            ray.init(address=address) if address else ray.init()
        except Exception as error:     # Ray raises many types for a cluster it cannot start or reach
            where = f" at {address[:100]!r}" if address else ""
            raise RendererError(f"ray: cannot start or join the cluster{where}: {_one_line(error)}") from None
    try:
        resources = ray.cluster_resources()
        gpus = int(resources.get("GPU", 0))
        count = actors or gpus or max(1, int(resources.get("CPU", 1)))
        # One GPU per actor where the cluster has GPUs: each actor's Renderer gets its own device.
        options = {"num_gpus": 1} if gpus else {"num_cpus": 1}
        remote = ray.remote(**options)(_RayWorker)
        workers = [remote.remote(job) for _ in range(min(count, len(tasks)))]
        queue = list(reversed(tasks))
        in_flight = {}

        def send(worker) -> None:
            while queue:
                task = queue.pop()
                if task.scene_name not in failed:
                    in_flight[worker.run.remote(task)] = worker
                    return

        for worker in workers:             # two tasks each: one renders while the next is sent
            send(worker)
            send(worker)
        while in_flight:
            done, _ = ray.wait(list(in_flight), num_returns=1)
            worker = in_flight.pop(done[0])
            send(worker)
            yield ray.get(done[0])
        for worker in workers:
            ray.kill(worker)
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------- progress

class _Progress:
    """A tqdm bar (rate, time left) when the stream is a terminal and tqdm is installed (the
    `progress` extra); otherwise a plain line every `every` seconds and at the end."""

    def __init__(self, total: int, stream, every: float = 5.0):
        self.total, self.stream, self.every = total, stream, every
        self.done, self.shown, self.start, self.last = 0, -1, time.monotonic(), time.monotonic()
        self.bar = None
        if stream is not None and total and getattr(stream, "isatty", lambda: False)():
            try:
                from tqdm import tqdm
            except ImportError:
                pass
            else:
                self.bar = tqdm(total=total, unit="view", file=stream, desc="batch", dynamic_ncols=True)

    def update(self, count: int) -> None:
        self.done += count
        if self.bar is not None:
            self.bar.update(count)
            return
        if self.stream is not None and time.monotonic() - self.last >= self.every:
            self._line()

    def _line(self) -> None:
        self.last = now = time.monotonic()
        self.shown = self.done
        rate = self.done / (now - self.start) if now > self.start else math.inf
        left = f"{(self.total - self.done) / rate:.0f} s left" if rate > 0 else "time left unknown"
        print(f"batch: {self.done}/{self.total} views, {rate:.1f} views/s, {left}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.stream is not None and self.total and self.shown != self.done:
            self._line()


# --------------------------------------------------------------------------- the batch

def _named_scenes(scenes) -> list[tuple[str, Any]]:
    """(name, scene or path) pairs: a path's stem, a Scene's source stem, or a mapping's keys."""
    if isinstance(scenes, Mapping):
        pairs = list(scenes.items())
    else:
        if isinstance(scenes, (str, os.PathLike, Scene)):
            scenes = [scenes]
        pairs = []
        for index, scene in enumerate(scenes):
            if isinstance(scene, (str, os.PathLike)):
                pairs.append((Path(scene).stem, scene))
            elif isinstance(scene, Scene) and scene.source is not None:
                pairs.append((Path(scene.source).stem, scene))
            else:
                raise RendererError(f"scenes[{index}]: a scene without a file has no name for its folder; "
                                    f"pass a mapping {{name: scene}}")
    seen: dict[str, Any] = {}
    for name, scene in pairs:
        if not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name \
                or name == CAMERAS_FILE:
            raise RendererError(f"scenes: {name!r} cannot name a folder (a non-empty name without slashes)")
        if name in seen:
            raise RendererError(f"scenes: two scenes named {name!r} ({_shown(seen[name])} and {_shown(scene)}) "
                                f"would write the same folder")
        seen[name] = scene
    if not pairs:
        raise RendererError("scenes: no scenes given")
    return pairs


def _scene_of(source, width: int, height: int) -> Scene:
    """A Scene, dict or .toml path as renderer.render takes it; a mesh file framed as
    `renderer render model.obj` frames it (renderer.framing)."""
    from .framing import scene_of
    from .prepare import complete_scene

    return complete_scene(scene_of(source), width, height)


def _shown(scene) -> str:
    return str(scene)[:80] if isinstance(scene, (str, os.PathLike)) else "a Scene"


def _complete(directory: Path, view: int, width: int, height: int, extra: list[str]) -> bool:
    """The view's files are there and are of this batch (--resume): a PNG of this size and, for
    other outputs, an .npz holding each of them. Files are written atomically, so an existing
    file is never half written."""
    from PIL import Image

    try:
        with Image.open(directory / f"{view:04d}.png") as image:
            if image.size != (width, height):
                return False
        if extra:
            with zipfile.ZipFile(directory / f"{view:04d}.npz") as archive:
                if not {f"{name}.npy" for name in extra} <= set(archive.namelist()):
                    return False
    except (OSError, zipfile.BadZipFile, ValueError):
        return False
    return True


def _positive(value, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise RendererError(f"{field}: expected a positive integer, got {value!r}")
    return int(value)


def batch(scenes, views: int, out: str | os.PathLike, *, width: int = 256, height: int = 256,
          outputs: Iterable[str] | str | None = None, workers: int | None = None,
          ray: bool | str | None = None, resume: bool = False, backend: str | None = None,
          shading: str | None = None, progress=True) -> BatchResult:
    """Render `views` views of every scene on renderer.orbit (view 0: the scene's own camera).

    scenes: .toml or mesh file paths (a mesh framed as `renderer render model.obj` frames it),
    Scenes with a source file, or a mapping {name: scene}; each writes
    out/<name>/<view:04d>.png and, when outputs other than "color" are asked for (renderer.outputs),
    out/<name>/<view:04d>.npz with those arrays; out/cameras.json lists every image with its K and
    matrices (see CONVENTION). workers=K renders in K spawned processes; ray=True (or an address)
    on Ray actors, `workers` of them (default: one per GPU of the cluster, else one per CPU).
    resume skips views whose files are complete. A scene that fails is reported in the result
    (and on `progress`) and the others go on; progress: True for standard error, a stream, or
    None for none.
    """
    started = time.monotonic()
    progress = sys.stderr if progress is True else progress or None
    views = check_views(views, "views")
    width, height = limits.check_size(width, height)
    limits.check_image_size(width, height)
    try:
        names = outputs_of(outputs)
    except ValueError as error:             # "outputs: unknown output ..."
        raise RendererError(str(error)) from None
    extra = [name for name in names if name != "color"]
    if backend is not None and backend not in BACKENDS:
        raise RendererError(f"backend: unknown backend {backend!r} (known: {', '.join(BACKENDS)})")
    if shading is not None and shading not in SHADINGS:
        raise RendererError(f"shading: expected one of {', '.join(SHADINGS)}, got {shading!r}")
    if workers is not None:
        workers = _positive(workers, "workers")
    if ray is not None and not isinstance(ray, (bool, str)):
        raise RendererError(f"ray: expected True or a cluster address, got {ray!r}")
    if ray:
        _import_ray()                       # before anything is written: is the extra installed?
        if isinstance(ray, str):
            _check_reachable(ray)
    job = _Job(width, height, backend, names, shading)
    out = Path(out)
    result = BatchResult(out=out)
    pairs = _named_scenes(scenes)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise RendererError(f"out: cannot make the folder {str(out)[:100]}: {error.strerror or error}") from None

    records: dict[str, list[dict]] = {}
    tasks: list[_Task] = []
    for name, source in pairs:
        try:
            scene = _scene_of(source, width, height)
            cameras = orbit(scene, views)
            records[name] = [camera_record(camera, width, height) for camera in cameras]
        except (RendererError, ValueError, OSError) as error:
            _report(result, name, _one_line(error), progress)
            continue
        directory = out / name
        directory.mkdir(exist_ok=True)
        todo = [view for view in range(views) if not (resume and _complete(directory, view, width, height, extra))]
        result.skipped += views - len(todo)
        for start in range(0, len(todo), CHUNK):
            chunk = tuple(todo[start:start + CHUNK])
            tasks.append(_Task(name, scene, chunk, tuple(cameras[view] for view in chunk)))

    if ray:
        runs = _run_ray(job, tasks, result.failed, ray if isinstance(ray, str) else None, workers)
    elif workers is not None and workers > 1:
        runs = _run_processes(job, tasks, result.failed, workers)
    else:
        runs = _run_here(job, tasks, result.failed)
    meter = _Progress(sum(len(task.views) for task in tasks), progress)
    try:
        for name, files, error in runs:
            if error is not None:
                if name not in result.failed:
                    _report(result, name, error, progress)
                continue
            if name in result.failed:           # rendered before another part of it failed
                continue
            for relative, data in files:
                atomic_write(out / relative, lambda handle, data=data: handle.write(data), "out")
            count = sum(1 for relative, _ in files if relative.endswith(".png"))
            result.rendered += count
            meter.update(count)
    finally:
        meter.close()

    _write_cameras(out, [(name, records[name]) for name, _ in pairs if name in records and name not in result.failed],
                   width, height, names)
    result.seconds = time.monotonic() - started
    return result


def _report(result: BatchResult, name: str, error: str, progress) -> None:
    result.failed[name] = error
    if progress is not None:
        print(f"batch: scene {name!r} failed: {error}", file=progress, flush=True)


def _write_cameras(out: Path, scenes: list[tuple[str, list[dict]]], width: int, height: int,
                   outputs: tuple[str, ...]) -> None:
    """out/cameras.json: every image of the scenes that did not fail, in scene and view order."""
    extra = [name for name in outputs if name != "color"]
    images = []
    for name, records in scenes:
        for view, record in enumerate(records):
            entry = {"file": f"{name}/{view:04d}.png", "scene": name, "view": view,
                     "width": width, "height": height}
            if extra:
                entry["arrays"] = f"{name}/{view:04d}.npz"
            entry.update(record)
            images.append(entry)
    # One image a line: a dataset of thousands of views stays readable and diffable.
    head = json.dumps({"convention": CONVENTION, "outputs": list(outputs)})[:-1]
    lines = ",\n".join(" " + json.dumps(entry) for entry in images)
    text = f'{head}, "images": [\n{lines}\n]}}\n' if images else f'{head}, "images": []}}\n'
    atomic_write(out / CAMERAS_FILE, lambda handle: handle.write(text.encode()), "out")

"""Datasets of many views (renderer.batch): each scene seen by the cameras of renderer.orbit or of
a camera file, written as OUT/<scene>/<view:04d>.png (the colour), OUT/<scene>/<view:04d>.npz (the
other outputs) and OUT/cameras.json (each image's K and camera matrices; renderer.datafiles),
rendered in this process, in K spawned worker processes or on Ray actors (each owning one
Renderer). Every mode writes the same bytes; workers end when the process that started them dies.
"""
from __future__ import annotations

import math
import numbers
import os
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

from . import limits
from .backends import BACKENDS
from .datafiles import (CAMERAS_FILE, MISSING, CameraEntry, check_view_files, index_conflict, merge_index,
                        npz_bytes, png_bytes, read_camera_file, read_index, view_problem)
from .errors import RendererError, RendererWarning, warn
from .files import atomic_write
from .heap import keep_freed_memory
from .inputs import show_path
from .outputs import resolve as outputs_of
from .scene import SHADINGS, Camera, Scene
from .views import camera_from_record, camera_record, check_views, orbit

__all__ = ["batch", "BatchResult"]

RAY_EXTRA = "pip install 'renderer[ray]'"
# Views one task renders: a worker renders them with render_views (meshes from its caches) and
# sends their files back together; small enough that the progress moves and K workers share
# the tail of the batch evenly.
CHUNK = 8
# How often a worker looks whether the process that started it is still there (seconds).
PARENT_POLL = 0.2


@dataclass(frozen=True)
class _Job:
    """What every worker needs to know besides its tasks (picklable)."""
    width: int
    height: int
    backend: str | None
    outputs: tuple[str, ...]
    shading: str | None
    strict: bool = False


@dataclass(frozen=True)
class _Task:
    """Some views of one scene, rendered by one worker."""
    scene_name: str
    scene: Scene
    views: tuple[int, ...]
    cameras: tuple[Camera, ...]


@dataclass
class BatchResult:
    """What a batch did: views rendered now (redone among them: views whose files were there but
    not complete, by reason), views found complete (resume), failed scenes."""
    out: Path
    rendered: int = 0
    skipped: int = 0
    failed: dict[str, str] = field(default_factory=dict)     # scene name -> its error, one line
    redone: dict[str, int] = field(default_factory=dict)     # why a view's files were not complete -> views
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed

    @property
    def views_per_second(self) -> float:
        return self.rendered / self.seconds if self.seconds > 0 else math.nan

    def summary(self) -> str:
        text = f"{self.rendered} views rendered"
        if self.redone:
            reasons = ", ".join(f"{count} {reason}" for reason, count in sorted(self.redone.items()))
            text += f" ({sum(self.redone.values())} redone: {reasons})"
        if self.skipped:
            text += f", {self.skipped} already complete"
        text += f" in {self.seconds:.1f} s ({self.views_per_second:.1f} views/s)"
        if self.failed:
            text += f"; {len(self.failed)} scene{'s' if len(self.failed) > 1 else ''} failed: {', '.join(self.failed)}"
        return text


# --------------------------------------------------------------------------- what a worker does

def _files_of(job: _Job, task: _Task, renderer) -> tuple[list[tuple[str, bytes]], tuple[str, ...]]:
    """Render the task's views: the (relative path, bytes) of every file they make, and the
    RendererWarnings they gave (each once; the batch's process issues them, whichever process
    rendered). Other warnings are shown as they came."""
    extra = [name for name in job.outputs if name != "color"]
    files = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RendererWarning)
        frames = renderer.render_views(task.scene, task.cameras, shading=job.shading, outputs=job.outputs,
                                       strict=job.strict)
        for view, frame in zip(task.views, frames, strict=True):
            stem = f"{task.scene_name}/{view:04d}"
            files.append((stem + ".png", png_bytes(frame.color)))
            if extra:
                files.append((stem + ".npz", npz_bytes({name: getattr(frame, name) for name in extra})))
    for other in caught:
        if not issubclass(other.category, RendererWarning):
            warnings.warn_explicit(other.message, other.category, other.filename, other.lineno)
    return files, tuple(dict.fromkeys(str(w.message) for w in caught if issubclass(w.category, RendererWarning)))


def _run_task(job: _Job, task: _Task, renderer) -> tuple:
    """(scene name, files, None, warnings), or (scene name, None, the error, ()) for bad input:
    the batch reports it and goes on with the other scenes."""
    try:
        files, warned = _files_of(job, task, renderer)
    except (RendererError, ValueError, OSError) as error:
        return _failed(task, error)
    return task.scene_name, files, None, warned


def _failed(task: _Task, error: BaseException) -> tuple:
    return task.scene_name, None, _one_line(error), ()


def _one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or type(error).__name__
    return text if len(text) <= 240 else text[:237] + "..."


def _open_renderer(job: _Job, device: int | None = None):
    from .pipeline import Renderer

    return Renderer(job.width, job.height, backend=job.backend, device=device)


def _exit_with(alive, every: float = PARENT_POLL) -> None:
    """End this process (os._exit) soon after alive() turns false, from a daemon thread: a batch
    killed with SIGKILL would otherwise leave its workers (each with a GL context, its standard
    error, the resource tracker's pipe) alive for good."""
    def watch() -> None:
        while alive():
            time.sleep(every)
        os._exit(1)

    threading.Thread(target=watch, name="renderer-batch-parent", daemon=True).start()


def _running(pid: int) -> bool:
    """Whether a process `pid` exists (one of another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _start_worker(parent: int) -> None:
    """A spawned worker's first step: ended with its parent (the batch's process: a change of
    os.getppid() says that it died and the orphan went to init or a subreaper); freed memory
    kept (renderer.heap), the process rendering only."""
    _exit_with(lambda: os.getppid() == parent)
    keep_freed_memory()


# One Renderer per worker process, made by its first task (a process that cannot start GL
# reports the ContextError for each task it gets, like a bad scene).
_worker_renderer = None


def _process_task(job: _Job, task: _Task):
    global _worker_renderer
    try:
        if _worker_renderer is None:
            _worker_renderer = _open_renderer(job)
    except RendererError as error:
        return _failed(task, error)
    return _run_task(job, task, _worker_renderer)


class _RayWorker:
    """A Ray actor's state: one Renderer for every task it is given, made by the first (a node
    that cannot start GL reports the ContextError for each task, like a bad scene). An actor
    given a GPU renders on it: Ray's GPU id is taken as the EGL device index (on NVIDIA machines
    EGL lists the GPUs in CUDA's order). driver: the batch's process id where the batch started
    the cluster itself (its nodes are processes of this machine): the actor ends with it, as a
    pool's workers do, whatever Ray does about a dead driver."""

    def __init__(self, job: _Job, driver: int | None = None):
        self.job = job
        self.renderer = None
        if driver is not None:
            _exit_with(lambda: _running(driver))

    def run(self, task: _Task):
        if self.renderer is None:
            import ray

            gpus = ray.get_gpu_ids()
            try:
                self.renderer = _open_renderer(self.job, device=int(gpus[0]) if gpus else None)
            except RendererError as error:
                return _failed(task, error)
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
    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=context,
                               initializer=_start_worker, initargs=(os.getpid(),))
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
    driver = os.getpid() if started and address is None else None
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
        workers = [remote.remote(job, driver) for _ in range(min(count, len(tasks)))]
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


def _positive(value, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise RendererError(f"{field}: expected a positive integer, got {value!r}")
    return int(value)


def _output_names(outputs) -> tuple[str, ...]:
    """The outputs asked for (renderer.outputs.resolve), with an empty list and a name given
    twice refused rather than read as the default."""
    if outputs is not None and not isinstance(outputs, str):
        outputs = tuple(outputs)
        if not outputs:
            raise RendererError("outputs: expected at least one output name, got none")
        twice = next((name for i, name in enumerate(outputs) if name in outputs[:i]), None)
        if twice is not None:
            raise RendererError(f"outputs: {twice!r} is named twice")
    try:
        return outputs_of(outputs)
    except ValueError as error:             # "outputs: unknown output ..."
        raise RendererError(str(error)) from None


def _batch_size(width, height, entries: list[CameraEntry] | None) -> tuple[int, int]:
    """width and height as given, else the size the camera file's entries give (all alike),
    else 256 x 256; a given size the entries contradict is refused (K is in pixels of its image)."""
    given = {"width": width, "height": height}
    for key in ("width", "height"):
        sizes = {getattr(entry, key) for entry in entries or () if getattr(entry, key) is not None}
        if given[key] is None and len(sizes) == 1:
            given[key] = sizes.pop()
        if given[key] is None:
            given[key] = 256
        wrong = next((entry for entry in entries or () if getattr(entry, key) not in (None, given[key])), None)
        if wrong is not None:
            raise RendererError(f"{wrong.field}.{key}: {getattr(wrong, key)}, but the batch renders "
                                f"{given['width'] if key == 'width' else given['height']} pixels "
                                f"(K is in pixels of its own image; give the file's size)")
    width, height = limits.check_size(given["width"], given["height"])
    limits.check_image_size(width, height)
    return width, height


def _file_cameras(entries: list[CameraEntry], name: str, scene: Scene, width: int,
                  height: int) -> list[tuple[int, Camera]]:
    """(view, camera) of the camera file's entries for this scene: those naming it, and those
    naming no scene; view numbers are the entries' own "view", else their place among them."""
    mine = [entry for entry in entries if entry.scene in (None, name)]
    if not mine:
        listed = sorted({entry.scene for entry in entries if entry.scene is not None})
        raise RendererError(f"cameras: no camera for scene {name!r} (entries name {', '.join(listed)[:100]}; "
                            f"an entry without \"scene\" is for every scene)")
    views: dict[int, CameraEntry] = {}
    cameras = []
    for place, entry in enumerate(mine):
        view = entry.view if entry.view is not None else place
        if view in views:
            raise RendererError(f"{entry.field}.view: view {view} of scene {name!r} is also "
                                f"images[{views[view].index}]'s")
        views[view] = entry
        try:
            cameras.append((view, camera_from_record(entry.record, width, height, scene.camera, entry.field)))
        except ValueError as error:          # SceneError, naming the entry and its key
            raise RendererError(str(error)) from None
    return sorted(cameras, key=lambda pair: pair[0])


@dataclass
class _Plan:
    """One scene of the batch: its cameras by view, its index entries, the views to render."""
    name: str
    scene: Scene
    cameras: list[tuple[int, Camera]]
    records: list[dict]
    todo: list[int] = field(default_factory=list)

    def tasks(self) -> list[_Task]:
        """The views to render in tasks of CHUNK views."""
        camera_of = dict(self.cameras)
        chunks = [tuple(self.todo[start:start + CHUNK]) for start in range(0, len(self.todo), CHUNK)]
        return [_Task(self.name, self.scene, chunk, tuple(camera_of[view] for view in chunk)) for chunk in chunks]


def _plan(name: str, source, views: int | None, entries: list[CameraEntry] | None, job: _Job, out: Path,
          resume: bool, result: BatchResult, progress) -> _Plan | None:
    """The scene read, its cameras made (an orbit of `views`, or the camera file's `entries`) and
    its files checked: the views to render are those missing, or with resume those whose files
    are not complete (counted in result.redone by reason). None for a scene that failed
    (reported in result); a RendererError for the folder's or the camera file's mistakes."""
    extra = [output for output in job.outputs if output != "color"]
    if (out / name).exists() and not (out / name).is_dir():
        raise RendererError(f"out: {show_path(out / name)} is there and is not a folder (scene {name!r} "
                            f"writes its views into it)")
    try:
        scene = _scene_of(source, job.width, job.height)
        chosen = list(enumerate(orbit(scene, views))) if entries is None else None
    except (RendererError, ValueError, OSError) as error:
        _report(result, name, _one_line(error), progress)
        return None
    if chosen is None:                       # the camera file's mistakes stop the batch (bad input)
        chosen = _file_cameras(entries, name, scene, job.width, job.height)
    records = [_entry(name, view, camera_record(camera, job.width, job.height), job.width, job.height, extra)
               for view, camera in chosen]
    plan = _Plan(name, scene, chosen, records)
    for view, _ in chosen:
        if resume:
            problem = view_problem(out, name, view, job.width, job.height, extra)
            if problem is None:
                result.skipped += 1
                continue
            if problem != MISSING:
                result.redone[problem] = result.redone.get(problem, 0) + 1
        else:
            check_view_files(out, name, view, extra)      # a FIFO there could not be replaced
        plan.todo.append(view)
    return plan


def _check_out(out: Path, resume: bool, overwrite: bool) -> None:
    """The folder may be written: a new or empty folder, or a non-empty one with resume or
    overwrite (else the batch would mix its files with what is there)."""
    if not os.path.lexists(out):
        return
    if not out.is_dir():
        raise RendererError(f"out: cannot make the folder {show_path(out)}: something else is there")
    if resume or overwrite:
        return
    try:
        with os.scandir(out) as found:
            empty = next(found, None) is None
    except OSError as error:
        raise RendererError(f"out: cannot read the folder {show_path(out)}: {error.strerror or error}") from None
    if not empty:
        raise RendererError(f"out: the folder {show_path(out)} is not empty: pass --resume to complete the "
                            f"dataset there, --overwrite to render its views again, or give another folder")


def batch(scenes, views: int | None = None, out: str | os.PathLike | None = None, *, cameras=None,
          width: int | None = None, height: int | None = None, outputs: Iterable[str] | str | None = None,
          workers: int | None = None, ray: bool | str | None = None, resume: bool = False,
          overwrite: bool = False, backend: str | None = None, shading: str | None = None,
          strict: bool = False, progress=True) -> BatchResult:
    """Render every scene seen by `views` cameras on renderer.orbit (view 0: the scene's own
    camera), or by the cameras of a camera file.

    scenes: .toml or mesh file paths (a mesh framed as `renderer render model.obj` frames it),
    Scenes with a source file, or a mapping {name: scene}; each writes
    out/<name>/<view:04d>.png and, when outputs other than "color" are asked for (renderer.outputs),
    out/<name>/<view:04d>.npz with those arrays; out/cameras.json lists every image with its K and
    matrices (see datafiles.CONVENTION), merged with the scenes it listed before.
    cameras: instead of views, a camera file in the format batch writes (a path or its parsed
    JSON): each entry's K and world_to_camera; an entry with "scene" is for the scene of that
    name, one without for every scene; its "view" numbers the files. width and height default to
    the size the file's entries give, else 256.
    A non-empty `out` needs resume (views whose files decode completely are kept, the others are
    rendered again) or overwrite (every view rendered again).
    workers=K renders in K spawned processes; ray=True (or an address) on Ray actors, `workers`
    of them (default: one per GPU of the cluster, else one per CPU). A scene that fails is
    reported in the result (and on `progress`) and the others go on; a RendererWarning of a
    scene (its mesh file's missing texture ...) is issued once for it, from this process, or
    with strict=True fails the scene as an error does. progress: True for standard error, a
    stream, or None for none.
    """
    started = time.monotonic()
    progress = sys.stderr if progress is True else progress or None
    if (views is None) == (cameras is None):
        raise RendererError("views: give either views (an orbit of N views) or cameras (a camera file), "
                            "not " + ("both" if views is not None else "neither"))
    if views is not None:
        views = check_views(views, "views")
    if out is None or os.fspath(out) in ("", b""):
        raise RendererError(f"out: expected a folder, got {out!r}")
    names = _output_names(outputs)
    if backend is not None and backend not in BACKENDS:
        raise RendererError(f"backend: unknown backend {backend!r} (known: {', '.join(BACKENDS)})")
    if shading is not None and shading not in SHADINGS:
        raise RendererError(f"shading: expected one of {', '.join(SHADINGS)}, got {shading!r}")
    if workers is not None:
        workers = _positive(workers, "workers")
    if ray is not None and not isinstance(ray, (bool, str)) or ray == "":
        raise RendererError(f"ray: expected True or a cluster address, got {ray!r}")
    if resume and overwrite:
        raise RendererError("resume: not with overwrite (resume keeps complete views, overwrite renders them again)")
    entries = read_camera_file(cameras) if cameras is not None else None
    width, height = _batch_size(width, height, entries)
    if ray:
        _import_ray()                       # before anything is written: is the extra installed?
        if isinstance(ray, str):
            _check_reachable(ray)
    job = _Job(width, height, backend, names, shading, bool(strict))
    out = Path(out)
    result = BatchResult(out=out)
    pairs = _named_scenes(scenes)
    _check_out(out, resume, overwrite)
    index = read_index(out, replace_invalid=overwrite) if out.is_dir() else None
    # Everything is planned (scenes read, cameras made, files checked) before anything is written.
    plans = [plan for name, source in pairs
             if (plan := _plan(name, source, views, entries, job, out, resume, result, progress)) is not None]
    if not plans:                             # nothing to render: bad input, nothing written
        name, error = next(iter(result.failed.items()))
        raise RendererError(f"scenes: no scene can be rendered; {name!r}: {error}")
    conflict = index_conflict(index, names, {plan.name for plan in plans})
    if conflict is not None:
        raise RendererError(conflict)
    try:
        out.mkdir(parents=True, exist_ok=True)
        for plan in plans:
            (out / plan.name).mkdir(exist_ok=True)
    except OSError as error:
        raise RendererError(f"out: cannot make the folder {show_path(out)}: {error.strerror or error}") from None
    tasks = [task for plan in plans for task in plan.tasks()]

    if ray:
        runs = _run_ray(job, tasks, result.failed, ray if isinstance(ray, str) else None, workers)
    elif workers is not None and workers > 1:
        runs = _run_processes(job, tasks, result.failed, workers)
    else:
        runs = _run_here(job, tasks, result.failed)
    meter = _Progress(sum(len(task.views) for task in tasks), progress)
    written: set[str] = set()                 # scenes some file of which this batch wrote
    shown: set[tuple[str, str]] = set()       # (scene, warning) issued
    try:
        for name, files, error, warned in runs:
            for message in warned:
                if (name, message) not in shown:    # once a scene, not once a task
                    shown.add((name, message))
                    warn(f"scene {name!r}: {message}", stacklevel=2)
            if error is not None:
                if name not in result.failed:
                    _report(result, name, error, progress)
                continue
            if name in result.failed:           # rendered before another part of it failed
                continue
            written.add(name)
            for relative, data in files:
                atomic_write(out / relative, lambda handle, data=data: handle.write(data), "out")
            count = sum(1 for relative, _ in files if relative.endswith(".png"))
            result.rendered += count
            meter.update(count)
    finally:
        meter.close()

    # A failed scene keeps the entries an earlier batch listed for it, unless this one wrote
    # some of its files (then they no longer are what those entries describe).
    merge_index(out, {plan.name: plan.records for plan in plans if plan.name not in result.failed},
                {name for name in result.failed if name in written}, names, replace_invalid=overwrite)
    result.seconds = time.monotonic() - started
    return result


def _entry(name: str, view: int, record: dict, width: int, height: int, extra: list[str]) -> dict:
    """The view's entry in cameras.json: its files, scene, view, size and camera_record."""
    entry = {"file": f"{name}/{view:04d}.png", "scene": name, "view": view, "width": width, "height": height}
    if extra:
        entry["arrays"] = f"{name}/{view:04d}.npz"
    entry.update(record)
    return entry


def _report(result: BatchResult, name: str, error: str, progress) -> None:
    result.failed[name] = error
    if progress is not None:
        print(f"batch: scene {name!r} failed: {error}", file=progress, flush=True)

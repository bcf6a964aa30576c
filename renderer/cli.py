"""The `renderer` command: render (a still or a turntable), batch, info, compare, check.

main(argv) returns the exit code: 0 success, 1 failed comparison (compare/check) or an
internal error (a traceback), 2 bad input with one line of at most 300 characters, 130/143
after SIGINT/SIGTERM. Only the project's own errors (and OSError) are caught; outputs are
claimed before rendering and written atomically, never half.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
import threading

from .backends import BACKENDS, GL_CONTEXTS
from .errors import RendererError
from .tolerances import DEFAULT_MAX_ABS
from .formats import ANIMATION_FORMATS, IMAGE_FORMATS, MESH_EXTENSIONS, listed
from .gl import SAMPLE_COUNTS
from .scene import SHADINGS

MESSAGE_LIMIT = 300              # longest error line the command prints


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _help_formatter(prog: str) -> argparse.HelpFormatter:
    """argparse's formatter, as wide as the terminal the way shutil.get_terminal_size finds it
    ($COLUMNS, else standard output's terminal, else 80) without importing shutil: argparse
    makes a formatter for every add_argument, and shutil (with bz2 and lzma) costs every cold
    start milliseconds."""
    try:
        columns = int(os.environ.get("COLUMNS", "0"))
    except ValueError:
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns
        except (AttributeError, ValueError, OSError):
            columns = 0
    return argparse.HelpFormatter(prog, width=(columns or 80) - 2)


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line like every other bad input (not the usage), and
    help as wide as the terminal (_help_formatter)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, formatter_class=_help_formatter, **kwargs)

    def error(self, message: str):
        prefix = f"{self.prog}: error: "
        hint = f" (see {self.prog} --help)"
        self.exit(2, prefix + one_line(message, MESSAGE_LIMIT - len(prefix) - len(hint)) + hint + "\n")


def _parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The command's parser. Given argv, only the named subcommand declares its arguments (all do
    where argv names none): argparse formats and translates every argument's help as it is added,
    a cold start's milliseconds for the four subcommands not run."""
    from . import __version__

    parser = _Parser(prog="renderer", description="Headless GLSL renderer on ModernGL.")
    parser.add_argument("--version", action="version", version=f"renderer {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    named = next((word for word in argv if not word.startswith("-")), None) if argv is not None else None
    for name, (help_text, arguments) in _COMMANDS.items():
        command = commands.add_parser(name, help=help_text)
        if named not in _COMMANDS or named == name:
            arguments(command)
    return parser


def _render_arguments(render) -> None:
    render.add_argument("scene", nargs="?", help=f"scene .toml, a shipped scene's name (teapot, teapots), or a mesh "
                                                 f"file ({listed(MESH_EXTENSIONS)}) framed and lit by default "
                                                 f"(default: teapot, the Utah teapot)")
    render.add_argument("-o", "--output", required=True,
                        help=f"image to write; the extension picks the format ({listed(IMAGE_FORMATS)}); "
                             f"- writes PNG to standard output")
    _size_options(render)
    render.add_argument("--samples", type=int, choices=SAMPLE_COUNTS, default=1,
                        help="MSAA samples (default: %(default)s)")
    render.add_argument("--backend", choices=BACKENDS, default=None,
                        help="egl or osmesa (the GPU), or reference (NumPy); default: $RENDERER_GL_BACKEND or auto: EGL, then OSMesa")
    render.add_argument("--shading", choices=SHADINGS, help="override every object's shading")
    render.add_argument("--srgb", action="store_true",
                        help="sRGB-encode the colour output (the scene's output_encoding = \"srgb\")")
    render.add_argument("--environment-samples", type=int, metavar="N", default=None,
                        help="light PBR materials' specular term by N GGX samples of the scene's environment a "
                             "fragment, 0 to 1024 (the scene's environment_samples; 0: the split sum)")
    render.add_argument("--depth", metavar="D.npy", help="also write window depth (H, W) float32")
    render.add_argument("--linear-depth", metavar="L.npy",
                        help="also write the distance along the view axis (eye-space -z), (H, W) float32, inf on background")
    render.add_argument("--normal", metavar="N.png|N.npy",
                        help="also write world-space normals: .png as n * 0.5 + 0.5 (8 bits), .npy (H, W, 3) float32")
    render.add_argument("--object-id", metavar="ID.png|ID.npy",
                        help="also write object IDs (k + 1 for objects[k], 0 background): .png 16-bit, .npy int32")
    render.add_argument("--require-gpu", action="store_true", help="fail instead of rendering in software")
    _strict_option(render)
    render.add_argument("--turntable", type=_positive_int, metavar="N",
                        help=f"render N frames orbiting the target about the up axis into an animation (-o "
                             f"{', '.join(f'{e} ({kind})' for e, kind in ANIMATION_FORMATS.items())}; MP4 with "
                             f"renderer[video]); frame 0 is the still")
    render.add_argument("--fps", type=float, default=None, help="turntable frames per second (default 25: GIF counts in hundredths of a second)")
    _camera_arguments(render)


def _info_arguments(info) -> None:
    info.add_argument("--backend", choices=("auto",) + GL_CONTEXTS, default=None)
    info.add_argument("--json", action="store_true", help="machine-readable output")
    info.add_argument("--require-gpu", action="store_true", help="exit 2 if the renderer is a software one")


def _compare_arguments(compare) -> None:
    compare.add_argument("actual")
    compare.add_argument("expected")
    # The default lives in renderer.compare, imported only by the compare command (a render's cold
    # start does without it).
    compare.add_argument("--max-abs", type=int, default=None,
                         help=f"max per-channel error on covered pixels, 0-255 (default: {DEFAULT_MAX_ABS})")
    compare.add_argument("--flip", type=float, default=None,
                         help="max FLIP mean error (needs flip-evaluator: pip install 'renderer[flip]')")
    compare.add_argument("--diff", metavar="OUT.png", help="write a diff heat map")
    compare.add_argument("--min-ssim", type=float, default=None,
                         help="min SSIM of R, G, B (scikit-image's definition), -1 to 1 (default: not checked)")
    compare.add_argument("--html", metavar="OUT.html",
                         help="write the report page, its images beside it (OUT-expected.png, OUT-actual.png, OUT-diff.png)")
    compare.add_argument("--json", action="store_true",
                         help="print the metrics as one JSON object (max_abs, coverage, psnr, ssim, flip) instead of the table")


def _check_arguments(check) -> None:
    check.add_argument("scene", nargs="?", help="scene .toml, a shipped scene's name or a mesh file (default: teapot)")
    _size_options(check, width=320, height=240)
    _camera_arguments(check)
    check.add_argument("--backend", choices=("auto",) + GL_CONTEXTS, default=None, help="the GPU side's backend")
    check.add_argument("--shading", choices=SHADINGS)
    check.add_argument("--diff", metavar="OUT.png", help="write a diff heat map")
    _strict_option(check)


def _batch_arguments(batch) -> None:
    batch.add_argument("scenes", nargs="+", metavar="SCENE",
                       help="scene .toml or mesh files, or shipped scenes' names (each writes DIR/<its stem>/)")
    source = batch.add_mutually_exclusive_group(required=True)
    source.add_argument("--views", type=_positive_int, metavar="N",
                        help="views per scene on an orbit about the up axis (view 0: the scene's camera)")
    source.add_argument("--cameras", metavar="FILE",
                        help="render the cameras of a cameras.json (the format batch writes: K, world_to_camera): "
                             "an entry with \"scene\" for the scene of that name, one without for every scene")
    batch.add_argument("--out", required=True, metavar="DIR",
                       help="writes DIR/<scene>/<view>.png, .npz for the other outputs, DIR/cameras.json")
    batch.add_argument("--width", type=_positive_int, default=None,
                       help="pixels (default: the --cameras file's, else 256)")
    batch.add_argument("--height", type=_positive_int, default=None,
                       help="pixels (default: the --cameras file's, else 256)")
    batch.add_argument("--outputs", default="color", metavar="NAMES",
                       help="comma-separated outputs (renderer.outputs), e.g. color,depth (default: color)")
    parallel = batch.add_mutually_exclusive_group()
    parallel.add_argument("--workers", type=_positive_int, metavar="K",
                          help="render in K local processes (spawned), each with its own Renderer")
    parallel.add_argument("--ray", nargs="?", const=True, default=None, metavar="ADDRESS",
                          help="render on Ray actors (renderer[ray]): a local cluster, or the one at ADDRESS")
    existing = batch.add_mutually_exclusive_group()
    existing.add_argument("--resume", action="store_true",
                          help="in a non-empty DIR: keep views whose files decode completely, render the rest")
    existing.add_argument("--overwrite", action="store_true", help="in a non-empty DIR: render every view again")
    batch.add_argument("--backend", choices=BACKENDS, default=None, help="as for render")
    batch.add_argument("--shading", choices=SHADINGS, help="override every object's shading")
    batch.add_argument("--strict", action="store_true",
                       help="a warning (a mesh file's missing material library or texture, a scene nothing lights) "
                            "fails its scene as an error does (exit 1)")


# Each subcommand: its help line and the function declaring its arguments.
_COMMANDS = {"render": ("render a scene file to an image", _render_arguments),
             "info": ("print the GL backend and renderer", _info_arguments),
             "compare": ("compare two PNGs (exit 0 pass, 1 fail)", _compare_arguments),
             "check": ("render on the GPU and with the NumPy reference, compare", _check_arguments),
             "batch": ("render many views of scenes into a dataset folder", _batch_arguments)}


def _strict_option(parser) -> None:
    parser.add_argument("--strict", action="store_true",
                        help="treat warnings (a mesh file's missing material library or texture, a scene "
                             "nothing lights) as errors: exit 2, nothing written (for CI)")


def _size_options(parser, width: int = 640, height: int = 480) -> None:
    parser.add_argument("--width", type=_positive_int, default=width, help="pixels (default: %(default)s)")
    parser.add_argument("--height", type=_positive_int, default=height, help="pixels (default: %(default)s)")




def _outputs(stack: contextlib.ExitStack, *named: tuple[str, str | None]) -> list:
    """Claim every output (OutputFile) before any work: each checked, none the same file."""
    from .errors import OutputError
    from .files import STDOUT, claim

    claimed, seen = [], {}
    for field, path in named:
        if path is None:
            claimed.append(None)
            continue
        output = claim(stack, path, field)
        key = STDOUT if output.stdout else os.path.normcase(str(output.path))
        if key in seen:
            raise OutputError(f"{field}: the same file as {seen[key]}: {path[:100]}")
        seen[key] = field
        claimed.append(output)
    return claimed


def _open_renderer(args, **options):
    """A Renderer of --width x --height; its size errors ("width: ...") name the options."""
    from .pipeline import Renderer

    try:
        return Renderer(args.width, args.height, backend=args.backend, **options)
    except RendererError as error:
        raise _as_options(error) from None


def _as_options(error: RendererError) -> RendererError:
    """The error with its leading field (width, height, samples) named as the command's option."""
    field, sep, rest = str(error).partition(": ")
    if sep and set(field.split()) <= {"width", "height", "samples", "x"}:
        return RendererError(re.sub(r"\b(width|height|samples)\b", r"--\1", field) + sep + rest)
    return error


# The render command's outputs besides -o: (option, args attribute, output name of renderer.outputs).
_OUTPUT_OPTIONS = (("--depth", "depth", "depth"), ("--linear-depth", "linear_depth", "linear_depth"),
                   ("--normal", "normal", "normal"), ("--object-id", "object_id", "object_id"))


def _cmd_render(args) -> int:
    from .files import encode_image, image_format, output_encoder

    if args.turntable is not None:
        return _render_turntable(args)
    if args.fps is not None:
        raise RendererError(f"--fps: only with --turntable, got {args.fps!r}")
    image_type = image_format(args.output, "--output")
    given = [(option, getattr(args, attribute), name) for option, attribute, name in _OUTPUT_OPTIONS
             if getattr(args, attribute) is not None]
    encoders = {name: output_encoder(name, path, option) for option, path, name in given}   # by extension
    with contextlib.ExitStack() as stack:
        output, *claimed = _outputs(stack, ("--output", args.output), *[(option, path) for option, path, _ in given])
        scene = _render_scene(args)                    # the scene file, before a context exists
        # The size is checked against the GPU's maxima first, then mesh and patch files are read.
        with _open_renderer(args, samples=args.samples, require_gpu=args.require_gpu) as renderer:
            scene = _camera_options(args, renderer, scene)
            frame = renderer.render(scene, shading=args.shading, outputs=("color", *encoders), strict=args.strict)
        for (_, _, name), claim in zip(given, claimed):
            array = getattr(frame, name)
            claim.commit(lambda handle, encode=encoders[name], array=array: encode(array, handle))
        output.commit(lambda handle: encode_image(frame.color, handle, image_type))
    # With the image on standard output, the note goes to standard error.
    print(f"wrote {args.output} ({args.width}x{args.height}, {frame.gl_renderer})",
          file=sys.stderr if output.stdout else sys.stdout)
    return 0


def _render_turntable(args) -> int:
    """--turntable N: renderer.orbit's N views (view 0 the scene's own camera) as one animation."""
    from . import limits
    from .animation import check_animation_path, check_fps, write_animation
    from .views import check_views, orbit

    for option, attribute, name in _OUTPUT_OPTIONS:
        if getattr(args, attribute) is not None:
            raise RendererError(f"{option}: not with --turntable (renderer batch --outputs {name} writes it "
                                f"for many views)")
    suffix = check_animation_path(args.output)
    fps = check_fps(args.fps if args.fps is not None else 25.0)
    check_views(args.turntable, "--turntable")
    limits.check_animation(args.turntable, args.width, args.height)
    with contextlib.ExitStack() as stack:
        output, = _outputs(stack, ("--output", args.output))
        scene = _render_scene(args)                      # the scene file, before a context exists
        with _open_renderer(args, samples=args.samples, require_gpu=args.require_gpu) as renderer:
            scene = _camera_options(args, renderer, scene, complete=True)
            cameras = orbit(scene, args.turntable)
            frames = [frame.color for frame in renderer.render_views(scene, cameras, shading=args.shading,
                                                                     strict=args.strict)]
            name = renderer.backend.renderer_name
        output.commit(lambda handle: write_animation(frames, handle, suffix, fps))
    print(f"wrote {args.output} ({args.turntable} frames, {args.width}x{args.height}, {fps:g} fps, {name})")
    return 0


def _cmd_batch(args) -> int:
    from .dataset import batch

    outputs = tuple(name.strip() for name in args.outputs.split(","))
    if "" in outputs:
        raise RendererError(f"--outputs: expected comma-separated output names (renderer.outputs), "
                            f"got {args.outputs[:100]!r}")
    try:
        result = batch(args.scenes, args.views, args.out, cameras=args.cameras, width=args.width,
                       height=args.height, outputs=outputs, workers=args.workers, ray=args.ray, resume=args.resume,
                       overwrite=args.overwrite, backend=args.backend, shading=args.shading, strict=args.strict)
    except RendererError as error:
        options = r"\b(views|cameras|outputs|workers|out|ray|width|height|resume|overwrite)\b"
        field, sep, rest = str(error).partition(": ")
        if sep and re.fullmatch(rf"({options}|x| )+", field):
            raise type(error)(re.sub(options, r"--\1", field) + sep + rest) from None
        raise
    if not result.ok:
        print(f"renderer batch: {len(result.failed)} of {len(args.scenes)} scenes failed; {result.summary()}",
              file=sys.stderr)
        return 1
    count = len(args.scenes)
    print(f"wrote {args.out}: {count} scene{'s' if count > 1 else ''}, {result.summary()}")
    return 0


_CAMERA_OPTIONS = ("eye", "target", "fovy")


def _camera_arguments(parser) -> None:
    """--eye, --target, --fovy: the camera of any scene, a scene file or a mesh file (_render_scene);
    --shadows and --ground (docs/shadows.md)."""
    parser.add_argument("--shadows", action="store_true",
                        help="shadows from every light of the scene (the default lights of a mesh file too)")
    parser.add_argument("--ground", action="store_true",
                        help="a mesh file only: a white ground plane under the framed model, receiving its shadow")
    parser.add_argument("--eye", type=float, nargs=3, metavar=("X", "Y", "Z"), help="camera position (overrides the scene's)")
    parser.add_argument("--target", type=float, nargs=3, metavar=("X", "Y", "Z"), help="point the camera looks at")
    parser.add_argument("--fovy", type=float, metavar="DEGREES", help="vertical field of view (perspective cameras)")


def _render_scene(args):
    """The scene to render (framing.scene_of): a shipped scene's name, a .toml file or a mesh
    file (framed and lit by default when rendered); the teapot without one. --srgb encodes it;
    --environment-samples sets its environment_samples (the scene's checks name the field)."""
    import dataclasses

    from .framing import scene_of

    scene = scene_of(args.scene or "teapot")
    if getattr(args, "srgb", False):
        scene = dataclasses.replace(scene, output_encoding="srgb")
    if getattr(args, "environment_samples", None) is not None:
        scene = dataclasses.replace(scene, environment_samples=args.environment_samples)
    return scene


def _camera_options(args, renderer, scene, complete: bool = False):
    """The scene with --eye, --target and --fovy applied to the camera it is rendered with
    (Renderer.framed: a framed scene's new eye looks at its objects); complete: also where none
    is given (a turntable orbits the camera). Errors about the camera name the option."""
    from .errors import SceneError
    from .formats import is_mesh_file

    given = {name: getattr(args, name) for name in _CAMERA_OPTIONS if getattr(args, name) is not None}
    if args.ground and (scene.camera is not None or not is_mesh_file(args.scene or "")):
        raise SceneError(f"--ground: only for a mesh file (framed by default), got {args.scene or 'teapot'!r}")
    if args.shadows:
        from .framing import with_shadows

        scene = with_shadows(scene)
    if not given and not complete and not args.ground:
        return scene
    try:
        framed = renderer.framed(scene, shading=args.shading, **given)
    except SceneError as error:
        message = str(error)
        for name in _CAMERA_OPTIONS:
            if message.startswith(f"camera.{name}: ") and name in given:
                raise SceneError(f"--{name}: " + message.split(": ", 1)[1]) from None
        raise
    if args.ground:
        from .framing import with_ground
        from .prepare import scene_plan, world_corners

        corners = world_corners(scene, scene_plan(scene, args.shading, renderer.mesh_cache), renderer.mesh_cache)
        framed = with_ground(framed, corners)
    return framed


def _cmd_info(args) -> int:
    from .context import create_context

    with create_context(args.backend, require_gpu=args.require_gpu) as gl:
        info = gl.info.as_dict()
    if args.json:
        import json                             # this subcommand only (cold start)

        print(json.dumps(info, indent=2))
    else:
        for key, value in info.items():
            print(f"{key:>12}: {value}")
    return 0


def _cmd_compare(args) -> int:
    from .report import run_compare_command

    return run_compare_command(args.actual, args.expected, args.max_abs, args.flip, args.diff,
                               min_ssim=args.min_ssim, html_path=args.html, json_output=args.json)


def _cmd_check(args) -> int:
    from . import limits
    from .backends import open_backend
    from .compare import compare_with_reference, diff_image
    from .files import encode_image, image_format

    try:
        limits.check_reference_size(args.width, args.height)    # before rendering on the GPU
    except RendererError as error:
        raise _as_options(error) from None
    diff_type = image_format(args.diff, "--diff") if args.diff else None
    with contextlib.ExitStack() as stack:
        (diff_output,) = _outputs(stack, ("--diff", args.diff))
        scene = _render_scene(args)                    # the scene or mesh file, before a context exists
        with _open_renderer(args) as renderer:
            prepared = renderer.prepare(_camera_options(args, renderer, scene), shading=args.shading,
                                        strict=args.strict)
            gpu = renderer.render_prepared(prepared)
        with open_backend("reference", args.width, args.height) as numpy_reference:
            expected = numpy_reference.render_prepared(prepared)
        report = compare_with_reference(gpu, expected, prepared)      # the tolerances of its draws' features
        if diff_output is not None:
            image = diff_image(gpu.color, expected.color, report)
            diff_output.commit(lambda handle: encode_image(image, handle, diff_type))
    out = sys.stderr if diff_output is not None and diff_output.stdout else sys.stdout
    print(f"GPU: {gpu.gl_renderer}   reference: {expected.gl_renderer}", file=out)
    print(report, file=out)
    return 0 if report.passed else 1


def one_line(text: str, limit: int = MESSAGE_LIMIT) -> str:
    """Whitespace (newlines included) collapsed to single spaces, cut to `limit` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _as_given(args, message: str) -> str:
    """A bare mesh file is the scene's one object: its errors name the SCENE argument, as given."""
    from .formats import is_mesh_file

    if is_mesh_file(getattr(args, "scene", None)):
        framing = "camera: the scene sets none, and its objects"  # the framing of the file's mesh
        if message.startswith(framing):
            rest = message[len(framing):]
            return "scene: the mesh" + (rest.replace("' box", "'s box", 1) if rest.startswith("'") else
                                        rest.replace(" are ", " is ", 1))
        for field in ("objects[0].mesh: ", "objects[0]: ", "camera: "):
            if message.startswith(field):
                return "scene: " + message[len(field):]
    return message


def _describe(error: BaseException) -> str:
    if isinstance(error, OSError) and not isinstance(error, RendererError) and error.strerror:
        # "[Errno 13] ..." says nothing to a user; the wrapped messages already name the option
        return f"{error.strerror}: {error.filename}" if error.filename else error.strerror
    return str(error) or type(error).__name__


@contextlib.contextmanager
def _terminate_cleanly():
    """SIGTERM and SIGINT raise SystemExit(143) / KeyboardInterrupt while a command runs, but
    never while an output is being claimed (files.on_signal), so claimed outputs are removed
    on the way out. Main thread only: signal handlers cannot be set from another thread."""
    from .files import on_signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, on_signal) for signum in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextlib.contextmanager
def _warnings_as_lines(prefix: str):
    """Warnings as one line each on standard error: RendererWarnings at once, every time (the
    command's process is its own), others (Pillow's, NumPy's ...) once each after the command
    succeeds; when it fails, its error line is the message and they are dropped."""
    import warnings

    from .errors import RendererWarning

    others: list[str] = []

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, RendererWarning):
            print(prefix + one_line(str(message), MESSAGE_LIMIT - len(prefix)), file=sys.stderr)
        else:
            text = one_line(f"{category.__name__}: {message}", MESSAGE_LIMIT - len(prefix))
            if text not in others:
                others.append(text)

    with warnings.catch_warnings():
        warnings.simplefilter("always", RendererWarning)
        warnings.showwarning = show
        yield
    for text in others:                  # reached only when the command did not raise
        print(prefix + text, file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = _parser(argv).parse_args(argv)
    handler = {"render": _cmd_render, "info": _cmd_info, "compare": _cmd_compare, "check": _cmd_check,
               "batch": _cmd_batch}[args.command]
    prefix = f"renderer {args.command}: error: "
    try:
        with _terminate_cleanly(), _warnings_as_lines(f"renderer {args.command}: warning: "):
            return handler(args)
    except (RendererError, OSError) as error:
        print(prefix + one_line(_as_given(args, _describe(error)), MESSAGE_LIMIT - len(prefix)), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"renderer {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""The `renderer` command: render (a still or a turntable), batch, info, compare, check.

main(argv) returns the exit code: 0 success, 1 failed comparison (compare/check) or an
internal error (a traceback), 2 bad input with a one-line message. Only the project's own
errors are caught; outputs are written atomically, never half.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from .errors import RendererError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="renderer", description="Headless GLSL renderer on ModernGL.")
    commands = parser.add_subparsers(dest="command", required=True)

    render = commands.add_parser("render", help="render a scene file to a PNG")
    render.add_argument("scene", nargs="?", help="scene .toml (default: the Utah teapot shipped in scenes/)")
    render.add_argument("-o", "--output", required=True, help="PNG to write")
    _size_options(render)
    render.add_argument("--samples", type=int, choices=(1, 2, 4), default=1, help="MSAA samples")
    render.add_argument("--backend", choices=("auto", "egl", "osmesa"), default=None,
                        help="GL backend (default: $RENDERER_GL_BACKEND or auto: EGL, then OSMesa)")
    render.add_argument("--shading", choices=("flat", "gouraud", "phong"), help="override every object's shading")
    render.add_argument("--depth", metavar="OUT.npy", help="also write window depth (H, W) float32")
    render.add_argument("--require-gpu", action="store_true", help="fail instead of rendering in software")
    render.add_argument("--turntable", type=_positive_int, metavar="N",
                        help="render N frames orbiting the target about the up axis into an animation "
                             "(-o .gif, .webp, .png as APNG, or .mp4 with renderer[video]); frame 0 is the still")
    render.add_argument("--fps", type=float, default=None, help="turntable frames per second (default 25: GIF counts in hundredths of a second)")

    info = commands.add_parser("info", help="print the GL backend and renderer")
    info.add_argument("--backend", choices=("auto", "egl", "osmesa"), default=None)
    info.add_argument("--json", action="store_true", help="machine-readable output")
    info.add_argument("--require-gpu", action="store_true", help="exit 2 if the renderer is a software one")

    compare = commands.add_parser("compare", help="compare two PNGs (exit 0 pass, 1 fail)")
    compare.add_argument("actual")
    compare.add_argument("expected")
    compare.add_argument("--max-abs", type=int, default=2, help="max per-channel error on covered pixels (0-255)")
    compare.add_argument("--flip", type=float, default=None, help="max FLIP mean error")
    compare.add_argument("--diff", metavar="OUT.png", help="write a diff heat map")

    check = commands.add_parser("check", help="render on the GPU and with the NumPy reference, compare")
    check.add_argument("scene", nargs="?", help="scene .toml (default: the teapot)")
    _size_options(check, width=320, height=240)
    check.add_argument("--backend", choices=("auto", "egl", "osmesa"), default=None)
    check.add_argument("--shading", choices=("flat", "gouraud", "phong"))
    check.add_argument("--diff", metavar="OUT.png", help="write a diff heat map")

    return parser


def _size_options(parser, width: int = 640, height: int = 480) -> None:
    parser.add_argument("--width", type=_positive_int, default=width)
    parser.add_argument("--height", type=_positive_int, default=height)


def _scene_path(arg: str | None) -> Path:
    from .resources import default_scene_path

    return Path(arg) if arg else default_scene_path()


def _write_npy(array, path: str) -> None:
    import numpy as np

    from .frame import atomic_write

    atomic_write(path, lambda handle: np.save(handle, array))


def _check_output_dir(path: str, field: str) -> None:
    parent = Path(path).parent
    if not parent.is_dir():
        raise RendererError(f"{field}: directory does not exist: {parent}")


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


def _cmd_render(args) -> int:
    from .scene import as_scene

    if args.turntable is not None:
        return _render_turntable(args)
    if args.fps is not None:
        raise RendererError(f"--fps: only with --turntable, got {args.fps!r}")
    _check_output_dir(args.output, "--output")
    if args.depth:
        _check_output_dir(args.depth, "--depth")
    scene = as_scene(_scene_path(args.scene))        # validate before creating a context
    with _open_renderer(args, samples=args.samples, require_gpu=args.require_gpu) as renderer:
        frame = renderer.render(scene, shading=args.shading, outputs=("color", "depth") if args.depth else None)
    if args.depth:
        _write_npy(frame.depth, args.depth)
    frame.save(args.output)
    print(f"wrote {args.output} ({args.width}x{args.height}, {frame.gl_renderer})")
    return 0


def _render_turntable(args) -> int:
    """--turntable N: renderer.orbit's N views (view 0 the scene's own camera) as one animation."""
    from . import limits
    from .animation import check_animation_path, check_fps, write_animation
    from .scene import as_scene
    from .views import check_views, orbit

    if args.depth:
        raise RendererError("--depth: not with --turntable (renderer batch --outputs depth writes it for many views)")
    check_animation_path(args.output)
    fps = check_fps(args.fps if args.fps is not None else 25.0)
    _check_output_dir(args.output, "--output")
    check_views(args.turntable, "--turntable")
    limits.check_animation(args.turntable, args.width, args.height)
    scene = as_scene(_scene_path(args.scene))        # validate before creating a context
    cameras = orbit(scene, args.turntable)
    with _open_renderer(args, samples=args.samples, require_gpu=args.require_gpu) as renderer:
        frames = [frame.color for frame in renderer.render_views(scene, cameras, shading=args.shading)]
        name = renderer.backend.renderer_name
    write_animation(frames, args.output, fps)
    print(f"wrote {args.output} ({args.turntable} frames, {args.width}x{args.height}, {fps:g} fps, {name})")
    return 0


def _cmd_info(args) -> int:
    from .context import create_context

    with create_context(args.backend, require_gpu=args.require_gpu) as gl:
        info = gl.info.as_dict()
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for key, value in info.items():
            print(f"{key:>12}: {value}")
    return 0


def _cmd_compare(args) -> int:
    from .compare import run_compare_command

    return run_compare_command(args.actual, args.expected, args.max_abs, args.flip, args.diff)


def _cmd_check(args) -> int:
    from . import limits
    from .backends import open_backend
    from .compare import compare, diff_image
    from .scene import as_scene

    try:
        limits.check_reference_size(args.width, args.height)    # before rendering on the GPU
    except RendererError as error:
        raise _as_options(error) from None
    scene = as_scene(_scene_path(args.scene))
    with _open_renderer(args) as renderer:
        prepared = renderer.prepare(scene, shading=args.shading)
        gpu = renderer.render_prepared(prepared)
    with open_backend("reference", args.width, args.height) as numpy_reference:
        expected = numpy_reference.render_prepared(prepared)
    report = compare(gpu, expected, exclude=expected.edge_mask, background=None)
    print(f"GPU: {gpu.gl_renderer}   reference: {expected.gl_renderer}")
    print(report)
    if args.diff:
        from .frame import save_png

        save_png(diff_image(gpu.color, expected.color, report), args.diff)
    return 0 if report.passed else 1


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handler = {"render": _cmd_render, "info": _cmd_info, "compare": _cmd_compare, "check": _cmd_check}[args.command]
    try:
        return handler(args)
    except (RendererError, OSError) as error:
        print(f"renderer {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

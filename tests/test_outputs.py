"""The outputs beyond colour: normal, object_id, linear_depth from one draw on the GPU (both GL
backends, with and without MSAA) against the NumPy reference and against closed-form values;
their files (PNG and .npy), the command's output options, and Frame's PNG for Jupyter."""
from __future__ import annotations

import dataclasses

import io
import math

import numpy as np
import pytest
from PIL import Image

from renderer import outputs, reference, transforms
from renderer.cli import main
from renderer.errors import OutputError
from renderer.frame import Frame, linear_depth_from
from renderer.files import load_png, normal_image, save_output
from renderer.prepare import prepare_frame
from renderer.scene import Scene
from renderer.transforms import clip_to_window

ALL = ("color", "depth", "linear_depth", "normal", "object_id")
NORMAL_ATOL = 1e-3            # the target per component, off the reference's edge mask


def mixed_scene(reverse_z: bool = False) -> Scene:
    """Every case the outputs distinguish: a culled object (index 0), Phong with a non-uniform
    scale, a mirrored flat cube, Gouraud, a two-sided plane seen from behind, a one-sided one
    seen from behind, and a transparent sphere in front of the others."""
    return Scene.from_dict({
        "background": [0.1, 0.1, 0.12, 1.0],
        "camera": {"eye": [0.6, 1.8, 7.0], "target": [0.0, 0.0, 0.0], "up": [0, 1, 0], "fovy": 45.0,
                   "near": 1.0, "far": 30.0, "reverse_z": reverse_z},
        "lights": [{"type": "point", "position": [4, 6, 6], "diffuse": [1, 1, 1], "specular": [0.5, 0.5, 0.5]}],
        "materials": {"red": {"diffuse": [0.9, 0.2, 0.1], "specular": [0.4, 0.4, 0.4]},
                      "glass": {"diffuse": [0.2, 0.4, 0.9], "alpha": 0.5}},
        "objects": [
            {"mesh": "cube", "material": "red", "translate": [60, 0, 0]},                       # culled
            {"mesh": "sphere", "material": "red", "shading": "phong", "translate": [-1.3, 0.5, 0],
             "scale": [1.0, 0.6, 0.8]},
            {"mesh": "cube", "material": "red", "shading": "flat", "translate": [1.4, 0.3, 0],
             "rotate": [35, 1, 1, 0], "scale": [-0.6, 0.6, 0.6]},                                 # mirrored
            {"mesh": "plane", "material": "red", "shading": "gouraud", "two_sided": True,
             "translate": [0, -1.4, 0], "rotate": [-110, 1, 0, 0], "scale": [2.5, 1, 1]},
            {"mesh": "sphere", "material": "glass", "shading": "phong", "translate": [0.3, 0.0, 2.0],
             "scale": [0.5, 0.5, 0.5]},
            {"mesh": "plane", "material": "red", "translate": [0, 1.8, -3], "rotate": [-80, 1, 0, 0],
             "scale": [3, 1, 1]},
        ],
    })


def plane_scene(eye, up=(0, 0, -1), **plane) -> Scene:
    """The plane mesh (normal +y) at the origin, looked at from `eye`."""
    return Scene.from_dict({
        "camera": {"eye": list(eye), "target": [0, 0, 0], "up": list(up), "fovy": 50.0, "near": 0.5, "far": 20.0},
        "lights": [{"type": "directional", "direction": [0, -1, 0], "diffuse": [1, 1, 1]}],
        "materials": {"m": {"diffuse": [0.8, 0.8, 0.8]}},
        "objects": [{"mesh": "plane", "material": "m", **plane}],
    })


def assert_outputs_match(gpu: Frame, ref: Frame) -> None:
    """The issue's targets: object_id identical and normals within 1e-3 off the reference's edge
    mask; linear depth and depth agreeing there too."""
    off = ~ref.edge_mask
    assert off.sum() > 0.5 * off.size
    wrong = np.argwhere((gpu.object_id != ref.object_id) & off)
    assert wrong.size == 0, f"object_id differs at {wrong[:10].tolist()} of {len(wrong)} on {gpu.gl_renderer}"
    error = np.abs(gpu.normal.astype(np.float64) - ref.normal)[off]
    assert error.max() <= NORMAL_ATOL, f"normal off by {error.max():.3g} on {gpu.gl_renderer}"
    near = np.isfinite(ref.linear_depth) & off
    np.testing.assert_array_equal(np.isfinite(gpu.linear_depth)[off], np.isfinite(ref.linear_depth)[off])
    np.testing.assert_allclose(gpu.linear_depth[near], ref.linear_depth[near], rtol=1e-5)


@pytest.mark.parametrize("reverse_z", [False, True], ids=["standard", "reverse_z"])
def test_outputs_match_the_reference(renderer_for, reverse_z):
    prepared = prepare_frame(mixed_scene(reverse_z), 160, 120)
    gpu = renderer_for(160, 120).render_prepared(prepared, ALL)
    ref = reference.render_prepared(prepared, ALL)
    assert_outputs_match(gpu, ref)
    np.testing.assert_array_equal(gpu.linear_depth, linear_depth_from(gpu.depth, prepared.projection,
                                                                      reverse_z))
    # Not a trivial image: every drawn object is seen, the culled one (index 0) keeps the numbering.
    assert set(np.unique(ref.object_id)) == {0, 2, 3, 4, 5, 6}
    assert ref.object_id.dtype == np.int32 and gpu.object_id.dtype == np.int32
    assert gpu.normal.shape == (120, 160, 3) and gpu.normal.dtype == np.float32
    covered = ref.object_id > 0
    np.testing.assert_allclose(np.linalg.norm(ref.normal[covered], axis=-1), 1.0, atol=1e-6)
    assert np.all(ref.normal[~covered] == 0) and np.all(np.isinf(ref.linear_depth[~covered]))
    assert np.ptp(ref.normal[covered], axis=0).min() > 1.0       # normals of many directions


def test_normals_are_world_space(renderer_for, gl_factory):
    """The plane's normal is +y however it is looked at (an eye-space normal would not be), on
    the GPU and in the reference; a non-uniform scale leaves a plane's normal alone too."""
    for eye, up in (((0, 6, 0), (0, 0, -1)), ((3, 4, 5), (0, 1, 0)), ((-4, 2, -1), (0, 1, 0))):
        for scene in (plane_scene(eye, up), plane_scene(eye, up, scale=[1.5, 0.3, 1.2])):
            prepared = prepare_frame(scene, 64, 48)
            for frame in (renderer_for(64, 48).render_prepared(prepared, ALL),
                          reference.render_prepared(prepared, ALL)):
                covered = frame.object_id == 1
                assert covered.sum() > 100
                np.testing.assert_allclose(frame.normal[covered], np.tile([0, 1, 0], (covered.sum(), 1)),
                                           atol=1e-6)


@pytest.mark.parametrize("two_sided", [True, False])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_back_faces(renderer_for, two_sided, shading):
    """Seen from below, a two-sided plane shows -y (flipped, as it is lit); a one-sided one keeps +y."""
    prepared = prepare_frame(plane_scene((1, -5, 2), (0, 1, 0), two_sided=two_sided, shading=shading), 64, 48)
    expected = [0, -1, 0] if two_sided else [0, 1, 0]
    for frame in (renderer_for(64, 48).render_prepared(prepared, ALL), reference.render_prepared(prepared, ALL)):
        covered = frame.object_id == 1
        assert covered.sum() > 100
        np.testing.assert_allclose(frame.normal[covered], np.tile(expected, (covered.sum(), 1)), atol=1e-6)


def test_flat_normals_are_the_rotated_face_normals(renderer_for):
    """A flat cube turned by R: every covered pixel's normal is one of R's columns (+/-), exactly
    the face it lies on; a Phong sphere instead varies smoothly."""
    angle, axis = 35.0, [1.0, 1.0, 0.0]
    scene = Scene.from_dict({
        "camera": {"eye": [0, 0, 6], "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 40.0, "near": 1, "far": 20},
        "lights": [{"type": "point", "position": [3, 4, 5], "diffuse": [1, 1, 1]}],
        "materials": {"m": {"diffuse": [0.7, 0.7, 0.7]}},
        "objects": [{"mesh": "cube", "material": "m", "shading": "flat", "rotate": [angle, *axis]}]})
    rotation = transforms.rotate(angle, axis)[:3, :3]
    faces = np.concatenate([rotation.T, -rotation.T])            # (6, 3) world face normals
    prepared = prepare_frame(scene, 96, 72)
    ref = reference.render_prepared(prepared, ALL)
    gpu = renderer_for(96, 72).render_prepared(prepared, ALL)
    assert_outputs_match(gpu, ref)
    for frame in (gpu, ref):
        normals = frame.normal[frame.object_id == 1].astype(np.float64)
        distance = np.abs(normals[:, None, :] - faces[None]).max(axis=-1).min(axis=1)
        assert distance.max() < 1e-6
        assert len(np.unique(np.abs(normals @ faces.T).argmax(axis=1))) == 3   # three faces in view


def centre_normals(prepared, d: int, row: int, col: int) -> np.ndarray:
    """(T, 3) world normals at the centre of pixel (row, col) of every triangle of draw d whose
    window bounding box touches the pixel, interpolated on the triangle's plane (extended
    beyond its edges where the centre lies outside it)."""
    draw = prepared.draws[d]
    clip = reference.clip_coordinates(draw)
    indices = draw.mesh.indices.astype(np.int64)
    window = clip_to_window(clip, prepared.width, prepared.height)[indices]      # (T, 3, 2)
    x, y = col, prepared.height - 1 - row                                         # GL rows
    near = np.flatnonzero((window[..., 0].min(1) <= x + 1) & (window[..., 0].max(1) >= x)
                          & (window[..., 1].min(1) <= y + 1) & (window[..., 1].max(1) >= y))
    b = reference._barycentrics(clip, indices, near, np.full(len(near), x), np.full(len(near), y),
                                prepared.width, prepared.height)
    return reference.world_normals(draw, near, b, np.ones(len(near), dtype=bool))


@pytest.mark.parametrize("samples", [2, 4])
def test_msaa_never_blends_normals_or_ids(renderer_for, samples):
    """With MSAA the colour is anti-aliased, but each pixel's normal and ID are those of one
    fragment (sample 0's), the same one for both: two planes of different normals, a Gouraud
    sphere and the background leave no mixed value anywhere, edges included. GL shades an MSAA
    fragment at the pixel centre, so a sphere pixel holds the normal of the triangle covering
    sample 0 at the centre: one of the triangles through the pixel, not always the reference's."""
    scene = Scene.from_dict({
        "camera": {"eye": [0.3, 0.5, 6], "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 40.0, "near": 1, "far": 20},
        "lights": [{"type": "point", "position": [3, 4, 5], "diffuse": [1, 1, 1]}],
        "materials": {"m": {"diffuse": [0.7, 0.7, 0.7]}},
        "objects": [{"mesh": "plane", "material": "m", "rotate": [75, 1, 0.3, 0], "translate": [-0.8, 0, 0]},
                    {"mesh": "plane", "material": "m", "rotate": [100, 0.2, 1, 1], "translate": [0.9, 0.2, 0.5]},
                    {"mesh": "sphere", "segments": 24, "material": "m", "shading": "gouraud",
                     "translate": [0, -0.6, 1], "scale": [0.6, 0.6, 0.6]}]})
    prepared = prepare_frame(scene, 96, 72)
    single = renderer_for(96, 72).render_prepared(prepared, ALL)
    multi = renderer_for(96, 72, samples).render_prepared(prepared, ALL)
    ref = reference.render_prepared(prepared, ALL)
    assert (single.color != multi.color).any()                  # MSAA is on: the edges changed
    off = ~ref.edge_mask
    np.testing.assert_array_equal(multi.object_id[off], ref.object_id[off])
    assert set(np.unique(multi.object_id)) == {0, 1, 2, 3}
    assert np.all(multi.normal[multi.object_id == 0] == 0)
    for k in (0, 1):                                             # planes: exact, edges included
        mine = multi.object_id == k + 1
        unit = prepared.draws[k].world_normal_matrix @ [0, 1, 0]
        unit /= np.linalg.norm(unit)
        assert mine.sum() > 200
        np.testing.assert_allclose(multi.normal[mine], np.tile(unit, (mine.sum(), 1)), atol=1e-6)
    sphere = np.argwhere(multi.object_id == 3)
    assert len(sphere) > 200
    for row, col in sphere:
        candidates = centre_normals(prepared, 2, row, col)
        assert np.abs(candidates - multi.normal[row, col]).max(axis=1).min() < 1e-5, (row, col)


def test_colour_only_frames_are_unchanged(renderer_for):
    """Asking for more outputs changes no colour or depth value, and a colour (and depth) frame
    compiles no output define: it draws exactly the program it always did."""
    assert outputs.shader_defines(("color", "depth")) == {}
    assert outputs.shader_defines(ALL) == {"OUT_NORMAL": 1, "OUT_OBJECT_ID": 2}
    assert outputs.shader_defines(("object_id",)) == {"OUT_OBJECT_ID": 1}
    prepared = prepare_frame(mixed_scene(), 96, 72)
    for samples in (1, 4):
        renderer = renderer_for(96, 72, samples)
        plain = renderer.render_prepared(prepared, ("color", "depth"))
        full = renderer.render_prepared(prepared, ALL)
        only_id = renderer.render_prepared(prepared, ("object_id",))
        np.testing.assert_array_equal(plain.color, full.color)
        np.testing.assert_array_equal(plain.depth, full.depth)
        np.testing.assert_array_equal(only_id.object_id, full.object_id)
        assert plain.normal is None and plain.object_id is None and plain.linear_depth is None
        assert only_id.depth is None and only_id.normal is None
        # MSAA resolves the depth only for a frame that reads it: the colour is the same without.
        np.testing.assert_array_equal(renderer.render_prepared(prepared, ("color",)).color, plain.color)


def test_msaa_depth_after_colour_only_frames_is_this_frames(renderer_for, gl_factory, backend):
    """Colour-only MSAA frames leave the resolved depth alone; a depth frame after them of
    another camera resolves its own depth (a fresh Renderer's, byte for byte)."""
    scene = mixed_scene()
    moved = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, eye=(1.0, 1.5, 3.0)))
    renderer = renderer_for(96, 72, 4)
    renderer.render(scene, outputs=("color", "depth"))
    renderer.render(scene)
    renderer.render(moved)
    after = renderer.render(moved, outputs=("color", "linear_depth"))
    with gl_factory.new_renderer(backend, 96, 72, samples=4) as fresh:
        expected = fresh.render(moved, outputs=("color", "linear_depth"))
    np.testing.assert_array_equal(after.linear_depth, expected.linear_depth)
    np.testing.assert_array_equal(after.color, expected.color)
    assert np.isfinite(after.linear_depth).sum() > 500


def test_unknown_output_is_named():
    for _ in range(2):                           # the second time past the resolved names' memo
        with pytest.raises(ValueError, match="outputs: unknown output 'normals'"):
            outputs.resolve(("color", "normals"))
        with pytest.raises(ValueError, match=r"outputs: unknown output \['depth'\]"):
            outputs.resolve(("color", ["depth"]))


def test_resolved_names_are_the_same_each_time():
    """resolve keeps what it worked out for each way of asking: a second call gives the same
    tuple as a fresh resolution, in declaration order, for every subset and order."""
    import itertools
    for count in range(1, len(outputs.OUTPUTS) + 1):
        for names in itertools.permutations(outputs.OUTPUTS, count):
            expected = tuple(name for name in outputs.OUTPUTS if name in names or name == "color")
            assert outputs.resolve(names) == expected and outputs.resolve(list(names)) == expected
    assert outputs.resolve("depth") == ("color", "depth") and outputs.resolve(None) == ("color",)


def test_repr_png_is_the_colour_image(renderer_for):
    frame = renderer_for(64, 48).render(mixed_scene())
    with Image.open(io.BytesIO(frame._repr_png_())) as image:
        assert image.format == "PNG"
        np.testing.assert_array_equal(np.asarray(image.convert("RGBA")), frame.color)


def test_output_files(tmp_path):
    normal = np.zeros((2, 3, 3), dtype=np.float32)
    normal[0, 0] = [1, 0, 0]
    normal[0, 1] = [0, -1, 0]
    normal[1, 2] = [0, 0.6, 0.8]
    ids = np.array([[0, 1, 2], [3, 10_000, 0]], dtype=np.int32)
    frame = Frame(color=np.zeros((2, 3, 4), np.uint8), normal=normal, object_id=ids)
    save_output(frame, "normal", tmp_path / "n.png")
    encoded = load_png(tmp_path / "n.png")[..., :3]
    np.testing.assert_array_equal(encoded, normal_image(normal))
    np.testing.assert_array_equal(encoded[0, 0], [255, 128, 128])     # round((n * 0.5 + 0.5) * 255)
    np.testing.assert_array_equal(encoded[0, 1], [128, 0, 128])
    np.testing.assert_array_equal(encoded[1, 2], [128, 204, 230])
    save_output(frame, "object_id", tmp_path / "id.png")
    with Image.open(tmp_path / "id.png") as image:
        assert image.mode == "I;16"
        np.testing.assert_array_equal(np.asarray(image), ids)
    save_output(frame, "normal", tmp_path / "n.npy")
    save_output(frame, "object_id", tmp_path / "id.npy")
    assert np.load(tmp_path / "n.npy").dtype == np.float32
    np.testing.assert_array_equal(np.load(tmp_path / "n.npy"), normal)
    np.testing.assert_array_equal(np.load(tmp_path / "id.npy"), ids)
    with pytest.raises(OutputError, match="normal: writes a PNG .* give a name ending in .png or .npy"):
        save_output(frame, "normal", tmp_path / "n.jpg", "normal")
    with pytest.raises(ValueError, match="depth: this frame was rendered without the 'depth' output"):
        save_output(frame, "depth", tmp_path / "d.npy")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["id.npy", "id.png", "n.npy", "n.png"]


def test_command_writes_every_output(tmp_path, backend, capsys):
    files = {"color": tmp_path / "c.png", "normal": tmp_path / "n.png", "object_id": tmp_path / "id.png",
             "depth": tmp_path / "d.npy", "linear_depth": tmp_path / "l.npy"}
    code = main(["render", "-o", str(files["color"]), "--normal", str(files["normal"]),
                 "--object-id", str(files["object_id"]), "--depth", str(files["depth"]),
                 "--linear-depth", str(files["linear_depth"]), "--width", "80", "--height", "60",
                 "--samples", "4", "--backend", backend])
    assert code == 0, capsys.readouterr().err
    with Image.open(files["object_id"]) as image:
        assert image.mode == "I;16" and set(np.unique(np.asarray(image))) == {0, 1}   # the teapot
        teapot = np.asarray(image) == 1
    normal = load_png(files["normal"])[..., :3]
    assert np.all(normal[~teapot] == 128) and len(np.unique(normal[teapot].reshape(-1, 3), axis=0)) > 100
    assert np.load(files["depth"]).dtype == np.float32
    linear = np.load(files["linear_depth"])
    assert linear.dtype == np.float32 and np.all(np.isfinite(linear[teapot])) and np.all(np.isinf(linear[~teapot]))
    assert main(["render", "-o", str(tmp_path / "c2.png"), "--normal", str(tmp_path / "n.npy"),
                 "--object-id", str(tmp_path / "id.npy"), "--width", "80", "--height", "60",
                 "--samples", "4", "--backend", backend]) == 0
    decoded = np.load(tmp_path / "n.npy")
    assert decoded.dtype == np.float32 and decoded.shape == (60, 80, 3)
    np.testing.assert_array_equal(normal_image(decoded), normal)
    np.testing.assert_array_equal(np.load(tmp_path / "id.npy"), np.asarray(Image.open(files["object_id"])))


@pytest.mark.parametrize("option, path, message", [
    ("--normal", "n.jpg", "--normal: writes a PNG (n * 0.5 + 0.5, 8 bits) or a NumPy .npy file; give a name ending in .png or .npy"),
    ("--object-id", "id.tif", "--object-id: writes a 16-bit PNG or a NumPy .npy file; give a name ending in .png or .npy"),
    ("--depth", "d.png", "--depth: writes a NumPy .npy file; give a name ending in .npy"),
    ("--normal", "out.png", "--normal: the same file as --output"),
    ("--linear-depth", "l.npz", "--linear-depth: writes a NumPy .npy file; give a name ending in .npy"),
    ("--object-id", "missing/id.png", "--object-id: directory does not exist"),
])
def test_command_checks_output_paths_before_rendering(tmp_path, capsys, monkeypatch, option, path, message):
    monkeypatch.chdir(tmp_path)
    code = main(["render", "-o", "out.png", option, path, "--width", "32", "--height", "24"])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []                     # nothing written, not even -o


def test_output_framebuffers_are_made_once_and_released(backend, gl_factory):
    """Each set of outputs gets its framebuffers (and, with MSAA, the resolve programs) once;
    frames after that create no GL object, and close() releases every one of them."""
    import gc

    import moderngl

    def live() -> int:
        gc.collect()
        kinds = (moderngl.Buffer, moderngl.VertexArray, moderngl.Program, moderngl.Framebuffer,
                 moderngl.Renderbuffer, moderngl.Texture)
        return sum(isinstance(obj, kinds) and not isinstance(obj.mglo, moderngl.InvalidObject)
                   for obj in gc.get_objects())

    sets = [("color",), ALL, ("object_id",), ("normal", "depth")]
    before = live()
    with gl_factory.new_renderer(backend, 48, 36, samples=4) as renderer:
        prepared = renderer.prepare(mixed_scene())
        for names in sets:
            renderer.render_prepared(prepared, names)
        counted, objects = renderer.backend.live_object_count(), live()
        for _ in range(3):
            for names in sets:
                renderer.render_prepared(prepared, names)
        assert renderer.backend.live_object_count() == counted and live() == objects
        assert objects > before
    assert renderer.backend.live_object_count() == 0 and live() == before


def test_every_output_variant_compiles(renderer_for):
    """Each shading, one- and two-sided, with and without lights, with every set of output
    defines the outputs can produce, compiles and links."""
    import itertools

    from renderer import shaders

    renderer = renderer_for(8, 8)
    renderer.backend._gl.make_current()
    try:
        sets = {tuple(sorted(outputs.shader_defines(names).items()))
                for r in range(len(ALL) + 1) for names in itertools.combinations(ALL, r)}
        assert len(sets) == 4                       # none, normal, object_id, both
        for shading, lights, two_sided, out in itertools.product(("FLAT", "GOURAUD", "PHONG"), (0, 2),
                                                                 (False, True), sets):
            defines = {f"SHADING_{shading}": True, "NUM_LIGHTS": lights, **dict(out)}
            if two_sided:
                defines["TWO_SIDED"] = True
            shaders.build_program(renderer.backend.ctx, "mesh.vert", "mesh.frag", defines).release()
    finally:
        renderer.backend._gl.release_current()


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_normals_of_a_scene_without_lights(renderer_for, shading):
    """With no light the lighting compiles the vertex normal out; the normal output keeps it."""
    scene = mixed_scene().to_dict()
    scene["lights"] = []
    prepared = prepare_frame(Scene.from_dict(scene), 96, 72, shading=shading)
    gpu = renderer_for(96, 72).render_prepared(prepared, ALL)
    ref = reference.render_prepared(prepared, ALL)
    assert_outputs_match(gpu, ref)
    assert np.ptp(ref.normal[ref.object_id > 0], axis=0).min() > 1.0


def test_readme_shows_the_command_that_makes_its_output_images():
    """docs/make_images.py runs the README's command for the normal and ID images, word for word."""
    import importlib.util
    from pathlib import Path

    root = Path(__file__).parent.parent
    spec = importlib.util.spec_from_file_location("make_images", root / "docs" / "make_images.py")
    make_images = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_images)
    assert f"renderer {make_images.OUTPUTS_COMMAND}\n" in (root / "README.md").read_text()
    readme = (root / "README.md").read_text()
    # make_images runs it in docs/images/, where the README's pictures are.
    written = ["docs/images/" + word for word in make_images.OUTPUTS_COMMAND.split() if word.endswith(".png")]
    shown = [path.replace("_id.png", "_id_colors.png") for path in written]   # the 16-bit IDs in colour
    assert len(written) == 3
    for path in written + shown:
        assert (root / path).is_file(), path
    for path in shown:
        assert f"]({path})" in readme, path


@pytest.mark.parametrize("far", [10.0, math.inf])
def test_reverse_z_depth_is_the_documented_closed_form(renderer_for, far):
    """docs/outputs.md: reverse-Z window depth at distance z along the view axis is
    n (f - z) / ((f - n) z) for a perspective camera, n / z for an infinite far plane."""
    near, z = 1.0, 3.0
    scene = {"camera": {"eye": [0, 0, z], "near": near, "far": far, "reverse_z": True},
             "objects": [{"mesh": "plane", "rotate": [90, 1, 0, 0], "scale": [5, 5, 5]}]}
    frame = renderer_for(8, 8).render(scene, outputs=("color", "depth"))
    expected = near / z if math.isinf(far) else near * (far - z) / ((far - near) * z)
    assert np.allclose(frame.depth, expected, rtol=1e-6)


@pytest.mark.parametrize("reverse_z", [False, True])
def test_msaa_depth_is_the_pixel_centres(gl_factory, backend, reverse_z):
    """With MSAA, depth and linear_depth are each pixel centre's: those of samples = 1, bit for
    bit (sample 0's, which a blit of the depth buffer gives, lie 0.4 px off the centre: on this
    tilted plane 0.5 % off in the median)."""
    scene = {"camera": {"eye": [0.3, 1.5, 3.0], "target": [0, 0, 0], "near": 0.5, "far": 20, "reverse_z": reverse_z},
             "objects": [{"mesh": "plane", "scale": [3, 3, 3]}, {"mesh": "sphere", "scale": [0.6] * 3,
                                                               "translate": [0.2, 0.6, 0]},
                         {"mesh": "cube", "scale": [0.3] * 3, "translate": [-0.9, 0.3, 0.4]}],
             "materials": {"glass": {"alpha": 0.5}}}
    names = ("color", "depth", "linear_depth")
    one = gl_factory.renderer(backend, 64, 48).render(scene, outputs=names)
    for samples in (2, 4):
        many = gl_factory.renderer(backend, 64, 48, samples).render(scene, outputs=names)
        assert np.array_equal(many.depth, one.depth) and np.array_equal(many.linear_depth, one.linear_depth)
        assert not np.array_equal(many.color, one.color)          # the colour is anti-aliased
    glass = {**scene, "objects": scene["objects"] + [{"mesh": "cube", "material": "glass", "translate": [0, 0.5, 1]}]}
    assert np.array_equal(gl_factory.renderer(backend, 64, 48, 4).render(glass, outputs=names).depth,
                          gl_factory.renderer(backend, 64, 48).render(glass, outputs=names).depth)   # glass writes none

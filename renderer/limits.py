"""Every size limit of the renderer, in one place, each with the reason for its value.

Limits are checked from the numbers (counts, file sizes, image sizes) before anything is
allocated, and a value beyond one is a one-line SceneError or RendererError naming the field
and the limit (the command line exits 2). docs/scene-format.md ("Limits") lists them all.
"""
from __future__ import annotations


from .errors import RendererError, SceneError

__all__ = [
    "MAX_BPT_FILE_BYTES", "MAX_GLTF_JSON_VALUES", "MAX_IMAGE_SAMPLES", "MAX_MATERIAL_FILE_BYTES", "MAX_MESH_FILE_BYTES",
    "MAX_MESH_MATERIALS", "MAX_MESH_PARTS", "MAX_MESH_TEXELS", "MAX_MESH_VERTICES", "MAX_OBJECTS",
    "MAX_TEXT_LINES", "MAX_TEXT_LINE_BYTES",
    "MAX_PATCH_SEGMENTS", "MAX_TEXTURE_SIDE", "MAX_REFERENCE_PIXELS", "MAX_SCENE_FILE_BYTES", "MAX_SPHERE_SEGMENTS", "MAX_TRIANGLES",
    "MAX_VIEWS", "MAX_ANIMATION_BYTES", "MAX_INDEX_FILE_BYTES",
    "check_animation", "check_at_most", "file_size_problem", "check_size", "check_gpu_image_size", "check_image_size", "check_reference_size", "check_triangles",
]

# Triangles drawn in one frame. 2**22 = 4,194,304 is the teapot's 32 patches at
# MAX_PATCH_SEGMENTS (32 x 256 x 256 x 2): rendering that peaked at 1.2 GB of memory and 7.5 s
# on llvmpipe (the teapot at 600 segments, 23 million triangles, used 6.1 GB). A mesh file of
# MAX_TRIANGLES triangles (a 2048 x 1024 grid as binary PLY or STL) took 15 s and 2.5 to 2.7 GB
# for its first image (`renderer render`, its crease normals most of it).
MAX_TRIANGLES = 2 ** 22

# Segments along each side of one Bezier patch (`subdivisions`, and the bound for the grids a
# tolerance picks: tessellate's max_segments): 256 x 256 cells are 131,072 triangles a patch and
# the teapot at 256 is exactly MAX_TRIANGLES; 600 used 6.1 GB, 1000 ended in MemoryError, 2**31
# in OverflowError.
MAX_PATCH_SEGMENTS = 256

# Segments around the built-in sphere (`segments`): 2048 gives 4,190,208 triangles, the most
# that fits in MAX_TRIANGLES (a sphere has about segments**2 triangles); peak 0.6 GB.
MAX_SPHERE_SEGMENTS = 2048

# Objects in one scene: each is a draw call and its own Python preparation; 10,000 cubes took
# 1.6 s to load and 4.2 s for the first frame on 2 cores, and a million ran for minutes.
MAX_OBJECTS = 10_000

# Scene (TOML) files: 10,000 objects of about 90 bytes made a 0.9 MB file, so 4 MiB leaves room
# for long tables; Python's TOML parser took 11.7 s for 16 MiB, about 3 s for this much.
MAX_SCENE_FILE_BYTES = 4 * 2 ** 20

# Mesh files, checked before they are read: MAX_TRIANGLES triangles take 200 MiB as binary STL
# (50 bytes a triangle) and about 160 MiB as OBJ text, so 256 MiB admits any mesh a frame can
# draw; larger files are refused unread. The bound holds for a mesh file and the glTF buffers it
# names together, and again for the images it names together.
MAX_MESH_FILE_BYTES = 256 * 2 ** 20

# Vertices (and texture coordinates and normals, each) of one mesh file: three per triangle at
# MAX_TRIANGLES, an unwelded soup's count. Counted from the file's lines or header before any
# array is made (a 256 MiB OBJ could otherwise hold 33 million `v` lines).
MAX_MESH_VERTICES = 3 * MAX_TRIANGLES

# Lines of a text mesh file (OBJ, OFF, ASCII PLY and STL), counted before they are split: an OBJ
# at MAX_TRIANGLES with texture coordinates and normals has about 10.5 million; an OBJ of 2**24
# lines took 2.1 s and 0.66 GB (its offsets as int32). One line is at most MAX_TEXT_LINE_BYTES (a
# polygon of some 40,000 corners), so no line's numbers can take more than a few MiB at once.
MAX_TEXT_LINES = 2 ** 24
MAX_TEXT_LINE_BYTES = 2 ** 20

# Material libraries (.mtl) of one mesh file, together, checked before they are read: a material
# takes some 30 to 300 bytes, so MAX_MESH_MATERIALS of them fit many times over; an MTL of 16 MiB
# (300,000 materials, one of them used) took 0.8 s and 0.22 GB. Larger ones are not read.
MAX_MATERIAL_FILE_BYTES = 16 * 2 ** 20

# Materials of one mesh file that its faces use: each is a piece of the object, drawn with its own
# draw call and cut out of the mesh once; an OBJ of 1,024 materials (two triangles each) took 0.6 s.
MAX_MESH_MATERIALS = 1024

# Parts joined into one mesh: the instanced primitives of a glTF scene (a node's mesh, once per
# node that draws it), the geometry nodes of a trimesh.Scene, the `usemtl` and `mtllib` lines of
# an OBJ. Each is a transform and a copy in Python: a GLB of 10,000 nodes drawing one 100-triangle
# mesh took 2.1 s and 0.75 GB; a trimesh.Scene of 10,000 nodes 1.1 s to take in and 2.1 s to render.
MAX_MESH_PARTS = 10_000

# Values in a glTF file's JSON (counted as its commas before it is parsed): each becomes a Python
# object of some 30 to 60 bytes; a glTF of 2**22 values (20 MB) took 0.7 s and 0.3 GB. A scene of
# MAX_MESH_PARTS nodes, each with a name and a matrix, has 180,000. Data URIs are single values.
MAX_GLTF_JSON_VALUES = 2 ** 22

# Texels of the textures one mesh file names, together, read from the image headers before any
# is decoded: 2**27 is 512 MiB as RGBA8 (two 8192 x 8192 textures, or eight 4096 x 4096); an OBJ
# with two 8192 x 8192 textures took 6.8 s and 1.6 GB (decoding, mipmaps, upload).
MAX_MESH_TEXELS = 2 ** 27

# Texels along either side of a texture: every GL 3.3 driver here allows 16384
# (GL_MAX_TEXTURE_SIZE), and 8192 x 8192 RGBA is 256 MiB before its mipmaps (a third more).
MAX_TEXTURE_SIDE = 8192

# .bpt patch files: 32,000 patches (1,000 teapots, as write_bpt writes them) took 7.2 MiB and
# 4.7 s to read with the pure-Python reader, so 8 MiB admits about 35,000 patches.
MAX_BPT_FILE_BYTES = 8 * 2 ** 20

# width x height x samples of one image: 2**26 (8192 x 8192, or 4096 x 4096 with 4 samples).
# Each sample costs 8 bytes of framebuffer (RGBA8 + 32-bit depth) plus the read-back and the
# resolve: a frame of 8192 x 8192 peaked at 0.9 GB on llvmpipe, 4096 x 4096 x 4 at 0.8 GB.
MAX_IMAGE_SAMPLES = 2 ** 26

# width x height of a NumPy reference frame (`renderer check`): the float64 reference took about
# 180 bytes a pixel for the teapot (345 MB peak at 1280 x 960), so 2**23 pixels (4096 x 2048)
# is about 1.5 GB; at MAX_IMAGE_SAMPLES it would be 12 GB.
MAX_REFERENCE_PIXELS = 2 ** 23

# Views of one scene in one call (renderer.orbit, render --turntable, batch --views): each is a
# Camera of a few hundred bytes and, in a batch, an entry of about 1.5 KB in cameras.json, so
# 100,000 views make a 150 MB index; a larger dataset is better split into several batches.
MAX_VIEWS = 100_000

# A dataset's cameras.json (read back to merge a batch's scenes into it) and a `batch --cameras`
# file: MAX_VIEWS entries of about 1.5 KB are the 150 MB one batch writes; 256 MiB admits about
# 170,000 views over several batches, which json.loads parses into a few GB of Python objects.
MAX_INDEX_FILE_BYTES = 256 * 2 ** 20

# frames x width x height x 4 bytes of an animation (render --turntable): GIF, APNG and WebP are
# encoded by Pillow from every frame held in memory at once, and the encoders take about as much
# again; 1 GiB is 360 frames of 640 x 480, or 64 frames of 2048 x 2048.
MAX_ANIMATION_BYTES = 2 ** 30


def _shown(value: int) -> str:
    # str() of a huge int is slow (and refused beyond 4300 digits): say how big instead.
    return str(value) if value.bit_length() <= 64 else f"more than 2**{value.bit_length() - 1}"


def check_at_most(field: str, value: int, limit: int, name: str, unit: str = "") -> None:
    """SceneError if the integer `value` exceeds `limit` (the constant called `name` here)."""
    if value > limit:
        unit = f" {unit}" if unit else ""
        raise SceneError(f"{field}: {_shown(value)} exceeds the limit of {limit}{unit} ({name})")


def check_triangles(field: str, count: int, what: str = "triangles") -> None:
    """SceneError if `count` triangles (of one object, or of a frame so far) exceed MAX_TRIANGLES.
    Call it with the count computed from a grid or a file, before building or uploading the mesh."""
    if count > MAX_TRIANGLES:
        raise SceneError(f"{field}: {_shown(count)} {what} exceed the limit of {MAX_TRIANGLES} "
                         f"triangles per frame (MAX_TRIANGLES)")


def file_size_problem(size: int, limit: int, kind: str, name: str) -> str:
    """What is wrong with a `kind` file of `size` bytes beyond `limit` (the constant `name`):
    inputs.read_file checks the size fstat gives before reading."""
    return (f"the {kind} file is {size} bytes, more than the limit of {limit} bytes "
            f"({limit / 2 ** 20:g} MiB, {name})")


def check_size(width, height) -> tuple[int, int]:
    """(width, height) as ints if both are positive integers, else ValueError naming the one
    that is not (the one size check of the backends and of prepare_frame)."""
    if type(width) is int and type(height) is int and width >= 1 and height >= 1:
        return width, height                     # the per-frame case, without the ABC checks
    import numbers

    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise ValueError(f"{name}: must be a positive integer, got {value!r}")
    return int(width), int(height)


def check_image_size(width: int, height: int, samples: int = 1) -> None:
    """RendererError if width x height x samples exceeds MAX_IMAGE_SAMPLES (before any GL call)."""
    total = width * height * samples
    if total > MAX_IMAGE_SAMPLES:
        field, shown = "width x height", f"{width} x {height}"
        if samples > 1:
            field, shown = field + " x samples", f"{shown} x {samples}"
        raise RendererError(f"{field}: {shown} = {total} exceeds the limit of {MAX_IMAGE_SAMPLES} "
                            f"pixel samples per image (MAX_IMAGE_SAMPLES)")


def check_reference_size(width: int, height: int) -> None:
    """RendererError if a reference frame of width x height exceeds MAX_REFERENCE_PIXELS."""
    if width * height > MAX_REFERENCE_PIXELS:
        raise RendererError(f"width x height: {width} x {height} = {width * height} exceeds the limit of "
                            f"{MAX_REFERENCE_PIXELS} pixels for the NumPy reference (MAX_REFERENCE_PIXELS)")


def check_gpu_image_size(width: int, height: int, gl_info: dict, gl_renderer: str) -> None:
    """RendererError if the image is larger than the context's GL_MAX_RENDERBUFFER_SIZE or
    GL_MAX_VIEWPORT_DIMS (the framebuffer could not be complete); gl_info is ModernGL's ctx.info."""
    renderbuffer = int(gl_info["GL_MAX_RENDERBUFFER_SIZE"])
    viewport = tuple(int(v) for v in gl_info["GL_MAX_VIEWPORT_DIMS"])
    for name, value, axis in (("width", width, 0), ("height", height, 1)):
        maximum = min(renderbuffer, viewport[axis])
        if value > maximum:
            which = "GL_MAX_RENDERBUFFER_SIZE" if renderbuffer <= viewport[axis] else "GL_MAX_VIEWPORT_DIMS"
            raise RendererError(f"{name}: {value} exceeds this GPU's maximum of {maximum} "
                                f"({which} of {gl_renderer})")


def check_animation(frames: int, width: int, height: int) -> None:
    """RendererError if frames x width x height RGBA frames exceed MAX_ANIMATION_BYTES."""
    total = frames * width * height * 4
    if total > MAX_ANIMATION_BYTES:
        raise RendererError(f"--turntable: {frames} frames of {width} x {height} take {total} bytes, more than "
                            f"the limit of {MAX_ANIMATION_BYTES} bytes (1 GiB, MAX_ANIMATION_BYTES)")

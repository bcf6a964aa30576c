"""The lit plane: every GPU pixel against the lighting formula evaluated independently in float64.

The expected value is computed in *world* space at the point where the pixel-centre ray meets
the plane (lighting is invariant under the rigid view transform), with its own short formula,
so neither the eye-space transform nor renderer/shading.py is trusted here.
"""
from __future__ import annotations

import numpy as np
import pytest

from renderer.scene import Scene
from renderer.shading import to_unorm8

SIZE = 256
HALF = 4.0            # the plane is scaled to [-4, 4]^2
TOLERANCE = 2         # 2/255 per channel: float32 GPU arithmetic against float64


def plane_scene(lighting="phong", shading="phong", lights=None, camera=None, two_sided=False, material=None):
    material = material or {"ambient": [0.1, 0.05, 0.05], "diffuse": [0.7, 0.5, 0.3],
                            "specular": [0.9, 0.9, 0.9], "emissive": [0.02, 0.0, 0.03], "shininess": 40.0}
    lights = lights or [{"type": "point", "position": [0.5, 1.2, 0.8], "ambient": [0.1, 0.1, 0.2],
                         "diffuse": [1.0, 0.9, 0.8], "specular": [1.0, 1.0, 1.0],
                         "attenuation": [0.2, 0.2, 0.25]}]
    camera = camera or {"eye": [1.0, 6.0, 7.0], "target": [0.0, 0.0, 0.0], "up": [0, 1, 0],
                        "fovy": 50.0, "near": 0.5, "far": 50.0}
    return Scene.from_dict({
        "background": [0, 0, 0, 1], "ambient": [0.05, 0.08, 0.05], "lighting": lighting,
        "camera": camera, "lights": lights, "materials": {"m": material},
        "objects": [{"mesh": "plane", "material": "m", "shading": shading, "scale": [HALF, 1, HALF],
                     "two_sided": two_sided}],
    })


def formula(p, n, eye, scene: Scene):
    """docs/lighting.md at world points p (N, 3) with unit normal n (3,), written out independently."""
    m = scene.materials["m"]
    ka, kd, ks, ke = (np.array(x, float) for x in (m.ambient, m.diffuse, m.specular, m.emissive))
    color = ke + ka * np.array(scene.ambient) + np.zeros_like(p)
    v = eye - p
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for light in scene.lights:
        if light.type == "directional":
            l = -np.array(light.direction, float) / np.linalg.norm(light.direction) + np.zeros_like(p)
            f = np.ones(len(p))
        else:
            to_light = np.array(light.position, float) - p
            d = np.linalg.norm(to_light, axis=1)
            l = to_light / d[:, None]
            a, b, c = light.attenuation
            f = 1.0 / (a + b * d + c * d * d)
            if light.type == "spot":
                axis = np.array(light.direction, float) / np.linalg.norm(light.direction)
                cos_angle = -(l @ axis)
                inside = cos_angle >= np.cos(np.radians(light.cutoff))
                f = f * np.where(inside, np.maximum(cos_angle, 0.0) ** light.exponent, 0.0)
        l_dot_n = l @ n
        if scene.lighting == "phong":
            r = 2 * l_dot_n[:, None] * n - l
            cos_spec = np.einsum("ij,ij->i", r, v)
        else:
            h = l + v
            h /= np.linalg.norm(h, axis=1, keepdims=True)
            cos_spec = h @ n
        spec = np.where(l_dot_n > 0, np.maximum(cos_spec, 0.0) ** m.shininess, 0.0)
        color = color + ka * light.ambient + f[:, None] * (
            kd * light.diffuse * np.maximum(l_dot_n, 0.0)[:, None] + ks * light.specular * spec[:, None])
    return np.clip(color, 0.0, 1.0)


def pixel_rays(scene: Scene, width: int, height: int, dx=0.5, dy=0.5):
    """World-space origin and direction of the ray through (col + dx, row + dy), row 0 at the top."""
    from renderer import transforms

    c = scene.camera
    P = transforms.perspective(c.fovy, width / height, c.near, c.far)
    V = transforms.look_at(c.eye, c.target, c.up)
    inverse = np.linalg.inv(P @ V)
    cols, rows = np.meshgrid(np.arange(width) + dx, np.arange(height) + dy)
    x = cols / width * 2 - 1
    y = 1 - rows / height * 2
    def unproject(z):
        q = np.stack([x, y, np.full_like(x, z), np.ones_like(x)], -1) @ inverse.T
        return q[..., :3] / q[..., 3:]
    near, far = unproject(-1.0), unproject(1.0)
    return near, far - near


def plane_hits(scene: Scene, width: int, height: int):
    """(H, W, 3) world hit points of pixel-centre rays with y = 0, and the mask of pixels whose whole
    footprint (all four corners) lies on the plane's square."""
    def hit(dx, dy):
        origin, direction = pixel_rays(scene, width, height, dx, dy)
        t = -origin[..., 1] / direction[..., 1]
        p = origin + t[..., None] * direction
        return p, (t > 0) & (np.abs(p[..., 0]) < HALF) & (np.abs(p[..., 2]) < HALF)
    centre, _ = hit(0.5, 0.5)
    inside = np.ones((height, width), bool)
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        inside &= hit(dx, dy)[1]
    return centre, inside


def assert_matches(frame_color, expected_rgb, mask, *, exclude=None):
    mask = mask & ~exclude if exclude is not None else mask
    assert mask.sum() > 0.2 * mask.size, "the plane should cover a good part of the image"
    expected = to_unorm8(expected_rgb).astype(int)
    got = frame_color[..., :3].astype(int)
    error = np.abs(got - expected)[mask]
    worst = np.unravel_index(np.argmax(np.abs(got - expected).max(-1) * mask), mask.shape)
    assert error.max() <= TOLERANCE, (f"max error {error.max()}/255 at pixel {worst}: "
                                      f"got {got[worst]}, expected {expected[worst]}")
    assert (frame_color[mask][:, 3] == 255).all()


def check_phong(renderer_for, scene, normal=(0.0, 1.0, 0.0), exclude_fn=None):
    frame = renderer_for(SIZE, SIZE).render(scene)
    hits, inside = plane_hits(scene, SIZE, SIZE)
    expected = formula(hits.reshape(-1, 3), np.array(normal), np.array(scene.camera.eye), scene)
    exclude = exclude_fn(hits) if exclude_fn else None
    assert_matches(frame.color, expected.reshape(SIZE, SIZE, 3), inside, exclude=exclude)
    return frame, expected.reshape(SIZE, SIZE, 3), inside


@pytest.mark.parametrize("lighting", ["phong", "blinn"])
def test_point_light_per_fragment(renderer_for, lighting):
    frame, expected, inside = check_phong(renderer_for, plane_scene(lighting=lighting))
    # the image has a real highlight and real falloff: not a flat or black picture
    lum = frame.color[..., :3].astype(float).mean(-1)[inside]
    assert lum.max() > 200 and lum.min() < 60 and np.std(lum) > 20


def test_spot_light_inside_at_and_outside_the_cone(renderer_for):
    light = {"type": "spot", "position": [0.3, 3.0, 0.2], "direction": [0.1, -1.0, 0.05],
             "cutoff": 25.0, "exponent": 8.0, "diffuse": [1, 1, 1], "specular": [1, 1, 1],
             "ambient": [0.05, 0.05, 0.05], "attenuation": [1.0, 0.05, 0.02]}
    scene = plane_scene(lights=[light])
    axis = np.array(light["direction"]) / np.linalg.norm(light["direction"])
    cos_cutoff = np.cos(np.radians(light["cutoff"]))

    def cos_angle(hits):
        l = np.array(light["position"]) - hits
        return -(l / np.linalg.norm(l, axis=-1, keepdims=True)) @ axis

    # float32 on the GPU against float64 here: a pixel whose cosine is within 1e-5 of the cutoff
    # may fall on either side of the cone edge; those (a ring one pixel wide at most) are left out.
    frame, _, inside = check_phong(renderer_for, scene,
                                   exclude_fn=lambda hits: np.abs(cos_angle(hits) - cos_cutoff) < 1e-5)
    hits, _ = plane_hits(scene, SIZE, SIZE)
    c = cos_angle(hits)
    assert ((c > cos_cutoff) & inside).sum() > 1000 and ((c < cos_cutoff) & inside).sum() > 1000
    # a pixel right at the cone edge, just inside, is lit; just outside is ambient-only
    ring_in = inside & (c > cos_cutoff) & (c < cos_cutoff + 2e-3)
    ring_out = inside & (c < cos_cutoff) & (c > cos_cutoff - 2e-3)
    assert ring_in.any() and ring_out.any()
    assert frame.color[ring_in][:, 0].min() > frame.color[ring_out][:, 0].max()


def test_directional_light(renderer_for):
    light = {"type": "directional", "direction": [-0.3, -1.0, -0.5], "diffuse": [0.9, 0.8, 0.7],
             "specular": [1, 1, 1], "ambient": [0.1, 0.1, 0.1]}
    check_phong(renderer_for, plane_scene(lights=[light], lighting="blinn"))


@pytest.mark.parametrize("two_sided", [True, False])
def test_back_face(renderer_for, two_sided):
    camera = {"eye": [1.0, -6.0, 7.0], "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 50.0,
              "near": 0.5, "far": 50.0}
    light = {"type": "point", "position": [0.5, -1.5, 0.8], "diffuse": [1, 1, 1], "specular": [1, 1, 1],
             "ambient": [0.1, 0.1, 0.1], "attenuation": [0.5, 0.2, 0.2]}
    scene = plane_scene(camera=camera, lights=[light], two_sided=two_sided)
    # seen from below: y = 0 plane, back face; two-sided lights it with -n, one-sided with +n
    normal = (0.0, -1.0, 0.0) if two_sided else (0.0, 1.0, 0.0)
    # plane_hits intersects y = 0 regardless of the side
    frame, expected, inside = check_phong(renderer_for, scene, normal=normal)
    lum = frame.color[..., :3].astype(float).mean(-1)[inside]
    if two_sided:
        assert lum.max() > 150
    else:
        assert lum.max() < 40     # only ambient and emissive terms reach a back face lit from behind


def test_gouraud_interpolates_vertex_colours(renderer_for):
    scene = plane_scene(shading="gouraud")
    frame = renderer_for(SIZE, SIZE).render(scene)
    hits, inside = plane_hits(scene, SIZE, SIZE)
    corners = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], float) * [HALF, 1, HALF]
    colours = formula(corners, np.array([0.0, 1.0, 0.0]), np.array(scene.camera.eye), scene)
    # plane triangles (3, 2, 1) and (3, 1, 0): split by the diagonal from corner 3 to corner 1.
    # The barycentric coordinates of the 3D hit point are the perspective-correct weights.
    x, z = hits[..., 0] / HALF, hits[..., 2] / HALF
    first = x + z >= 0      # the (3, 2, 1) side (contains corner 2 = (1, 0, 1))
    expected = np.where(first[..., None],
                        # triangle (3, 2, 1): weights from x, z
                        ((1 - x) / 2)[..., None] * colours[3] + ((x + z) / 2)[..., None] * colours[2]
                        + ((1 - z) / 2)[..., None] * colours[1],
                        ((1 + z) / 2)[..., None] * colours[3] + ((1 + x) / 2)[..., None] * colours[1]
                        + ((-x - z) / 2)[..., None] * colours[0])
    assert_matches(frame.color, expected, inside)
    # and it differs from per-fragment lighting: the highlight is smeared
    phong = renderer_for(SIZE, SIZE).render(plane_scene(shading="phong"))
    assert np.abs(phong.color.astype(int) - frame.color.astype(int))[inside].max() > 20

"""glTF 2.0 files, .gltf (JSON with its buffers and images beside it or in data URIs) and .glb
(binary), read by the renderer itself.

The nodes of the default scene are walked from its roots (each mesh drawn once per node that
names it, with the node's world transform) and the triangles, parts and materials they add up to
are counted from the accessors' counts before any buffer is read or vertex transformed. Triangle
primitives (TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN) with POSITION, NORMAL, TEXCOORD_n and COLOR_0
are read; metallic-roughness materials become FileMaterials (geometry.file_material's mapping).
Buffers are needed (an error naming the file if one cannot be read); an image that cannot be
used is a warning and its material is drawn untextured.
"""
from __future__ import annotations

import base64
import binascii
import json
import math
from urllib.parse import unquote

import numpy as np

from . import geometry, limits
from .errors import SceneError
from .inputs import MeshFileError, NoTriangles
from .lights import MAX_LIGHTS
from .named_files import NamedFiles, refers, shown
from .ranges import EXPONENT_MAX

_COMPONENTS = {5120: np.dtype("<i1"), 5121: np.dtype("<u1"), 5122: np.dtype("<i2"), 5123: np.dtype("<u2"),
               5125: np.dtype("<u4"), 5126: np.dtype("<f4")}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
_TRIANGLES, _STRIP, _FAN = 4, 5, 6
_UNREADABLE = ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression")


def read_glb(data: bytes, files: NamedFiles) -> dict:
    if len(data) < 20 or data[:4] != b"glTF":
        raise MeshFileError("is not a GLB file (it does not start with glTF)")
    version, length = int.from_bytes(data[4:8], "little"), int.from_bytes(data[8:12], "little")
    if version != 2:
        raise MeshFileError(f"is a GLB file of version {version}, not 2")
    chunks, offset = {}, 12
    while offset + 8 <= min(length, len(data)) and len(chunks) < 2:
        size, kind = int.from_bytes(data[offset:offset + 4], "little"), data[offset + 4:offset + 8]
        if kind not in (b"JSON", b"BIN\x00"):
            break                                 # an extension's chunk, or the end
        if offset + 8 + size > len(data):
            raise MeshFileError(f"has a {'JSON' if kind == b'JSON' else 'BIN'} chunk that ends beyond the file")
        chunks.setdefault(kind, data[offset + 8:offset + 8 + size])
        padded = offset + 8 + ((size + 3) & ~3)
        # Chunks start at multiples of 4; some writers leave the JSON chunk unpadded.
        offset = padded if data[padded + 4:padded + 8] in (b"JSON", b"BIN\x00") else offset + 8 + size
    if b"JSON" not in chunks:
        raise MeshFileError("is a GLB file without its JSON chunk")
    return _Document(chunks[b"JSON"], chunks.get(b"BIN\x00"), files).arrays()


def read_gltf(data: bytes, files: NamedFiles) -> dict:
    return _Document(data, None, files).arrays()


class _Document:
    """One glTF document: its JSON checked piece by piece as it is used (every index in range,
    every number of the right kind), buffers read on first use."""

    def __init__(self, text: bytes, binary: bytes | None, files: NamedFiles):
        values = text.count(b",") + 1
        if values > limits.MAX_GLTF_JSON_VALUES:
            raise MeshFileError(f"has some {values} JSON values, more than the limit of "
                                f"{limits.MAX_GLTF_JSON_VALUES} (MAX_GLTF_JSON_VALUES)")
        try:
            doc = json.loads(text.decode("utf-8-sig"))
        except (UnicodeDecodeError, ValueError):
            raise MeshFileError("is not a glTF file (its JSON cannot be parsed)") from None
        if not isinstance(doc, dict):
            raise MeshFileError("is not a glTF file (its JSON is not an object)")
        version = str(_get(doc, "asset", dict, {}).get("version", ""))
        if not version.startswith("2"):
            raise MeshFileError(f"is a glTF file of version {shown(version, 10)}, not 2.0")
        for extension in _get(doc, "extensionsRequired", list, []):
            if extension in _UNREADABLE:
                raise MeshFileError(f"needs the extension {extension}, which the renderer cannot read")
        self.doc, self.binary, self.files = doc, binary, files
        self.buffers: dict[int, bytes] = {}
        self.materials: dict[tuple, object] = {}

    # --- structure ---------------------------------------------------------------------------
    def table(self, name: str) -> list:
        return _get(self.doc, name, list, [])

    def item(self, name: str, index, where: str) -> dict:
        table = self.table(name)
        if not _is_index(index) or index >= len(table) or not isinstance(table[index], dict):
            raise MeshFileError(f"{where}: {_shown_value(index)} is not one of the {len(table)} {name}")
        return table[index]

    def arrays(self) -> dict:
        parts, triangles, counted = [], 0, {}
        for node, mesh_index, transform in self.instances():
            mesh = self.item("meshes", mesh_index, f"nodes[{node}].mesh")
            for k, primitive in enumerate(_get(mesh, "primitives", list, [], f"meshes[{mesh_index}]")):
                where = f"meshes[{mesh_index}].primitives[{k}]"
                if not isinstance(primitive, dict):
                    raise MeshFileError(f"{where}: not an object")
                if where not in counted:                 # each mesh counted once, drawn per node
                    counted[where] = self.triangle_count(primitive, where)
                if counted[where]:
                    parts.append((primitive, transform, where))
                    triangles += counted[where]
            if len(parts) > limits.MAX_MESH_PARTS:
                raise MeshFileError(f"draws more than {limits.MAX_MESH_PARTS} primitives (its nodes' instances; "
                                    f"MAX_MESH_PARTS)")
            if triangles > limits.MAX_TRIANGLES:
                raise MeshFileError(f"draws {triangles} triangles (its nodes' instances) or more, more than the "
                                    f"limit of {limits.MAX_TRIANGLES} triangles per frame (MAX_TRIANGLES)")
        if not parts:
            raise NoTriangles("has no triangles in its scene")
        slots: dict[tuple, int] = {}
        for primitive, _, where in parts:
            slots.setdefault(self.material_key(primitive, where), len(slots))
        if len(slots) > limits.MAX_MESH_MATERIALS:
            raise MeshFileError(f"uses {len(slots)} materials, more than the limit of {limits.MAX_MESH_MATERIALS} "
                                f"(MAX_MESH_MATERIALS)")
        pieces = [self.part(primitive, transform, where, slots) for primitive, transform, where in parts]
        materials = [self.material(key) for key in slots]
        return {**_joined(pieces, materials), "lights": self.punctual_lights()}

    def punctual_lights(self) -> tuple:
        """KHR_lights_punctual: (type, position, direction, colour times intensity, outer cone
        angle in degrees) of each light a node of the scene carries, in the file's world space
        (glTF lights shine along their node's -z); at most MAX_LIGHTS, a warning for the rest and
        for a light that cannot be used."""
        extension = _get(self.doc, "extensions", dict, {}).get("KHR_lights_punctual")
        table = extension.get("lights") if isinstance(extension, dict) else None
        table = table if isinstance(table, list) else []
        found = []
        for node, number, world in self.light_nodes:
            where = f"nodes[{node}] KHR_lights_punctual light {_shown_value(number)}"
            if not _is_index(number) or number >= len(table) or not isinstance(table[number], dict):
                self.files.warn(f"{self.files.mesh} {where} is not one of its {len(table)} lights; not used")
                continue
            light = table[number]
            try:
                kind = light.get("type")
                if kind not in ("point", "directional", "spot"):
                    shown_kind = repr(kind[:40]) if isinstance(kind, str) else _shown_value(kind)
                    raise MeshFileError(f"type {shown_kind} is not point, directional or spot")
                colour = _numbers(light.get("color", [1.0, 1.0, 1.0]), 3, "color")
                intensity = _numbers(light.get("intensity", 1.0), 1, "intensity")[0]
                spot = light.get("spot", {}) if kind == "spot" else {}
                outer = _numbers(spot.get("outerConeAngle", math.pi / 4) if isinstance(spot, dict) else math.pi / 4,
                                 1, "outerConeAngle")[0]
            except MeshFileError as problem:
                self.files.warn(f"{self.files.mesh} {where}: {problem}; not used")
                continue
            axis = -world[:3, 2]
            found.append((kind, tuple(world[:3, 3].tolist()), tuple(axis.tolist()),
                          tuple(c * intensity for c in colour), math.degrees(outer)))
        if len(found) > MAX_LIGHTS:
            self.files.warn(f"{self.files.mesh} has {len(found)} KHR_lights_punctual lights; the first {MAX_LIGHTS} "
                            f"are used (the shader's limit)")
        return tuple(found[:MAX_LIGHTS])

    def instances(self) -> list[tuple[int, int, np.ndarray]]:
        """(node index, mesh index, (4, 4) world transform) of every node of the default scene that draws a
        mesh, in depth-first order from its roots; MeshFileError for a node that is its own
        ancestor or has two parents (the glTF nodes form trees)."""
        nodes = self.table("nodes")
        scenes = self.table("scenes")
        if scenes:
            index = self.doc.get("scene", 0)
            roots = _get(self.item("scenes", index, "scene"), "nodes", list, [])
        else:
            children = {c for n in nodes if isinstance(n, dict) for c in _get(n, "children", list, [])
                        if _is_index(c)}
            roots = [k for k in range(len(nodes)) if k not in children]
        found, parent_of = [], {}
        self.light_nodes = []                        # (node, light index, world) for punctual_lights
        stack = [(root, None, np.eye(4)) for root in reversed(roots)]
        while stack:
            index, parent, above = stack.pop()
            where = "scene nodes" if parent is None else f"nodes[{parent}].children"
            node = self.item("nodes", index, where)
            if index in parent_of:
                problem = ("is its own ancestor (a cycle)" if _ancestor(index, parent, parent_of)
                           else "has two parents (glTF nodes form trees)")
                raise MeshFileError(f"nodes[{index}] {problem}")
            parent_of[index] = parent
            with np.errstate(all="ignore"):         # inf or NaN: the positions are refused later
                world = above @ _local(node, f"nodes[{index}]")
            extensions = node.get("extensions")
            if isinstance(extensions, dict) and isinstance(extensions.get("KHR_lights_punctual"), dict):
                self.light_nodes.append((index, extensions["KHR_lights_punctual"].get("light"), world))
            if "mesh" in node:
                found.append((index, node["mesh"], world))
                if len(found) > limits.MAX_MESH_PARTS:
                    raise MeshFileError(f"draws meshes at more than {limits.MAX_MESH_PARTS} nodes (MAX_MESH_PARTS)")
            for child in reversed(_get(node, "children", list, [])):
                stack.append((child, index, world))
        return found

    # --- accessors -----------------------------------------------------------------------------
    def buffer(self, index) -> bytes:
        if index in self.buffers:
            return self.buffers[index]
        where = f"buffers[{index}]"
        item = self.item("buffers", index, "bufferViews")
        length = _get(item, "byteLength", int, None, where)
        uri = item.get("uri")
        if uri is None:
            if index != 0 or self.binary is None:
                raise MeshFileError(f"{where}: has no uri (and is not a GLB file's binary chunk)")
            data = self.binary
        else:
            data = self.uri_bytes(uri, where, "buffer")
        if length is None or length < 0 or len(data) < length:
            raise MeshFileError(f"{where}: {len(data)} bytes, fewer than its byteLength {_shown_value(length)}")
        self.buffers[index] = data
        return data

    def uri_bytes(self, uri, where: str, kind: str) -> bytes:
        """The bytes a buffer's or image's uri names: a base64 data URI, or a file in the tree."""
        if not isinstance(uri, str):
            raise MeshFileError(f"{where}.uri: not a string")
        if uri.startswith("data:"):
            head, comma, payload = uri.partition(",")
            if not comma or not head.endswith(";base64"):
                raise MeshFileError(f"{where}.uri: a data URI that is not base64")
            try:
                return base64.b64decode(payload, validate=True)
            except (binascii.Error, ValueError):
                raise MeshFileError(f"{where}.uri: a data URI whose base64 cannot be decoded") from None
        if "://" in uri:
            raise MeshFileError(refers(uri, "a URL, not a file"))
        return self.files.required(unquote(uri), kind)

    def view(self, index, where: str) -> tuple[bytes, int, int, int | None]:
        """(buffer bytes, offset, length, byteStride or None) of a buffer view, checked to lie inside."""
        item = self.item("bufferViews", index, where)
        here = f"bufferViews[{index}]"
        data = self.buffer(_get(item, "buffer", int, -1, here))
        offset = _get(item, "byteOffset", int, 0, here)
        length = _get(item, "byteLength", int, -1, here)
        stride = _get(item, "byteStride", int, None, here)
        if offset < 0 or length < 0 or offset + length > len(data) or (stride is not None and not 4 <= stride <= 252):
            raise MeshFileError(f"{here}: byteOffset {offset} and byteLength {length} (byteStride "
                                f"{_shown_value(stride)}) do not lie inside its {len(data)}-byte buffer")
        return data, offset, length, stride

    def accessor_head(self, index, where: str) -> tuple[dict, int, int, np.dtype]:
        """(accessor, count, components per element, component dtype), checked; no data read."""
        item = self.item("accessors", index, where)
        here = f"accessors[{index}]"
        count = _get(item, "count", int, -1, here)
        width = _WIDTH.get(item.get("type"))
        dtype = _COMPONENTS.get(item.get("componentType"))
        if count < 0 or width is None or dtype is None:
            raise MeshFileError(f"{here}: needs a count >= 0, a type SCALAR or VEC2..VEC4 and a componentType")
        if count > 3 * limits.MAX_MESH_VERTICES:
            raise MeshFileError(f"{here}: count {count} exceeds the limit of {3 * limits.MAX_MESH_VERTICES} "
                                f"(3 x MAX_MESH_VERTICES)")
        return item, count, width, dtype

    def accessor(self, index, where: str, widths=(1, 2, 3, 4), floats: bool = True) -> np.ndarray:
        """(count, width) float64 (or int64 for indices, floats False) values of an accessor:
        normalized integers scaled to [0, 1] or [-1, 1]; sparse substitutions applied."""
        item, count, width, dtype = self.accessor_head(index, where)
        here = f"accessors[{index}]"
        if width not in widths:
            raise MeshFileError(f"{here}: type {item.get('type')} where {where} needs "
                                f"{' or '.join('SCALAR' if w == 1 else f'VEC{w}' for w in widths)}")
        if "bufferView" in item:
            values = self.strided(item, count, width, dtype, here)
        else:
            values = np.zeros((count, width), dtype=dtype)
        if "sparse" in item:
            values = self.sparse(item["sparse"], values, here)
        if not floats:
            if dtype.kind != "u":
                raise MeshFileError(f"{here}: indices must be of an unsigned integer componentType")
            return values.astype(np.int64)
        values = values.astype(np.float64)
        if item.get("normalized") is True and dtype.kind in "iu":
            values = np.maximum(values / np.iinfo(dtype).max, -1.0)
        return values

    def strided(self, item: dict, count: int, width: int, dtype: np.dtype, here: str) -> np.ndarray:
        data, offset, length, stride = self.view(item["bufferView"], here)
        start = _get(item, "byteOffset", int, 0, here)
        element = width * dtype.itemsize
        stride = stride or element
        end = start + stride * (count - 1) + element if count else start
        if start < 0 or end > length:
            raise MeshFileError(f"{here}: {count} elements of {element} bytes every {stride} from byte {start} do "
                                f"not fit its buffer view ({length} bytes)")
        return np.ndarray((count, width), dtype, data, offset + start, (stride, dtype.itemsize)).copy()

    def sparse(self, sparse, values: np.ndarray, here: str) -> np.ndarray:
        if not isinstance(sparse, dict):
            raise MeshFileError(f"{here}.sparse: not an object")
        count = _get(sparse, "count", int, -1, here + ".sparse")
        indices, substitutes = sparse.get("indices"), sparse.get("values")
        if count < 0 or not isinstance(indices, dict) or not isinstance(substitutes, dict):
            raise MeshFileError(f"{here}.sparse: needs count, indices and values")
        kind = _COMPONENTS.get(indices.get("componentType"))
        if kind is None or kind.kind != "u":
            raise MeshFileError(f"{here}.sparse.indices: componentType must be an unsigned integer type")
        at = self.strided(indices, count, 1, kind, here + ".sparse.indices").reshape(-1).astype(np.int64)
        new = self.strided(substitutes, count, values.shape[1], values.dtype, here + ".sparse.values")
        if len(at) and at.max() >= len(values):
            raise MeshFileError(f"{here}.sparse.indices: index {int(at.max())} beyond the {len(values)} elements")
        values = values.copy()
        values[at] = new
        return values

    # --- primitives ----------------------------------------------------------------------------
    def triangle_count(self, primitive: dict, where: str) -> int:
        """Triangles a primitive draws, from its accessors' counts (0 for points and lines)."""
        mode = _get(primitive, "mode", int, _TRIANGLES, where)
        if mode not in (_TRIANGLES, _STRIP, _FAN):
            return 0
        for extension in _get(primitive, "extensions", dict, {}):
            if extension in _UNREADABLE and "POSITION" not in _get(primitive, "attributes", dict, {}):
                raise MeshFileError(f"{where}: needs the extension {extension}, which the renderer cannot read")
        attributes = _get(primitive, "attributes", dict, {}, where)
        if "POSITION" not in attributes:
            raise MeshFileError(f"{where}: has no POSITION attribute")
        source = primitive["indices"] if "indices" in primitive else attributes["POSITION"]
        count = self.accessor_head(source, f"{where}.indices")[1]
        return count // 3 if mode == _TRIANGLES else max(count - 2, 0)

    def part(self, primitive: dict, transform: np.ndarray, where: str, slots: dict) -> dict:
        """One instance of a primitive: its arrays in world space, its faces and its material slot."""
        attributes = primitive["attributes"]
        positions = self.accessor(attributes["POSITION"], f"{where}.attributes.POSITION", (3,))
        count = len(positions)
        if "indices" in primitive:
            indices = self.accessor(primitive["indices"], f"{where}.indices", (1,), floats=False).reshape(-1)
            if len(indices) and (indices.min() < 0 or indices.max() >= count):
                raise MeshFileError(f"{where}.indices: index {int(indices.max())} beyond its {count} vertices")
        else:
            indices = np.arange(count, dtype=np.int64)
        faces = _triangles(indices, primitive.get("mode", _TRIANGLES))
        linear = transform[:3, :3]
        normals = self.attribute(attributes, "NORMAL", where, (3,), count) if "NORMAL" in attributes else None
        # Transforms beyond float64 give inf and NaN, not warnings: the positions are then refused
        # as not finite (mesh_files), and normals that are not are computed instead.
        with np.errstate(all="ignore"):
            positions = positions @ linear.T + transform[:3, 3]
            if np.linalg.det(linear) < 0:
                faces = faces[:, ::-1]               # a mirroring node: the front faces stay in front
            if normals is not None:
                try:
                    normals = normals @ np.linalg.inv(linear)
                except np.linalg.LinAlgError:
                    normals = None                   # a flattening node: normals computed instead
                if normals is not None and not np.isfinite(normals).all():
                    normals = None
        key = self.material_key(primitive, where)
        uvs = None
        texcoord = f"TEXCOORD_{key[2]}"
        if texcoord in attributes:
            uvs = self.attribute(attributes, texcoord, where, (2,), count)
            uvs = np.column_stack([uvs[:, 0], 1.0 - uvs[:, 1]])     # glTF's v runs down the image
        colors = None
        if "COLOR_0" in attributes:
            colors = np.clip(self.attribute(attributes, "COLOR_0", where, (3, 4), count), 0.0, 1.0)
            if colors.shape[1] == 3:
                colors = np.hstack([colors, np.ones((count, 1))])
        return {"positions": positions, "faces": faces, "normals": normals, "uvs": uvs, "colors": colors,
                "slot": slots[key]}

    def attribute(self, attributes: dict, name: str, where: str, widths, count: int) -> np.ndarray:
        values = self.accessor(attributes[name], f"{where}.attributes.{name}", widths)
        if len(values) != count:
            raise MeshFileError(f"{where}.attributes.{name}: {len(values)} values for {count} positions")
        return values

    # --- materials -----------------------------------------------------------------------------
    def material_key(self, primitive: dict, where: str) -> tuple:
        """(material index or None, whether its texture is drawn, the TEXCOORD set it reads): a
        primitive without the texture's coordinates draws its material untextured."""
        index = primitive.get("material")
        if index is None:
            return (None, False, 0)
        materials = self.table("materials")
        if not _is_index(index) or index >= len(materials) or not isinstance(materials[index], dict):
            self.files.warn(f"{self.files.mesh} {where}.material: {_shown_value(index)} is not one of its "
                            f"{len(materials)} materials; drawn with the default material")
            return (None, False, 0)
        reference = _coordinates_reference(materials[index])
        if reference is None:
            return (index, False, 0)
        texcoord = reference.get("texCoord", 0)
        texcoord = texcoord if _is_index(texcoord) else 0
        textured = f"TEXCOORD_{texcoord}" in _get(primitive, "attributes", dict, {})
        return (index, textured, texcoord)

    def material(self, key: tuple):
        """The FileMaterial of a slot (None: the scene's default material), or None with a warning
        where its numbers are out of range."""
        index, textured, _ = key
        if index is None:
            return None
        item = self.table("materials")[index]
        name = f"materials[{index}]"
        pbr = _get(item, "pbrMetallicRoughness", dict, {}, name)
        extensions = _get(item, "extensions", dict, {}, name)
        gloss = extensions.get("KHR_materials_pbrSpecularGlossiness")
        try:
            if "pbrMetallicRoughness" not in item and isinstance(gloss, dict):
                base = _numbers(gloss.get("diffuseFactor", [1, 1, 1, 1]), 4, f"{name} diffuseFactor")
                specular = _numbers(gloss.get("specularFactor", [1, 1, 1]), 3, f"{name} specularFactor")
                roughness = 1.0 - _numbers(gloss.get("glossinessFactor", 1.0), 1, f"{name} glossinessFactor")[0]
            else:
                base = _numbers(pbr.get("baseColorFactor", [1, 1, 1, 1]), 4, f"{name} baseColorFactor")
                metallic = _numbers(pbr.get("metallicFactor", 1.0), 1, f"{name} metallicFactor")[0]
                roughness = _numbers(pbr.get("roughnessFactor", 1.0), 1, f"{name} roughnessFactor")[0]
                specular = [0.04 * (1 - metallic) + b * metallic for b in base[:3]]
            emissive = _numbers(item.get("emissiveFactor", [0, 0, 0]), 3, f"{name} emissiveFactor")
            strength = extensions.get("KHR_materials_emissive_strength")
            if isinstance(strength, dict):
                factor = _numbers(strength.get("emissiveStrength", 1.0), 1, f"{name} emissiveStrength")[0]
                emissive = [e * factor for e in emissive]
        except MeshFileError as problem:
            self.files.warn(f"{self.files.mesh} {problem}; drawn with the default material")
            return None
        # The Blinn-Phong exponent of the same highlight width; roughness below 0.001 counts as 0.001.
        shininess = min(max(2.0 / max(roughness, 1e-3) ** 4 - 2.0, 0.0), EXPONENT_MAX)
        opaque = item.get("alphaMode", "OPAQUE") == "OPAQUE"
        texture = self.texture(item, index) if textured and _texture_reference(item) is not None else None
        base_texture = texture
        if texture is not None and opaque and texture.translucent:
            rgba = texture.rgba.copy()
            rgba[..., 3] = 255                      # OPAQUE: the texture's alpha is not used
            texture = geometry.Texture(rgba)
        try:
            pbr = self.pbr_material(item, index, base, emissive, roughness, base_texture,
                                    textured, isinstance(gloss, dict) and "pbrMetallicRoughness" not in item)
            return geometry.FileMaterial(ambient=base[:3], diffuse=base[:3], specular=specular, emissive=emissive,
                                         shininess=shininess, alpha=1.0 if opaque else base[3], texture=texture,
                                         pbr=pbr)
        except (SceneError, MeshFileError) as error:
            self.files.warn(f"{self.files.mesh} {name} {error}; drawn with the default material")
            return None

    def pbr_material(self, item: dict, index: int, base, emissive, roughness, texture, textured: bool,
                     gloss: bool) -> geometry.FilePbrMaterial:
        """The material as glTF defines it (model = "pbr"): its factors, alpha mode, double-sidedness,
        textures (where the primitive has the coordinates) and KHR_materials_unlit. A specular-
        glossiness material (KHR_materials_pbrSpecularGlossiness) is taken as a dielectric of its
        diffuse colour, roughness 1 - glossiness, and no other textures."""
        name = f"materials[{index}]"
        pbr = _get(item, "pbrMetallicRoughness", dict, {}, name)
        metallic = 0.0 if gloss else _numbers(pbr.get("metallicFactor", 1.0), 1, f"{name} metallicFactor")[0]
        mode = item.get("alphaMode", "OPAQUE")
        mode = mode.lower() if isinstance(mode, str) and mode.lower() in geometry.FilePbrMaterial.ALPHA_MODES else "opaque"
        cutoff = _numbers(item.get("alphaCutoff", 0.5), 1, f"{name} alphaCutoff")[0]
        extensions = _get(item, "extensions", dict, {}, name)
        textures = {}
        if textured and not gloss:
            occlusion = item.get("occlusionTexture")
            for key, reference in (("metallic_roughness_texture", pbr.get("metallicRoughnessTexture")),
                                   ("occlusion_texture", occlusion), ("emissive_texture", item.get("emissiveTexture"))):
                if isinstance(reference, dict):
                    textures[key] = self.texture_of(reference, index)
            strength = occlusion.get("strength", 1.0) if isinstance(occlusion, dict) else 1.0
            textures["occlusion_strength"] = _numbers(strength, 1, f"{name} occlusionTexture.strength")[0]
            normal = item.get("normalTexture")
            if isinstance(normal, dict):
                textures["normal_texture"] = self.texture_of(normal, index)
                textures["normal_scale"] = _numbers(normal.get("scale", 1.0), 1, f"{name} normalTexture.scale")[0]
        return geometry.FilePbrMaterial(base_color=base, metallic=metallic, roughness=roughness, emissive=emissive,
                                        alpha_mode=mode, alpha_cutoff=cutoff,
                                        double_sided=item.get("doubleSided", False) is True,
                                        base_color_texture=texture, unlit="KHR_materials_unlit" in extensions,
                                        **textures)

    def texture(self, item: dict, index: int):
        """The Texture of a material's base colour (or diffuse) texture, or None with a warning."""
        return self.texture_of(_texture_reference(item), index)

    def texture_of(self, reference: dict, index: int):
        """The Texture a material's texture reference names, or None with a warning."""
        what = f"materials[{index}] is drawn untextured"
        textures = self.table("textures")
        number = reference.get("index")
        if not _is_index(number) or number >= len(textures) or not isinstance(textures[number], dict):
            self.files.warn(f"{self.files.mesh} materials[{index}] texture {_shown_value(number)} is not one of its "
                            f"{len(textures)} textures; {what}")
            return None
        source = textures[number].get("source")
        images = self.table("images")
        if not _is_index(source) or source >= len(images) or not isinstance(images[source], dict):
            self.files.warn(f"{self.files.mesh} textures[{number}].source {_shown_value(source)} is not one of its "
                            f"{len(images)} images; {what}")
            return None
        image = images[source]
        if isinstance(image.get("uri"), str) and not image["uri"].startswith("data:"):
            if "://" in image["uri"]:
                self.files.warn(f"{self.files.mesh} {refers(image['uri'], 'a URL, not a file')}; {what}")
                return None
            return self.files.texture(unquote(image["uri"]), what=what)
        try:
            if "uri" in image:
                data = self.uri_bytes(image["uri"], f"images[{source}]", "image")
            else:
                data, offset, length, _ = self.view(image.get("bufferView"), f"images[{source}]")
                data = data[offset:offset + length]
        except MeshFileError as problem:
            self.files.warn(f"{self.files.mesh} images[{source}]: {problem}; {what}")
            return None
        return self.files.image(data, f"images[{source}]", what, key=("image", source))


def _coordinates_reference(material: dict) -> dict | None:
    """The base colour's texture reference, else the first of the other PBR textures': the one
    whose TEXCOORD set all the material's textures are read with."""
    reference = _texture_reference(material)
    pbr = material.get("pbrMetallicRoughness")
    others = [pbr.get("metallicRoughnessTexture") if isinstance(pbr, dict) else None,
              material.get("occlusionTexture"), material.get("emissiveTexture"), material.get("normalTexture")]
    for other in others:
        if reference is None and isinstance(other, dict):
            reference = other
    return reference


def _texture_reference(material: dict) -> dict | None:
    pbr = material.get("pbrMetallicRoughness")
    reference = pbr.get("baseColorTexture") if isinstance(pbr, dict) else None
    gloss = material.get("extensions", {}).get("KHR_materials_pbrSpecularGlossiness") \
        if isinstance(material.get("extensions"), dict) else None
    if reference is None and isinstance(gloss, dict):
        reference = gloss.get("diffuseTexture")
    return reference if isinstance(reference, dict) else None


def _triangles(indices: np.ndarray, mode: int) -> np.ndarray:
    """(T, 3) int64 of a primitive's indices in its mode: lists, strips (every other triangle
    turned to keep the winding) or fans."""
    if mode == _TRIANGLES:
        return indices[:len(indices) // 3 * 3].reshape(-1, 3)
    count = max(len(indices) - 2, 0)
    k = np.arange(count)
    if mode == _STRIP:
        odd = k % 2 == 1
        first, second = np.where(odd, k + 1, k), np.where(odd, k, k + 1)
        return np.stack([indices[first], indices[second], indices[k + 2]], axis=1)
    return np.stack([np.full(count, indices[0] if len(indices) else 0), indices[k + 1], indices[k + 2]], axis=1)


def _joined(pieces: list[dict], materials: list) -> dict:
    """One mesh of the parts: normals only if every part has them, colours white and texture
    coordinates zero where a part has none, one group per material slot."""
    offsets = np.cumsum([0] + [len(p["positions"]) for p in pieces[:-1]])
    result = {"positions": np.concatenate([p["positions"] for p in pieces]),
              "faces": np.concatenate([p["faces"] + o for p, o in zip(pieces, offsets)])}
    if all(p["normals"] is not None for p in pieces):
        result["normals"] = np.concatenate([p["normals"] for p in pieces])
    for name, width, fill in (("uvs", 2, 0.0), ("colors", 4, 1.0)):
        if any(p[name] is not None for p in pieces):
            result[name] = np.concatenate([p[name] if p[name] is not None else
                                           np.full((len(p["positions"]), width), fill) for p in pieces])
    if any(m is not None for m in materials):
        result["groups"] = np.concatenate([np.full(len(p["faces"]), p["slot"], dtype=np.int64) for p in pieces])
        result["materials"] = tuple(materials)
    return result


def _local(node: dict, where: str) -> np.ndarray:
    """A node's (4, 4) local transform: its matrix (column-major) or T @ R @ S."""
    if "matrix" in node:
        return np.array(_numbers(node["matrix"], 16, f"{where}.matrix"), dtype=np.float64).reshape(4, 4).T
    matrix = np.eye(4)
    if "scale" in node:
        matrix = np.diag([*_numbers(node["scale"], 3, f"{where}.scale"), 1.0])
    if "rotation" in node:
        x, y, z, w = _numbers(node["rotation"], 4, f"{where}.rotation")
        length = math.sqrt(x * x + y * y + z * z + w * w)
        if not length:
            raise MeshFileError(f"{where}.rotation: a zero quaternion")
        x, y, z, w = x / length, y / length, z / length, w / length
        rotation = np.eye(4)
        rotation[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
        matrix = rotation @ matrix
    if "translation" in node:
        translation = np.eye(4)
        translation[:3, 3] = _numbers(node["translation"], 3, f"{where}.translation")
        matrix = translation @ matrix
    return matrix


def _ancestor(index: int, parent, parent_of: dict) -> bool:
    """Whether `index` is among the ancestors of `parent` (walking up parent_of)."""
    seen = set()
    while parent is not None and parent not in seen:
        if parent == index:
            return True
        seen.add(parent)
        parent = parent_of.get(parent)
    return False


def _is_index(value) -> bool:
    return type(value) is int and value >= 0


def _shown_value(value) -> str:
    return f"{value:.6g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else \
        ("none" if value is None else f"a {type(value).__name__}")


def _get(item: dict, key: str, kind: type, default, where: str = ""):
    """item[key] if it is of `kind` (int: not bool), the default if absent; else MeshFileError."""
    value = item.get(key, default) if isinstance(item, dict) else default
    if value is default:
        return value
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise MeshFileError(f"{where + '.' if where else ''}{key}: expected {'an integer' if kind is int else f'a {kind.__name__}'}, "
                            f"got {_shown_value(value)}")
    return value


def _numbers(value, count: int, where: str) -> list[float]:
    """`count` finite numbers (one number for count 1), else MeshFileError."""
    items = value if isinstance(value, list) else [value]
    if len(items) != count or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                      for v in items):
        raise MeshFileError(f"{where}: expected {count} finite number{'s' if count > 1 else ''}")
    return [float(v) for v in items]

"""The outputs a frame can carry, each declared once: its array, where the GPU leaves it and how
the reference makes it. `render(..., outputs=("color", "normal"))` names them; a backend fills
exactly those, on the GPU from one draw into several attachments. Adding one is a declaration
here plus its GPU writer (an `out` in shaders/mesh.frag behind `define`) and its reference
producer (reference.py `_PRODUCERS`); gl.py allocates, clears, resolves and reads it from this line.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable


@dataclass(frozen=True)
class Output:
    """One output a frame can carry: its array, where the GPU leaves it, how it is read back."""
    name: str
    dtype: str           # NumPy dtype of the Frame array
    components: int      # 1: an (H, W) array; more: (H, W, components)
    source: str          # GPU: "color" (attachment 0, RGBA8), "depth" (the depth attachment),
                         #   "attachment" (a colour attachment of its own), "derived" (from depth)
    read_dtype: str      # GPU: ModernGL's read-back type ("f1": normalized 8-bit, "f4", "i4")
    description: str     # what the array holds, for docs and errors
    storage: tuple[str, int] | None = None   # "attachment": ModernGL (dtype, components) of its storage
    define: str | None = None    # "attachment": the shader define that enables its `out`; its value
                                 #   is the fragment output location (= colour attachment index)
    clear: float = 0.0           # "attachment": the value every component is cleared to (background)

    @property
    def integer(self) -> bool:
        return self.read_dtype.startswith(("i", "u"))


OUTPUTS: dict[str, Output] = {output.name: output for output in (
    Output("color", "uint8", 4, "color", "f1", "RGBA, 8 bits a channel, row 0 at the top"),
    Output("depth", "float32", 1, "depth", "f4",
           "window depth in [0, 1] as the GPU reads it back (reverse-Z: 1 at near, 0 at far; perspective "
           "n (f - z) / ((f - n) z) at distance z along the view axis, n / z for an infinite far plane)"),
    Output("linear_depth", "float32", 1, "derived", "f4",
           "distance along the view axis (eye-space -z), from the depth buffer and the projection; inf on background"),
    Output("normal", "float32", 3, "attachment", "f4",
           "world-space unit normal of the visible surface as shaded; 0 on background",
           storage=("f4", 4), define="OUT_NORMAL"),
    Output("object_id", "int32", 1, "attachment", "i4",
           "k + 1 where scene.objects[k] is visible, 0 on background",
           storage=("i4", 1), define="OUT_OBJECT_ID"),
)}

DEFAULT_OUTPUTS = ("color",)


def resolve(outputs: Iterable[str] | str | None) -> tuple[str, ...]:
    """The outputs asked for, validated, in declaration order; "color" is always made (the frame's
    image). None means DEFAULT_OUTPUTS."""
    if outputs is None or outputs is DEFAULT_OUTPUTS:
        return DEFAULT_OUTPUTS
    names = (outputs,) if isinstance(outputs, str) else tuple(outputs)
    for name in names:
        if not isinstance(name, str) or name not in OUTPUTS:
            raise ValueError(f"outputs: unknown output {name!r} (known: {', '.join(OUTPUTS)})")
    return tuple(name for name in OUTPUTS if name in names or name == "color")


def attachments(names: Iterable[str]) -> tuple[Output, ...]:
    """The outputs among `names` with a colour attachment of their own, in declaration order:
    the i-th is colour attachment (and fragment output location) i + 1."""
    return tuple(OUTPUTS[name] for name in OUTPUTS if name in names and OUTPUTS[name].source == "attachment")


def shader_defines(names: Iterable[str]) -> dict[str, int]:
    """{define: location} for the outputs' shader `out`s; empty for colour (and depth) only, so
    such a frame compiles exactly the shaders it always did."""
    return {output.define: location for location, output in enumerate(attachments(names), start=1)}


def needs_depth(names: Iterable[str]) -> bool:
    """Whether the depth buffer must be read back: for "depth" itself or an output derived from it."""
    return any(OUTPUTS[name].source in ("depth", "derived") for name in names)

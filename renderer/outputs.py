"""The outputs a frame can carry, each declared once: its array, where the GPU leaves it and how
the reference makes it. `render(..., outputs=("color", "depth"))` names them; a backend fills
exactly those. Adding one is a declaration here plus its GPU reader and its reference producer
(gl.py `_read_output`, reference.py `_PRODUCERS`)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable


@dataclass(frozen=True)
class Output:
    name: str
    dtype: str           # NumPy dtype of the Frame array (and of the GPU read-back)
    components: int      # 1: an (H, W) array; more: (H, W, components)
    attachment: int      # GPU: the colour attachment index it is read from; -1 the depth attachment
    read_dtype: str      # GPU: ModernGL's read-back type ("f1": normalized 8-bit, "f4": float32)
    description: str     # what the array holds, for docs and errors


OUTPUTS: dict[str, Output] = {output.name: output for output in (
    Output("color", "uint8", 4, 0, "f1", "RGBA, 8 bits a channel, row 0 at the top"),
    Output("depth", "float32", 1, -1, "f4", "window depth in [0, 1] (n/z for reverse-Z), as the GPU reads it back"),
)}

DEFAULT_OUTPUTS = ("color",)


def resolve(outputs: Iterable[str] | str | None) -> tuple[str, ...]:
    """The outputs asked for, validated, in declaration order; "color" is always made (the frame's
    image). None means DEFAULT_OUTPUTS."""
    if outputs is None:
        return DEFAULT_OUTPUTS
    names = (outputs,) if isinstance(outputs, str) else tuple(outputs)
    for name in names:
        if name not in OUTPUTS:
            raise ValueError(f"outputs: unknown output {name!r} (known: {', '.join(OUTPUTS)})")
    return tuple(name for name in OUTPUTS if name in names or name == "color")

"""The GL work a block of code asks ModernGL for, counted by name: each call of a ModernGL object's
method and each property it sets ("Buffer.write", "Context.enable", "Framebuffer.depth_mask = ",
...), and each call of the raw GL functions a GLBackend resolved itself ("raw GL clip_control",
...) where its `_raw` table is given. ModernGL's own bookkeeping (Program.get) is not GL work.

For diagnostics (the benchmark's GL calls per frame, the tests' budgets): ModernGL's classes are
patched inside the block only, on every thread alike.
"""
from __future__ import annotations

import contextlib
from collections import Counter


@contextlib.contextmanager
def counted_gl_calls(raw=None):
    """`with counted_gl_calls() as counts:` a Counter of the GL calls made inside the block."""
    import _moderngl
    import moderngl

    counts: Counter = Counter()
    restore = []

    def counting(name, function):
        def wrapper(*args, **kwargs):
            counts[name] += 1
            return function(*args, **kwargs)
        return wrapper

    def patch(owner, name, value):
        restore.append((owner, name, getattr(owner, "__dict__", {}).get(name, getattr(owner, name))))
        setattr(owner, name, value)

    for cls in (moderngl.Context, moderngl.Buffer, moderngl.Framebuffer, moderngl.VertexArray, moderngl.Texture,
                moderngl.Program, moderngl.Renderbuffer, _moderngl.Uniform, _moderngl.UniformBlock):
        for name, attribute in list(vars(cls).items()):
            if name.startswith("_") or name == "get":
                continue
            if isinstance(attribute, property) and attribute.fset is not None:
                patch(cls, name, property(attribute.fget, counting(f"{cls.__name__}.{name} = ", attribute.fset)))
            elif callable(attribute) and not isinstance(attribute, (type, property)):
                patch(cls, name, counting(f"{cls.__name__}.{name}", attribute))
    for name, function in list(vars(raw).items()) if raw is not None else ():
        if function is not None and not name.startswith("_"):
            patch(raw, name, counting(f"raw GL {name}", function))
    try:
        yield counts
    finally:
        for owner, name, value in reversed(restore):
            setattr(owner, name, value)

"""Randomly broken copies of the shipped scenes: exit 2 with one short line naming the field.

Hypothesis mutates one value, key or type of scenes/teapot.toml or scenes/teapots.toml,
writes the TOML, and runs `renderer render` in-process. A mutation that happens to be
valid must render (exit 0) and agree with the reference (`renderer check`); any other must exit 2 with exactly one line of at most 300
characters on stderr that names the field, no traceback, and nothing written.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import re
import sys
import tempfile
import tomllib
from pathlib import Path

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from renderer.cli import MESSAGE_LIMIT, main
from renderer.resources import scenes_dir

EXAMPLES = 150
SHIPPED = {name: tomllib.loads((scenes_dir() / name).read_text(encoding="utf-8"))
           for name in ("teapot.toml", "teapots.toml")}
# Segment counts are varied in type only: a valid count up to the limits (tests/test_limits.py)
# can ask for millions of triangles, seconds of work for each example's GPU and reference
# render. Tolerances are varied in size too: an extreme one is refused from the numbers.
SIZE_KEYS = ("subdivisions", "segments")


FIELD_PATH = re.compile(r"(background|ambient|lighting|camera|lights|materials|objects)\b|unknown key ")
MATERIAL_REFERENCE = re.compile(r"objects\[\d+\]\.material: unknown material ")


# ------------------------------------------------------------------ a TOML writer (inline form)

def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)            # TOML basic strings share JSON's escapes
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def toml_document(scene: dict) -> str:
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 20_000))          # NESTED_400 is written recursively
    try:
        return "".join(f"{json.dumps(key)} = {toml_value(value)}\n" for key, value in scene.items())
    finally:
        sys.setrecursionlimit(limit)


# ------------------------------------------------------------------ where and how to mutate

def locations(node, path=()):
    """Every (path) to a value inside the scene: table entries and array items."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield path + (key,)
            yield from locations(value, path + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield path + (index,)
            yield from locations(value, path + (index,))


def field_names(path) -> set[str]:
    """What a message about a mutation at `path` may call it: its table path or its key."""
    table, names = "", set()
    for step in path[:-1]:
        table = f"{table}[{step}]" if isinstance(step, int) else (f"{table}.{step}" if table else step)
        names.add(table)
    names.add(str(path[-1]) if not isinstance(path[-1], int) else table or str(path[-1]))
    return {n for n in names if n}


NESTED_400 = 1.0
for _ in range(400):
    NESTED_400 = [NESTED_400]
finite = st.floats(allow_nan=False, allow_infinity=False)
extreme = st.sampled_from([0.0, -0.0, -1.0, 1e39, -1e39, 1e300, 1e-300, 1e-170, 5e-324, 1e16,
                           math.inf, -math.inf, math.nan, 2.0 ** 63, 181.0, 1e6 + 1])
numbers = st.one_of(finite, extreme, st.integers(-2 ** 70, 2 ** 70))
# Values that broke the command before (issue 9): drawn often, not left to chance.
SPECIALS = ["x" * 100_000, "é" * 500, "\x00", "a\x00b.obj", "~no_such_user_of_renderer/a.obj", NESTED_400, [[[[[[[[[[1.0]]]]]]]]]],
            {"a": {"b": {"c": {"d": [1.0]}}}}, 1e39, -1e39, 1e300, 1e-300, 2 ** 63, "nope.bpt", "x.obj"]
leaves = st.one_of(numbers, st.booleans(), st.text(max_size=30),
                   st.sampled_from(["teapot", "cube", "sphere", "spot", "directional", "camera",
                                    "default", "ortho", "phong", "blinn", "world"]))
values = st.recursive(leaves, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                      st.dictionaries(st.text(max_size=8), inner,
                                                                      max_size=3)), max_leaves=12)
vectors = st.lists(st.one_of(numbers, extreme), min_size=0, max_size=5)


@st.composite
def mutations(draw):
    name = draw(st.sampled_from(sorted(SHIPPED)))
    scene = json.loads(json.dumps(SHIPPED[name]))            # a deep copy
    path = draw(st.sampled_from(list(locations(scene))))
    parent = scene
    for step in path[:-1]:
        parent = parent[step]
    last = path[-1]
    kinds = ["replace", "special", "vector"] + (["delete", "rename", "add"] if isinstance(parent, dict) else [])
    kind = draw(st.sampled_from(kinds))
    names = field_names(path)
    if kind in ("replace", "special", "vector"):
        old = parent[last]
        if kind == "special":
            value = draw(st.sampled_from(SPECIALS))
        elif kind == "vector" and isinstance(old, list) and old and all(isinstance(x, float) for x in old):
            value = list(old)                                # one component made extreme
            value[draw(st.integers(0, len(old) - 1))] = draw(extreme)
        else:
            value = draw(values if kind == "replace" else vectors)
        if last in SIZE_KEYS and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = str(value)                               # see SIZE_KEYS
        parent[last] = value
    elif kind == "delete":
        del parent[last]
    elif kind == "rename":
        new = draw(st.text(min_size=1, max_size=12).filter(lambda k: k not in parent))
        parent[new] = parent.pop(last)
        names.add(new[:40])
    else:
        new = draw(st.text(min_size=1, max_size=12).filter(lambda k: k not in parent))
        parent[new] = draw(values)
        names.add(new[:40])
    return name, kind, path, names, scene


def _printable(names: set[str]) -> set[str]:
    # The message shows keys by repr when they hold odd characters; compare what survives.
    return {json.dumps(n)[1:-1] if any(not c.isprintable() for c in n) else n for n in names}


def pinned(name: str, path: tuple, value):
    """The mutation that sets `path` in shipped scene `name` to `value` (an @example)."""
    scene = json.loads(json.dumps(SHIPPED[name]))
    parent = scene
    for step in path[:-1]:
        parent = parent[step]
    parent[path[-1]] = value
    return name, "replace", path, field_names(path), scene


# The defects issue 9 found, always among the examples (the random ones may miss them).
PINNED = [
    pinned("teapot.toml", ("background",), NESTED_400),
    pinned("teapot.toml", ("lighting",), "x" * 100_000),
    pinned("teapot.toml", ("materials", "porcelain", "diffuse"), [1e39, 0.2, 0.2]),
    pinned("teapots.toml", ("objects", 2, "bezier"), "a\x00b.bpt"),
    pinned("teapots.toml", ("objects", 4, "scale"), [1.0, 1e-200, 1.0]),
    pinned("teapots.toml", ("lights", 0, "position"), [0.0, 0.0, 1e39]),
]


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutation=mutations())
@example(mutation=PINNED[0])
@example(mutation=PINNED[1])
@example(mutation=PINNED[2])
@example(mutation=PINNED[3])
@example(mutation=PINNED[4])
@example(mutation=PINNED[5])
def test_mutated_shipped_scene_is_rendered_or_rejected_in_one_line(mutation):
    name, kind, path, names, scene = mutation
    with tempfile.TemporaryDirectory() as tmp:
        scene_file = Path(tmp) / name
        scene_file.write_text(toml_document(scene), encoding="utf-8")
        out_dir = Path(tmp) / "out"
        out_dir.mkdir()
        out = out_dir / "image.png"
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = main(["render", str(scene_file), "-o", str(out), "--width", "16", "--height", "12"])
        err = stderr.getvalue()
        where = f"{kind} at {path}"
        if code == 0:
            assert [p.name for p in out_dir.iterdir()] == ["image.png"], where
            # Accepted means right: the GPU frame agrees with the float64 reference (a colour
            # beyond float32, say, would be inf on the GPU only).
            with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
                checked = main(["check", str(scene_file), "--width", "16", "--height", "12"])
            assert checked == 0, (where, stdout.getvalue()[-2000:], stderr.getvalue())
            return
        assert code == 2, (where, err)
        assert "Traceback" not in err, (where, err)
        lines = err.splitlines()
        assert len(lines) == 1, (where, err)
        assert len(lines[0]) <= MESSAGE_LIMIT, (where, lines[0])
        assert stdout.getvalue() == "", where
        assert list(out_dir.iterdir()) == [], where               # nothing written, no temporary
        body = lines[0].removeprefix("renderer render: error: ").removeprefix(f"{scene_file}: ")
        if body.startswith("TOML syntax error"):
            return                                                 # a key or string TOML refuses
        assert FIELD_PATH.match(body), (where, body)               # starts with a field path
        shown = _printable(names) | names
        # It names the mutated field, or the reference a removed material broke.
        assert any(n in body for n in shown) or MATERIAL_REFERENCE.match(body), (where, sorted(shown), body)

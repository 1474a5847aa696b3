"""Property-based tests (hypothesis) of the readers of user files: random USD stages (valid and invalid metadata,
transforms, points, faces, UVs and pins) given to the cloth and the collider readers, random scene tables, and
random damage to a sweep's result files. Whatever the input, the reader returns something valid or raises the
documented error (``ValueError`` / ``SceneError``) with a message naming the file -- never an ``IndexError``,
``ZeroDivisionError``, ``TypeError``, a NumPy warning or a result that cannot be used."""

import json
import math
import re
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from warpnet.cloth.mesh_collider import MeshCollider
from warpnet.cloth.mesh_io import from_mesh
from warpnet.scenes import SceneError, load_scene
from warpnet.sweep_summary import read_result, seal

F32 = float(np.finfo(np.float32).max)
PROPS = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
DEEP = re.compile(r"\b(IndexError|ZeroDivisionError|TypeError|KeyError|AttributeError|LinAlgError|OverflowError)\b")
"""A parser error that escaped as a generic one (``cannot read as a USD file: IndexError: ...``) is no clear error."""

# -- USD stages ---------------------------------------------------------------------------------------------------
number = st.one_of(
    st.sampled_from(["0", "1", "-1", "0.5", "2", "inf", "-inf", "nan", "1e25", "1e-30", "3e38"]),
    st.integers(-3, 3).map(str),
)
vec3 = st.tuples(number, number, number).map(lambda v: f"({', '.join(v)})")
interp = st.sampled_from(["vertex", "faceVarying", "uniform", "constant", "varying", "sideways"])


def part(draw, valid, broken):
    """A valid value three times in four, else a broken one (so that many stages get through to the end)."""
    return draw(st.sampled_from(valid) if draw(st.integers(0, 3)) else st.sampled_from(broken))


@st.composite
def usd_stage(draw) -> tuple[str, bool]:
    """(usda text, whether it carries a pins primvar): a mesh under an Xform, each part valid or broken."""
    meta = []
    for key, valid, broken in (
        ("metersPerUnit", ["1", "0.01", "2.5"], ["0", "-1", "nan", "1e30"]),
        ("timeCodesPerSecond", ["24", "60"], ["0", "-5", "nan"]),
        ("upAxis", ['"Y"', '"Z"'], ['"X"']),
        ("startTimeCode", ["0", "1"], ["inf"]),
    ):
        if draw(st.booleans()):
            meta.append(f"{key} = {part(draw, valid, broken)}")
    n = draw(st.integers(0, 6))
    regular = draw(st.integers(0, 2)) > 0  # a well-formed quad (two in three) or random points and faces
    if regular:
        pts = ["(0,0,0)", "(1,0,0)", "(1,1,0)", "(0,1,0)"]
        counts, indices = [4], [0, 1, 2, 3]
    else:
        pts = draw(st.lists(vec3, min_size=n, max_size=n))
        counts = draw(st.lists(st.integers(-1, 5), max_size=4))
        indices = draw(st.lists(st.integers(-1, 7), max_size=12))
    xform = ""
    if draw(st.booleans()):
        s = part(draw, ["(1, 1, 1)", "(2, 2, 2)", "(-1, 1, 1)", "(0.5, 1, 3)"], [draw(vec3)])
        if draw(st.booleans()):
            xform = f"float3 xformOp:scale.timeSamples = {{ 0: (1, 1, 1), {draw(st.integers(1, 5))}: {s} }}"
        else:
            xform = f"float3 xformOp:scale = {s}"
        xform += '\n    uniform token[] xformOpOrder = ["xformOp:scale"]'
    extra = []
    if draw(st.booleans()) and draw(st.booleans()):  # UVs as a DCC writes them: one per point
        extra.append('texCoord2f[] primvars:st = [(0, 0), (1, 0), (1, 1), (0, 1)] (interpolation = "vertex")')
    elif draw(st.booleans()):
        k = draw(st.integers(0, 6))
        uv = draw(st.lists(st.tuples(number, number).map(lambda v: f"({v[0]}, {v[1]})"), min_size=k, max_size=k))
        extra.append(f'texCoord2f[] primvars:st = [{", ".join(uv)}] (interpolation = "{draw(interp)}")')
        if draw(st.booleans()):
            extra.append(f"int[] primvars:st:indices = {draw(st.lists(st.integers(-1, 7), max_size=8))}")
    pins = draw(st.booleans())
    if pins and draw(st.booleans()):  # a valid pins primvar: one number per point
        vals = draw(st.lists(st.sampled_from(["0", "1", "0.5", "-1"]), min_size=4, max_size=4))
        extra.append(f'float[] primvars:pin = [{", ".join(vals)}] (interpolation = "vertex")')
    elif pins:
        kind = draw(st.sampled_from(["float", "int", "bool", "string", "float3"]))
        k = draw(st.integers(0, 6))
        cell = {"float": number, "int": st.integers(-2, 2).map(str), "bool": st.sampled_from(["true", "false"])}
        cell.update({"string": st.just('"a"'), "float3": vec3})
        vals = draw(st.lists(cell[kind], min_size=k, max_size=k))
        extra.append(f'{kind}[] primvars:pin = [{", ".join(vals)}] (interpolation = "{draw(interp)}")')
    text = (
        f'#usda 1.0\n(\n    {chr(10).join(meta)}\n)\n\ndef Xform "W"\n{{\n    {xform}\n    def Mesh "M"\n    {{\n'
        f"        point3f[] points = [{', '.join(pts)}]\n        int[] faceVertexCounts = {counts}\n"
        f"        int[] faceVertexIndices = {indices}\n        {chr(10).join(extra)}\n    }}\n}}\n"
    )
    return text, pins


def _clear(exc: BaseException, path) -> bool:
    return isinstance(exc, ValueError) and str(exc).startswith(str(path)) and not DEEP.search(str(exc))


@PROPS
@given(usd_stage())
def test_usd_cloth_reader_returns_a_valid_cloth_or_names_the_file(tmp_path, case):
    text, pins = case
    path = tmp_path / "s.usda"
    path.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # an overflow or a nan made along the way
        try:
            net = from_mesh(path, pin_primvar="pin" if pins else None)
        except Exception as exc:  # noqa: BLE001  (the property is what it raises)
            assert _clear(exc, path), f"{type(exc).__name__}: {exc}"
            return
    x = net.positions
    assert np.isfinite(x).all() and np.abs(x).max() <= math.sqrt(F32)
    assert net.node_count >= 3 and (net.edges < net.node_count).all()
    if pins:
        assert ((net.meta["pinned"] >= 0) & (net.meta["pinned"] < net.node_count)).all()
    uv = net.meta["sources"][0].uv
    if uv is not None:
        values, idx, _ = uv
        assert np.isfinite(values).all() and (idx is None or ((idx >= 0) & (idx < len(values))).all())


@PROPS
@given(usd_stage())
def test_usd_collider_reader_returns_a_valid_collider_or_names_the_file(tmp_path, case):
    path = tmp_path / "c.usda"
    path.write_text(case[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            c = MeshCollider.from_file(path)
        except Exception as exc:  # noqa: BLE001
            assert _clear(exc, path), f"{type(exc).__name__}: {exc}"
            return
    assert np.isfinite(c.points).all() and np.isfinite(c.times).all() and (np.diff(c.times) > 0).all()
    assert len(c.triangles) and ((c.triangles >= 0) & (c.triangles < c.points.shape[1])).all()


# -- scene tables -------------------------------------------------------------------------------------------------
SCENE = "[network]\nnx = 3\nny = 3\nsize = [0.1, 0.1]\n\n[material]\nareal_density = 0.2\nstretch_stiffness = 100.0\n"
KEYS = {
    "scene": ["name", "gravity", "description"],
    "network": ["builder", "nx", "ny", "size", "origin", "orientation", "shear", "mesh", "scale"],
    "material": ["areal_density", "stretch_stiffness", "bending_stiffness", "young_modulus", "thickness", "poisson"],
    "pins": ["edge", "corners", "nodes", "box", "primvar"],
    "integrator": ["dt", "substeps", "safety", "damping"],
    "run": ["duration", "fps"],
    "wind": ["velocity", "gust", "air_density"],
    "self_contact": ["enabled", "thickness", "stiffness"],
    "output": ["usd", "mesh", "edges", "color_by", "color_range", "override"],
    "collision": ["thickness", "passes"],
    "bogus": ["x"],
}
toml_scalar = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, 2, 3, -1, 0.5, 1e39, 1e-46, True, False]),
    st.sampled_from(["", "top", "auto", "grid", "mesh", "xy", "x.usd", "../x.usd", "plate", "tension", "linear"]),
    st.text(max_size=4),
)
toml_value = st.recursive(
    toml_scalar,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["a", "min", "type"]), inner)),
    max_leaves=6,
)


@st.composite
def scene_tables(draw) -> dict:
    out = {}
    for table in draw(st.lists(st.sampled_from(sorted(KEYS)), max_size=3, unique=True)):
        out[table] = draw(st.dictionaries(st.sampled_from(KEYS[table]), toml_value, max_size=3))
    if draw(st.booleans()):
        out["colliders"] = draw(
            st.lists(
                st.dictionaries(st.sampled_from(["type", "center", "radius", "normal", "path"]), toml_value),
                max_size=2,
            )
        )
    if draw(st.booleans()):  # a dotted override, as --set gives
        out[draw(st.sampled_from(["material.areal_density", "colliders.0.radius", "run.fps.x", "network.nx"]))] = draw(
            toml_value
        )
    return out


@PROPS
@given(scene_tables())
def test_random_scene_tables_give_a_scene_or_a_scene_error(tmp_path, tables):
    path = tmp_path / "scene.toml"
    path.write_text(SCENE)
    try:
        scene = load_scene(path, tables)
    except SceneError:
        return
    except Exception as exc:  # noqa: BLE001
        pytest.fail(f"{type(exc).__name__}: {exc} (tables {tables!r})")
    assert scene.frames >= 1
    assert scene.material.areal_density > 0 and math.isfinite(scene.material.areal_density)


# -- a sweep's result files ---------------------------------------------------------------------------------------
GOOD = dict(scene_sha256=None, params={"dt": 1e-4, "segments": 6}, status="ok", figures={"y_min": -0.2}, error=None)
json_value = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=False), st.text(max_size=4)),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=3), inner, max_size=3)),
    max_leaves=5,
)


@PROPS
@given(
    st.dictionaries(
        st.sampled_from(["schema", "params", "status", "figures", "error", "wall_s", "sha256", "extra"]), json_value
    ),
    st.one_of(st.none(), st.integers(0, 400)),
)
def test_result_file_is_trusted_exactly_when_untouched(tmp_path, changes, cut):
    text = seal({**GOOD, "wall_s": 1.5, "host": "h"})
    original = json.loads(text)
    edited = {**original, **changes}
    full = json.dumps(edited, indent=1)
    data = full if cut is None else full[:cut]
    path = tmp_path / "result.json"
    path.write_text(data)
    rec, why = read_result(path, None)
    untouched = edited == original and data == full
    if untouched:
        assert why is None and rec == original
    else:
        assert rec is None and isinstance(why, str) and why

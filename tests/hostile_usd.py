"""Hostile USD stages: primvars (pins, UVs), stage metadata, transforms, and the mesh colliders' faces."""

from __future__ import annotations

import numpy as np
from hostile_core import Err, Ok, V, add, from_mesh, write

G = "USD stages and colliders"
QUAD = dict(points="[(0,0,0), (1,0,0), (1,1,0), (0,1,0)]", counts="[4]", indices="[0, 1, 2, 3]")


def stage(meta: str = "", xform: str = "", extra: str = "", **mesh) -> str:
    """A stage with the Mesh /W/M (a unit quad unless ``points``, ``counts``, ``indices`` say otherwise) under the
    Xform /W (``xform``: its ops), ``meta`` as stage metadata and ``extra`` as more attributes of the mesh."""
    m = {**QUAD, **mesh}
    return (
        f'#usda 1.0\n(\n    {meta}\n)\n\ndef Xform "W"\n{{\n    {xform}\n    def Mesh "M"\n    {{\n'
        f"        point3f[] points = {m['points']}\n        int[] faceVertexCounts = {m['counts']}\n"
        f"        int[] faceVertexIndices = {m['indices']}\n        {extra}\n    }}\n}}\n"
    )


def scale(value: str, samples: str | None = None) -> str:
    ops = 'uniform token[] xformOpOrder = ["xformOp:scale"]'
    return (f"float3 xformOp:scale.timeSamples = {{ {samples} }}" if samples else f"float3 xformOp:scale = {value}") + (
        "\n    " + ops
    )


def cloth(text: str, **kw):
    return lambda tmp: from_mesh(write(tmp, "s.usda", text), **kw)


def collider(text: str):
    def run(tmp):
        from warpnet.cloth.mesh_collider import MeshCollider

        return MeshCollider.from_file(write(tmp, "c.usda", text))

    return run


PIN = "s.usda: mesh /W/M: primvar 'pin' "
for name, extra, pat in [
    ("pins primvar of 3 values for 4 points", "float[] primvars:pin = [1, 0, 0] (interpolation = \"vertex\")",
     PIN + r"\(float\[\]\): 3 values, but vertex interpolation needs 4 \(4 points\)"),
    ("pins primvar of strings", 'string[] primvars:pin = ["a", "b", "c", "d"] (interpolation = "vertex")',
     PIN + r"\(string\[\]\): expected numbers, got values of type"),
    ("pins primvar with nan", 'float[] primvars:pin = [1, nan, 0, 0] (interpolation = "vertex")',
     PIN + r"\(float\[\]\)\[1\] is not finite: \[nan\]"),
    ("pins primvar of 3-vectors", 'float3[] primvars:pin = [(1,0,0), (0,0,0), (0,0,0), (0,0,0)]',
     PIN + r"\(float3\[\]\): expected 1 number\(s\) per value, got 3"),
    ("pins primvar index 9 of 2 values",
     'float[] primvars:pin = [1, 0] (interpolation = "vertex")\n        int[] primvars:pin:indices = [0, 1, 1, 9]',
     PIN + r"\(float\[\]\): indices\[3\] = 9: out of range for 2 values"),
    ("pins primvar faceVarying of 3 corners", 'float[] primvars:pin = [1, 0, 0] (interpolation = "faceVarying")',
     PIN + r"\(float\[\]\): 3 values, but faceVarying interpolation needs 4 \(4 face corners\)"),
    ("pins primvar of a bad interpolation", 'float[] primvars:pin = [1, 0, 0, 0] (interpolation = "sideways")',
     PIN + r"\(float\[\]\): interpolation 'sideways': expected one of"),
]:  # fmt: skip
    add(G, name, cloth(stage(extra=extra), pin_primvar="pin"), Err((V,), pat))
add(
    G,
    "pins GeomSubset without indices",
    cloth(stage(extra='def GeomSubset "S"\n        {\n            uniform token elementType = "face"\n        }'),
          pin_subset="S"),
    Err((V,), r"s.usda: mesh /W/M: GeomSubset 'S' has no indices: it pins nothing"),
)  # fmt: skip
add(
    G,
    "pins primvar vertex [1, 0, 0, 1] (legitimate)",
    cloth(stage(extra='int[] primvars:pin = [1, 0, 0, 1] (interpolation = "vertex")'), pin_primvar="pin"),
    Ok(lambda net: len(net.meta["pinned"]) == 2),
)
ST = "s.usda: mesh /W/M: primvar 'st' "
for name, extra, pat in [
    ("UVs: 3 for 4 points", 'texCoord2f[] primvars:st = [(0,0), (1,0), (1,1)] (interpolation = "vertex")',
     ST + r"\(texCoord2f\[\]\): 3 values, but vertex interpolation needs 4"),
    ("UVs: index 7 of 3 values",
     'texCoord2f[] primvars:st = [(0,0), (1,0), (1,1)] (interpolation = "faceVarying")\n'
     "        int[] primvars:st:indices = [0, 1, 2, 7]",
     ST + r"\(texCoord2f\[\]\): indices\[3\] = 7: out of range for 3 values"),
    ("UVs: nan", 'texCoord2f[] primvars:st = [(0,0), (1,nan), (1,1), (0,1)] (interpolation = "vertex")',
     ST + r"\(texCoord2f\[\]\)\[1\] is not finite: \[1.0, nan\]"),
]:  # fmt: skip
    add(G, name, cloth(stage(extra=extra)), Err((V,), pat))
add(
    G,
    "UVs: indexed faceVarying (legitimate)",
    cloth(
        stage(extra='texCoord2f[] primvars:st = [(0,0), (1,0), (1,1)] (interpolation = "faceVarying")\n'
              "        int[] primvars:st:indices = [0, 1, 2, 2]")
    ),
    Ok(lambda net: net.meta["sources"][0].uv[1].tolist() == [0, 1, 2, 2]),
)  # fmt: skip

META = r"s.usda: stage metadata "
for name, meta, pat in [
    ("metersPerUnit = -1", "metersPerUnit = -1", META + r"metersPerUnit = -1.0: must be a finite number > 0"),
    ("metersPerUnit = 0", "metersPerUnit = 0", META + r"metersPerUnit = 0.0: must be a finite number > 0"),
    ("upAxis = 'X'", 'upAxis = "X"', META + r"upAxis = 'X': must be 'Y' or 'Z'"),
]:
    add(G, name, cloth(stage(meta=meta)), Err((V,), pat))
TR = r"s.usda: prim /W/M: its transform is "
for name, xform, pat in [
    ("scale inf", scale("(inf, 1, 1)"), TR + r"not finite: /W xformOp:scale = \(inf, 1, 1\)"),
    ("scale nan", scale("(1, nan, 1)"), TR + r"not finite: /W xformOp:scale = \(1, nan, 1\)"),
    (
        "scale 0",
        scale("(0, 1, 1)"),
        TR + r"singular \(a zero scale flattens the mesh\): /W xformOp:scale = \(0, 1, 1\)",
    ),
    (
        "scale 1e25 (masses out of float32)",
        scale("(1e25, 1e25, 1e25)"),
        r"s.usda: mesh /W/M: points\[1\] = \[(1e\+25|9\.9+\d*e\+24), 0.0, 0.0\] m in world space: "
        r"beyond the 1.84e\+19 m .* by 1e\+25",
    ),
]:
    add(G, f"cloth under a transform of {name}", cloth(stage(meta="metersPerUnit = 1", xform=xform)), Err((V,), pat))
add(
    G,
    "cloth under a sampled transform, inf at its first sample",
    cloth(stage(xform=scale("", "2: (inf, 1, 1), 5: (1, 1, 1)"))),
    Err((V,), r"s.usda: prim /W/M: its transform at time code 2 is not finite: /W xformOp:scale = \(inf, 1, 1\)"),
)
add(
    G,
    "collider: scale inf at time code 3",
    collider(stage(meta="metersPerUnit = 1", xform=scale("", "0: (1, 1, 1), 3: (inf, 1, 1)"))),
    Err((V,), r"c.usda: prim /W/M: its transform at time code 3 is not finite: /W xformOp:scale = \(inf, 1, 1\)"),
)
add(
    G,
    "collider: timeCodesPerSecond = 0",
    collider(stage(meta="timeCodesPerSecond = 0", xform=scale("", "0: (1, 1, 1), 3: (2, 1, 1)"))),
    Err((V,), r"c.usda: stage metadata timeCodesPerSecond = 0.0: must be a finite number > 0"),
)


def _follow_tcps_zero(tmp):
    from warpnet.io.usd_read import read_xform_track

    return read_xform_track(
        write(tmp, "f.usda", stage(meta="timeCodesPerSecond = 0", xform=scale("", "0: (1,1,1)"))), "/W"
    )


add(
    G,
    "follow track: timeCodesPerSecond = 0",
    _follow_tcps_zero,
    Err((V,), r"f.usda: stage metadata timeCodesPerSecond = 0.0: must be a finite number > 0"),
)
CF = r"c.usda: mesh /W/M: "
for name, mesh, pat in [
    ("face count 2", dict(counts="[2, 2]"), CF + r"faceVertexCounts\[0\] = 2: a face needs at least 3 vertices"),
    ("negative face count", dict(counts="[-4]"), CF + r"faceVertexCounts\[0\] = -4"),
    ("counts and indices disagree", dict(counts="[3]"), CF + r"faceVertexCounts sum to 3 but there are 4"),
    ("face index 9", dict(indices="[0, 1, 2, 9]"), CF + r"faceVertexIndices\[3\] = 9 \(face 0\): out of range for 4"),
    ("no faces attribute", dict(counts="None"), r"c.usda: mesh /W/M lacks points, faceVertexCounts"),
]:
    text = stage(**mesh).replace("int[] faceVertexCounts = None\n", "")
    add(G, f"collider: {name}", collider(text), Err((V,), pat))
add(
    G,
    "collider animated at 24 fps from frame 1 (legitimate)",
    collider(
        stage(meta="metersPerUnit = 1\n    timeCodesPerSecond = 24\n    startTimeCode = 1",
              xform="float3 xformOp:translate.timeSamples = { 1: (0, 0, 0), 25: (0, 0, 2) }\n"
              '    uniform token[] xformOpOrder = ["xformOp:translate"]')
    ),
    Ok(lambda c: np.allclose(c.times, [0.0, 1.0]) and np.allclose(c.points[1, :, 2], 2.0)),
)  # fmt: skip

"""Hostile inputs of the array API (Model, Model.state) and of the builders (beams, grids, materials)."""

from __future__ import annotations

import numpy as np
from hostile_core import INF, NAN, E, Err, Ok, V, X, add, model

# -- array API: Model(...) and Model.state ------------------------------------------------------------------------
G = "array API (Model, state)"
bad_x = {"nan": NAN, "inf": INF, "-inf": -INF, "1e39": 1e39, "-1e39": -1e39}
for label, v in bad_x.items():
    xv = X.copy()
    xv[2, 1] = v
    add(G, f"positions with {label}", lambda tmp, xv=xv: model(positions=xv), Err((V,), r"positions\[2\]"))
add(G, "positions (n, 2)", lambda tmp: model(positions=X[:, :2]), Err((V,), r"positions: expected shape \(n, 3\)"))
add(G, "positions of strings", lambda tmp: model(positions=X.astype(str)), Err((V,), r"positions: expected a real"))
add(G, "positions ragged list", lambda tmp: model(positions=[[0, 0, 0], [1, 0]]), Err((V,), r"positions"))
add(G, "positions bool", lambda tmp: model(positions=X > 0), Err((V,), r"positions: .*bool"))
add(G, "positions complex", lambda tmp: model(positions=X + 1j), Err((V,), r"positions: .*complex"))
add(G, "edge index out of range", lambda tmp: model(edges=[[0, 1], [1, 7]]), Err((V,), r"edges\[1\] = \[1, 7\]"))
add(G, "edge index negative", lambda tmp: model(edges=[[0, 1], [-1, 2]]), Err((V,), r"edges\[1\] = \[-1, 2\]"))
add(G, "edge self-loop", lambda tmp: model(edges=[[0, 1], [2, 2]]), Err((V,), r"edges\[1\] = \[2, 2\]: self-loop"))
add(G, "edge repeated", lambda tmp: model(edges=[[0, 1], [1, 2], [1, 0]]), Err((V,), r"edges\[2\] = \[1, 0\] repeats"))
add(G, "edges of floats", lambda tmp: model(edges=E + 0.5), Err((V,), r"edges: expected an integer array"))
add(G, "edges (n, 1)", lambda tmp: model(edges=E[:, :1]), Err((V,), r"edges: expected shape \(n, 2\)"))
add(
    G,
    "zero-length edge",
    lambda tmp: model(positions=np.vstack([X, X[:1]]), edges=[[0, 4]]),
    Err((V,), r"edges\[0\] = \[0, 4\]: zero length"),
)
add(
    G,
    "edge of zero length in float32",
    lambda tmp: model(positions=[[1, 0, 0], [1 + 1e-9, 0, 0]], edges=[[0, 1]]),
    Err((V,), r"edges\[0\] = \[0, 1\]: zero length in float32"),
)
add(
    G,
    "edge longer than float32",
    lambda tmp: model(positions=[[-3e38, 0, 0], [3e38, 0, 0]], edges=[[0, 1]]),
    Err((V,), r"edges\[0\] = \[0, 1\]: a length beyond the float32 range"),
)
for label, v, pat in [
    ("negative", -1.0, r"masses\[1\] = -1.0"),
    ("zero on a free node", 0.0, r"masses\[1\] = 0.0"),
    ("nan", NAN, r"masses\[1\] is not finite"),
    ("inf", INF, r"masses\[1\] is not finite"),
    ("1e39", 1e39, r"masses\[1\] = 1e\+39: outside the float32 range"),
    ("1e-46", 1e-46, r"masses\[1\] = 1e-46: underflows float32"),
]:
    add(G, f"mass {label}", lambda tmp, v=v: model(masses=[1.0, v, 1.0, 1.0]), Err((V,), pat))
add(G, "scalar mass 1e-46", lambda tmp: model(masses=1e-46), Err((V,), r"masses = 1e-46: underflows float32"))
add(G, "masses wrong length", lambda tmp: model(masses=[1.0, 1.0]), Err((V,), r"masses: expected shape \(4,\)"))
add(G, "masses bool", lambda tmp: model(masses=True), Err((V,), r"masses = True: expected a real number"))
for label, v, pat in [
    ("negative", -2.0, r"edge_stiffness\[1\] = -2.0: must be >= 0"),
    ("nan", NAN, r"edge_stiffness\[1\] is not finite"),
    ("1e39", 1e39, r"edge_stiffness\[1\] = 1e\+39: outside the float32 range"),
    ("1e40", 1e40, r"edge_stiffness\[1\] = 1e\+40: outside the float32 range"),
    ("1e-46", 1e-46, r"edge_stiffness\[1\] = 1e-46: underflows"),
]:
    add(G, f"edge stiffness {label}", lambda tmp, v=v: model(edge_stiffness=[1.0, v, 1.0]), Err((V,), pat))
add(
    G,
    "edge stiffness wrong length",
    lambda tmp: model(edge_stiffness=[1.0, 1.0]),
    Err((V,), r"edge_stiffness: expected shape \(3,\), got \(2,\)"),
)
add(
    G,
    "elbow stiffness negative",
    lambda tmp: model(elbow_stiffness=[1.0, -3.0]),
    Err((V,), r"elbow_stiffness\[1\] = -3.0"),
)
add(G, "elbow stiffness 1e40", lambda tmp: model(elbow_stiffness=1e40), Err((V,), r"elbow_stiffness = 1e\+40: outside"))
for label, v in [("negative", -1.0), ("nan", NAN), ("1e39", 1e39)]:
    add(G, f"rest length {label}", lambda tmp, v=v: model(rest_lengths=[1.0, v, 1.0]), Err((V,), r"rest_lengths\[1\]"))
for label, v in [("4 rad", 4.0), ("negative", -1.0), ("nan", NAN)]:
    add(G, f"rest angle {label}", lambda tmp, v=v: model(rest_angles=[v, 1.0]), Err((V,), r"rest_angles\[0\]"))
add(G, "pinned index out of range", lambda tmp: model(pinned=[9]), Err((V,), r"pinned\[0\] = 9: node index out of"))
add(G, "pinned index negative", lambda tmp: model(pinned=[0, -1]), Err((V,), r"pinned\[1\] = -1"))
add(G, "pinned mask wrong shape", lambda tmp: model(pinned=np.ones(3, bool)), Err((V,), r"pinned: boolean mask"))
add(G, "pinned floats", lambda tmp: model(pinned=[0.5]), Err((V,), r"pinned: expected an integer array"))
for label, v in [("nan", NAN), ("negative", -1.0), ("inf", INF)]:
    add(G, f"straight_tol {label}", lambda tmp, v=v: model(straight_tol=v), Err((V,), r"straight_tol = "))
for label, v in [("nan", NAN), ("negative", -1.0), ("inf", INF)]:
    add(G, f"damping {label}", lambda tmp, v=v: model(damping=v), Err((V,), r"damping = "))
add(G, "gravity inf", lambda tmp: model(gravity=(0, 0, -INF)), Err((V,), r"gravity = .*inf\]: must be finite"))
add(G, "gravity 2-vector", lambda tmp: model(gravity=(0, -9.81)), Err((V,), r"gravity = \(0, -9.81\): expected a"))
add(G, "gravity 1e39", lambda tmp: model(gravity=(0, 0, -1e39)), Err((V,), r"gravity = .*: outside the float32"))
add(
    G,
    "node force nan",
    lambda tmp: model(node_forces=np.where(X > 0.9, NAN, 0.0)),
    Err((V,), r"node_forces\[1\] is not finite"),
)
add(G, "node forces wrong shape", lambda tmp: model(node_forces=np.zeros((2, 3))), Err((V,), r"node_forces: expected"))
add(
    G,
    "node force 1e39",
    lambda tmp: model(node_forces=np.full((4, 3), 1e39)),
    Err((V,), r"node_forces\[0\] = .*float32"),
)
add(G, "face index out of range", lambda tmp: model(faces=[[0, 1, 9]]), Err((V,), r"faces\[0\] = \[0, 1, 9\]"))
add(G, "faces of floats", lambda tmp: model(faces=[[0.0, 1.0, 2.0]]), Err((V,), r"faces: expected an integer"))
add(G, "unknown elbow policy", lambda tmp: model(elbows="some"), Err((V,), r"elbows: unknown policy 'some'"))
add(G, "elbow with p < q", lambda tmp: model(elbows=[[1, 0, 1]]), Err((V,), r"elbows\[0\] = \[1, 0, 1\]: .*p > q"))
add(G, "elbow edge not at its node", lambda tmp: model(elbows=[[0, 2, 0]]), Err((V,), r"elbows\[0\] = \[0, 2, 0\]"))
add(G, "elbow repeated", lambda tmp: model(elbows=[[1, 1, 0], [1, 1, 0]]), Err((V,), r"elbows\[0\] .*more than once"))
add(G, "state positions wrong shape", lambda tmp: model().state(positions=X[:2]), Err((V,), r"positions: expected"))
add(
    G,
    "state velocities nan",
    lambda tmp: model().state(velocities=np.full((4, 3), NAN)),
    Err((V,), r"velocities\[0\] is not finite"),
)
add(G, "state tensions wrong length", lambda tmp: model().state(tensions=[1.0]), Err((V,), r"tensions: expected shape"))
add(G, "state moments nan", lambda tmp: model().state(moments=[NAN, 0.0]), Err((V,), r"moments\[0\] is not finite"))
add(G, "state position 1e39", lambda tmp: model().state(positions=np.full((4, 3), 1e39)), Err((V,), r"positions\[0\]"))
add(
    G,
    "pinned node of zero mass",
    lambda tmp: model(masses=[0.0, 1, 1, 1], pinned=[0]),
    Ok(lambda m: m.node_inv_mass.numpy()[0] == 0.0),
)
add(G, "zero edge stiffness", lambda tmp: model(edge_stiffness=0.0), Ok(lambda m: m.edge_count == 3))
add(G, "no elbows", lambda tmp: model(elbows="none"), Ok(lambda m: m.elbow_count == 0))
add(
    G,
    "mass 1e-30 (representable)",
    lambda tmp: model(masses=1e-30),
    Ok(lambda m: np.isclose(m.node_mass.numpy()[0], 1e-30, rtol=1e-6)),
)
add(G, "a single edge", lambda tmp: model(positions=X[:2], edges=[[1, 0]]), Ok(lambda m: m.edges.tolist() == [[0, 1]]))

for label, v in [("'gpu'", "gpu"), ("'cuda:7'", "cuda:7"), ("5", 5), ("'cpu:1'", "cpu:1")]:
    add(
        G,
        f"device {label}",
        lambda tmp, v=v: model(device=v),
        Err((V,), rf"device = {v!r}: not available here; available: "),
    )


def _batch_on(device):
    import warpnet

    return warpnet.batch([model(), model()], device=device)


add(G, "batch on device 'gpu'", lambda tmp: _batch_on("gpu"), Err((V,), r"device = 'gpu': not available here"))

# -- builders -----------------------------------------------------------------------------------------------------
G = "builders (beams, grids, materials)"


def _grid(*a, **k):
    from warpnet.cloth.network import grid

    return grid(*a, **k)


def _material(*a, **k):
    from warpnet.cloth.material import ClothMaterial

    return ClothMaterial(*a, **k)


def _young(*a, **k):
    from warpnet.cloth.material import ClothMaterial

    return ClothMaterial.from_young(*a, **k)


def _beam(kind, *a, **k):
    from warpnet.beams import networks

    return getattr(networks, kind)(*a, **k)


def _beam_network(*a, **k):
    from warpnet.beams.spinup import beam_network

    return beam_network(*a, **k)


add(G, "chain_beam(0)", lambda tmp: _beam("chain_beam", 0), Err((V,), r"segments = 0: must be >= 1"))
add(G, "chain_beam(2.5)", lambda tmp: _beam("chain_beam", 2.5), Err((V,), r"segments = 2.5: expected an integer"))
add(G, "chain_beam EA=-1", lambda tmp: _beam("chain_beam", 4, EA=-1.0), Err((V,), r"EA = -1.0"))
add(G, "chain_beam EA=nan", lambda tmp: _beam("chain_beam", 4, EA=NAN), Err((V,), r"EA = nan"))
add(G, "chain_beam rhoA=1e-46", lambda tmp: _beam("chain_beam", 4, rhoA=1e-46), Err((V,), r"rhoA = 1e-46: underflows"))
add(G, "box_beam(0)", lambda tmp: _beam("box_beam", 0), Err((V,), r"boxes = 0"))
add(G, "box_beam(2.5)", lambda tmp: _beam("box_beam", 2.5), Err((V,), r"boxes = 2.5: expected an integer"))
add(G, "box_beam(True)", lambda tmp: _beam("box_beam", True), Err((V,), r"boxes = True: expected an integer"))
add(G, "grid(1, 5)", lambda tmp: _grid(1, 5), Err((V,), r"nx = 1: must be >= 2"))
add(G, "grid(2.5, 3)", lambda tmp: _grid(2.5, 3), Err((V,), r"nx = 2.5: expected an integer"))
add(G, "grid('a', 3)", lambda tmp: _grid("a", 3), Err((V,), r"nx = 'a': expected an integer"))
add(G, "grid(10**6, 10**6)", lambda tmp: _grid(10**6, 10**6), Err((V,), r"grid\(1000000, 1000000\): the grid needs"))
add(G, "grid size negative", lambda tmp: _grid(3, 3, size=(-1, 1)), Err((V,), r"size\[0\] = -1.0"))
add(G, "grid size 1e39", lambda tmp: _grid(3, 3, size=(1e39, 1)), Err((V,), r"size\[0\] = 1e\+39: outside the float32"))
add(G, "grid size of one number", lambda tmp: _grid(3, 3, size=(1,)), Err((V,), r"size: expected shape \(2,\)"))
add(G, "grid origin nan", lambda tmp: _grid(3, 3, origin=(NAN, 0, 0)), Err((V,), r"origin\[0\] is not finite"))
add(G, "grid orientation 'ab'", lambda tmp: _grid(3, 3, orientation="ab"), Err((V,), r"orientation"))
add(G, "material density -1", lambda tmp: _material(-1.0, 10.0), Err((V,), r"areal_density = -1.0"))
add(G, "material density nan", lambda tmp: _material(NAN, 10.0), Err((V,), r"areal_density = nan"))
add(G, "material density 1e-46", lambda tmp: _material(1e-46, 10.0), Err((V,), r"areal_density = 1e-46: underflows"))
add(G, "material stiffness 1e39", lambda tmp: _material(0.1, 1e39), Err((V,), r"stretch_stiffness = 1e\+39: outside"))
add(G, "material bending 'x'", lambda tmp: _material(0.1, 10.0, bending="x"), Err((V,), r"bending = 'x'"))
add(
    G, "material straight_tol nan", lambda tmp: _material(0.1, 10.0, straight_tol=NAN), Err((V,), r"straight_tol = nan")
)
add(G, "from_young poisson 0.5", lambda tmp: _young(1e6, 1e-3, 0.5, density=1000.0), Err((V,), r"poisson = 0.5"))
add(G, "from_young E nan", lambda tmp: _young(NAN, 1e-3, density=1000.0), Err((V,), r"E = nan"))
add(
    G,
    "from_young both densities",
    lambda tmp: _young(1e6, 1e-3, density=1.0, areal_density=1.0),
    Err((V,), r"exactly one of density"),
)
add(G, "beam network 'tube'", lambda tmp: _beam_network("tube"), Err((V,), r"network = 'tube'"))
add(G, "beam constants 'fitted'", lambda tmp: _beam_network("chain", "fitted", 4), Err((V,), r"constants = 'fitted'"))
add(G, "beam segments 0", lambda tmp: _beam_network("chain", "printed", 0), Err((V,), r"segments = 0: must be >= 1"))
add(
    G,
    "calibrated 500 boxes (hours)",
    lambda tmp: _beam_network("box", "calibrated", 500),
    Err((V,), r"segments = 500: the calibration .* at most 100"),
)
add(G, "grid(2, 2)", lambda tmp: _grid(2, 2), Ok(lambda g: g.node_count == 4))
add(G, "chain_beam(1)", lambda tmp: _beam("chain_beam", 1), Ok(lambda b: len(b.edges) == 2))
add(G, "bending stiffness 0", lambda tmp: _material(0.1, 10.0, 0.0), Ok(lambda m: m.bending_stiffness == 0.0))
for label, kw, pat in [
    (
        "bending_warp 'soft'",
        dict(bending_warp="soft"),
        r"ClothMaterial: bending_warp = 'soft': expected a number \[N m\]",
    ),
    ("poisson '0.3'", dict(poisson="0.3"), r"ClothMaterial: poisson = '0.3': expected a number \[-\]"),
    ("stretch_warp [100]", dict(stretch_warp=[100.0]), r"ClothMaterial: stretch_warp = \[100.0\]: expected a number"),
    ("bending_stiffness None", dict(bending_stiffness=None), r"ClothMaterial: bending_stiffness = None: expected a"),
    ("thickness True", dict(thickness=True), r"ClothMaterial: thickness = True: expected a number \[m\]"),
    ("shear complex", dict(shear_stiffness=1j), r"ClothMaterial: shear_stiffness = 1j: expected a number \[N/m\]"),
    (
        "stretch_damping '0'",
        dict(stretch_damping="0"),
        r"ClothMaterial: stretch_damping = '0': expected a number \[s\]",
    ),
    ("warp_direction 5", dict(warp_direction=5), r"ClothMaterial: warp_direction = 5: expected a 3-vector"),
    ("bending an array", dict(bending=np.array([1, 2])), r"ClothMaterial: bending = array\(\[1, 2\]\): expected one"),
    ("membrane_smoothing [0.5]", dict(membrane_smoothing=[0.5]), r"ClothMaterial: membrane_smoothing = \[0.5\]"),
]:
    add(G, f"material {label}", lambda tmp, kw=kw: _material(0.1, 10.0, **kw), Err((V,), pat))
add(G, "material density '0.1'", lambda tmp: _material("0.1", 10.0), Err((V,), r"areal_density = '0.1': expected a"))
add(G, "from_young E '1e6'", lambda tmp: _young("1e6", 1e-3, density=1e3), Err((V,), r"E = '1e6': expected a number"))
add(G, "from_young density [1]", lambda tmp: _young(1e6, 1e-3, density=[1]), Err((V,), r"density = \[1\]: expected a"))
add(
    G,
    "material of numpy numbers",
    lambda tmp: _material(np.float32(0.25), np.int64(10), np.float64(1e-4)),
    Ok(lambda m: (type(m.areal_density), m.areal_density, m.stretch_stiffness) == (float, 0.25, 10.0)),
)

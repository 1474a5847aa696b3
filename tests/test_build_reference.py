"""The vectorised builders of a sheet against per-element float64 loops written from their definitions: the plate
stencils (warpnet.core.terms.plate_operator: per-edge weighted least squares by pinv, the 2-ring widening of singular or
ill-conditioned edges, the clamp rule, the divergence theorem per triangle), the elbow list (per node), and the
stiffness rows (Warp kernels: warpnet.core.terms.row_kernels) and element node sets of the membrane, orthogonal and
oblique yarns, and the plate (per element and per node), on a grid with a clamped row, an irregular clamped strip and
a curved cap; the row kernels and the plate's rest curvature against vectorised NumPy on a larger curved sheet."""

import numpy as np
import pytest
import sheet_reference as ref

import warpnet
import warpnet.core.terms.plate_operator as po
import warpnet.core.terms.row_kernels as rk
from warpnet.cloth.mesh import sphere_mesh
from warpnet.cloth.mesh import triangles as split_triangles
from warpnet.core.terms.membrane import Membrane
from warpnet.core.terms.plate import PlateBending
from warpnet.core.terms.sheet_term import voigt_np
from warpnet.core.topology import all_elbows

LAW = np.array([2000.0, 500.0, 1500.0, 20.0])  # (C11, C12, C22, G) [N/m]
RIGIDITY = np.array([2e-5, 5e-6, 1.5e-5, 4e-6])  # (D11, D12, D22, D66) [N m]
WARP = np.array([1.0, 0.4, 0.0])
WEFT = np.array([0.5, 1.0, 0.2])  # oblique yarns: about 40 degrees off the warp in the grid's plane


def _meshes():
    """(name, positions, triangles, fixed) of the three test meshes."""
    net = warpnet.cloth_grid(9, 7, (0.08, 0.06))
    fixed = np.zeros(net.node_count, dtype=bool)
    fixed[net.boundary("top")] = True
    yield "grid", net.positions, split_triangles(net.faces, net.node_count).astype(np.int64), fixed
    x, tri = ref.delaunay(ref.strip_points(0.1, 0.05, 0.02, 0.01, "irregular", seed=4))
    yield "irregular", x, tri, x[:, 0] <= 1e-12
    x, tri = sphere_mesh(radius=0.3, n_lon=16, n_lat=8)
    cap = x[:, 2] > 0.1  # a cap of the sphere: its triangles, renumbered, outward wound
    tri = tri[cap[tri].all(axis=1)]
    used = np.unique(tri)
    new = np.full(len(x), -1)
    new[used] = np.arange(len(used))
    yield "cap", x[used], new[tri], np.zeros(len(used), dtype=bool)


MESHES = list(_meshes())
IDS = [m[0] for m in MESHES]


# -- the plate stencils, per edge and per triangle -------------------------------------------------------------------
def _fit(x, mid, t, nu, ell, nodes):
    """(alpha, usable) of one edge: the v-weights of the weighted quadratic fit over ``nodes`` and whether its design
    has s_min > 1e-8 s_max (six nodes at least); the plane fit's weights where it has not."""
    d = x[nodes] - mid
    u, v = d @ t, d @ nu
    sw = np.sqrt(1.0 / (1.0 + (u * u + v * v) / ell**2))
    q = np.column_stack([np.ones_like(u), u, v, 0.5 * u * u, u * v, 0.5 * v * v]) * sw[:, None]
    s = np.linalg.svd(q, compute_uv=False)
    if len(nodes) >= 6 and s[5] > 1e-8 * s[0]:
        return np.linalg.pinv(q, rcond=1e-10)[2] * sw, True
    return np.linalg.pinv(q[:, :3], rcond=1e-10)[2] * sw, False


def _plane(x, mid, t, nu, ell, nodes):
    d = x[nodes] - mid
    u, v = d @ t, d @ nu
    sw = np.sqrt(1.0 / (1.0 + (u * u + v * v) / ell**2))
    return np.linalg.pinv(np.column_stack([np.ones_like(u), u, v]) * sw[:, None], rcond=1e-10)[2] * sw


def reference_plate_operator(x, tri, direction, fixed):
    """plate_operator's (start, nodes, coef, area, kept), one edge and one triangle at a time."""
    nrm = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    area = 0.5 * np.linalg.norm(nrm, axis=1)
    nhat = nrm / (2.0 * area[:, None])
    faces = {}
    for k, (p0, p1, p2) in enumerate(tri):
        for a, b in ((p1, p2), (p2, p0), (p0, p1)):
            faces.setdefault((min(a, b), max(a, b)), []).append(k)
    ring = [set() for _ in range(len(x))]
    for a, b in faces:
        ring[a].add(b)
        ring[b].add(a)
    grad = {}  # edge -> {node: gradient vector}
    for (a, b), ts in faces.items():
        ell = np.linalg.norm(x[b] - x[a])
        t = (x[b] - x[a]) / ell
        en = nhat[ts].sum(axis=0)
        nu = np.cross(en / np.linalg.norm(en), t)
        nu /= np.linalg.norm(nu)
        mid = 0.5 * (x[a] + x[b])
        sten = sorted(ring[a] | ring[b])
        held = [k for k in sten if fixed[k]] if fixed[a] and fixed[b] else []
        if len(held) >= 3:  # a clamp is flat: a plane through its held nodes (the others keep a weight 0)
            alpha = np.zeros(len(sten))
            alpha[np.isin(sten, held)] = _plane(x, mid, t, nu, ell, held)
        else:
            alpha, usable = _fit(x, mid, t, nu, ell, sten)
            if not usable or ell * np.abs(alpha).sum() > po.SLOPE_BOUND:  # widened to the 2-ring
                sten = sorted(set().union(*({k} | ring[k] for k in sten)))
                alpha, _ = _fit(x, mid, t, nu, ell, sten)
        g = {k: ak * nu for k, ak in zip(sten, alpha, strict=True)}
        g[a] = g.get(a, 0.0) - t / ell
        g[b] = g.get(b, 0.0) + t / ell
        grad[a, b] = g
    start, nodes, coefs, kept = [0], [], [], []
    for k, tn in enumerate(tri):
        n = nhat[k]
        e1 = direction[k] - (direction[k] @ n) * n
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        coef = {}
        for i in range(3):
            p, q = tn[(i + 1) % 3], tn[(i + 2) % 3]
            o = np.cross(x[q] - x[p], n)
            o /= np.linalg.norm(o)
            o1, o2, w = o @ e1, o @ e2, np.linalg.norm(x[q] - x[p]) / area[k]
            for j, gj in grad[min(p, q), max(p, q)].items():
                g1, g2 = gj @ e1, gj @ e2
                coef[j] = coef.get(j, 0.0) + w * np.array([g1 * o1, g2 * o2, 0.5 * (g1 * o2 + g2 * o1)])
        if all(fixed[j] for j in coef):
            continue
        kept.append(k)
        for j in sorted(coef):
            nodes.append(j)
            coefs.append(coef[j])
        start.append(len(nodes))
    return np.array(start), np.array(nodes), np.array(coefs), area[kept], np.array(kept)


@pytest.mark.parametrize("name,x,tri,fixed", MESHES, ids=IDS)
def test_plate_operator_equals_the_per_edge_loop(name, x, tri, fixed):
    dirs = np.tile(WARP, (len(tri), 1))
    got = po.plate_operator(x, tri, dirs, fixed)
    want = reference_plate_operator(x, tri, dirs, fixed)
    for k in (0, 1, 4):  # the same stencils: CSR rows, nodes, kept triangles
        assert np.array_equal(got[k], want[k]), (name, k)
    assert np.array_equal(got[3], want[3])
    scale = np.abs(want[2]).max()
    assert np.abs(got[2] - want[2]).max() <= 1e-12 * scale, np.abs(got[2] - want[2]).max() / scale


def test_plate_operator_is_the_same_in_any_chunking(monkeypatch):
    """Chunks of 5 edges and triangles (every chunk boundary inside the mesh) give the one-chunk result exactly."""
    _, x, tri, fixed = MESHES[1]
    dirs = np.tile(WARP, (len(tri), 1))
    whole = po.plate_operator(x, tri, dirs, fixed)
    monkeypatch.setattr(po, "CHUNK", 5)
    for a, b in zip(po.plate_operator(x, tri, dirs, fixed), whole, strict=True):
        assert np.array_equal(a, b)


# -- elbows, per node ------------------------------------------------------------------------------------------------
def reference_elbows(edges, n):
    """Every elbow (i, p, q), p > q, by node, then by the pair of i's incident edges in ascending order."""
    incident = [[] for _ in range(n)]
    for p, (a, b) in enumerate(edges):
        incident[a].append(p)
        incident[b].append(p)
    out = [
        (i, inc[pi], inc[qi])
        for i, inc in enumerate(incident)
        for qi in range(len(inc))
        for pi in range(qi + 1, len(inc))
    ]
    return np.array(out, dtype=np.int64).reshape(-1, 3)


def test_elbows_equal_the_per_node_loop():
    rng = np.random.default_rng(3)
    graph = np.unique(np.sort(rng.integers(0, 60, (240, 2)), axis=1), axis=0)
    graph = graph[graph[:, 0] != graph[:, 1]]
    cases = [
        warpnet.cloth_grid(7, 5, shear=True).edges,
        ref.strip_mesh(0.1, 0.05, 0.0, 0.01, "irregular", seed=2).edges,
        graph[rng.permutation(len(graph))],  # degrees 2-15, edges in random order
        np.zeros((0, 2), dtype=np.int64),
    ]
    for edges in cases:
        n = int(edges.max()) + 2 if len(edges) else 3  # one isolated node
        got = all_elbows(edges, n)
        assert got.dtype == np.int64
        assert np.array_equal(got, reference_elbows(edges, n))


# -- stiffness rows and element node sets ----------------------------------------------------------------------------
def reference_membrane_rows(m: Membrane, x) -> np.ndarray:
    """Gershgorin rows of the rest membrane: per triangle |A B^T C' B| (C' the law with its yarn part scaled by 1 - a),
    plus a times sum_n A_n |B_n|^T |C_n| |B_n| 1 per node (B_n the area-weighted mean of its triangles' yarn rows)."""
    n, tri = len(x), m.triangles
    rows, bt = np.zeros((n, 3)), []
    for k, tn in enumerate(tri):
        d1, d2 = x[tn[1]] - x[tn[0]], x[tn[2]] - x[tn[0]]
        e1, e2, w = m.e1[k], m.e2[k], m.weft[k]  # warp a = E1, weft b = c E1 + s E2
        c, s = w @ e1, w @ e2
        xi = [(d @ e1 - c * (d @ e2) / s, (d @ e2) / s) for d in (d1, d2)]  # d = xi_1 a + xi_2 b
        di = np.linalg.inv(np.array(xi).T)
        g = np.array([-(di[0] + di[1]), di[0], di[1]])  # dxi/dx_a: d F_j / d x_a = g[a, j]
        b = np.zeros((3, 3 * n))  # d(eps_a, eps_b, gamma) / dx at rest: F = [a, b], gamma = (2 E12 - c (E11 + E22)) / s
        for a in range(3):
            cols = slice(3 * tn[a], 3 * tn[a] + 3)
            b[0, cols], b[1, cols] = g[a, 0] * e1, g[a, 1] * w
            b[2, cols] = (g[a, 0] * w + g[a, 1] * e1 - c * (b[0, cols] + b[1, cols])) / s
        c11, c12, c22, gs = m.stiffness[k]
        y = 1.0 - m.smoothing
        cm = np.array([[y * c11, y * c12, 0.0], [y * c12, y * c22, 0.0], [0.0, 0.0, gs]])
        rows += np.abs(m.area[k] * b.T @ cm @ b).sum(axis=1).reshape(n, 3)
        bt.append(b[:2])
    if m.nodes is None:
        return rows
    for node in range(n):
        ts = [k for k in range(len(tri)) if node in tri[k]]
        an = sum(m.area[k] / 3.0 for k in ts)
        bn = sum(m.area[k] / 3.0 / an * bt[k] for k in ts)
        cn = sum(m.area[k] / 3.0 / an * m.stiffness[k] for k in ts)
        cabs = np.abs(np.array([[cn[0], cn[1]], [cn[1], cn[2]]]))
        rows += m.smoothing * an * (np.abs(bn).T @ cabs @ np.abs(bn).sum(axis=1)).reshape(n, 3)
    return rows


def reference_plate_rows(p: PlateBending, x) -> np.ndarray:
    """Per triangle: node l of its stencil gets sum_m A |c_l . C c_m| |n| |n|_1 (n the unit normal)."""
    rows = np.zeros((len(x), 3))
    for k, tn in enumerate(p.triangles):
        nn = np.cross(x[tn[1]] - x[tn[0]], x[tn[2]] - x[tn[0]])
        nt = np.abs(nn) / np.linalg.norm(nn)
        d11, d12, d22, d4 = p.voigt[k]  # (D11, D12, D22, 4 D66)
        cm = np.array([[d11, d12, 0.0], [d12, d22, 0.0], [0.0, 0.0, d4]])
        s = slice(p.stencil_start[k], p.stencil_start[k + 1])
        c = p.stencil_coef[s]
        for node, kl in zip(p.stencil_node[s], p.area[k] * np.abs(c @ cm @ c.T).sum(axis=1), strict=True):
            rows[node] += kl * nt * nt.sum()
    return rows


@pytest.mark.parametrize("name,x,tri,fixed", MESHES, ids=IDS)
def test_stiffness_rows_and_element_nodes_equal_the_per_element_loops(name, x, tri, fixed):
    for smoothing, weft in ((0.0, None), (0.6, None), (0.0, WEFT), (0.6, WEFT)):
        m = Membrane(x, tri, LAW, WARP, weft=weft, smoothing=smoothing)
        want = reference_membrane_rows(m, x)
        assert np.allclose(m.stiffness_rows(x), want, rtol=1e-12, atol=1e-12 * np.abs(want).max()), (smoothing, weft)
    patches = m.nodes.patches()
    assert len(patches) == len(x)
    for node, got in enumerate(patches):
        assert np.array_equal(got, np.unique(tri[(tri == node).any(axis=1)])), node
    p = PlateBending(x, tri, RIGIDITY, WARP, fixed)
    want = reference_plate_rows(p, x)
    assert np.allclose(p.stiffness_rows(x), want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    sets = p.element_nodes()
    assert len(sets) == p.count
    for k, got in enumerate(sets):
        s = slice(p.stencil_start[k], p.stencil_start[k + 1])
        assert np.array_equal(got, np.union1d(p.triangles[k], p.stencil_node[s])), k


# -- the kernels against the vectorised NumPy they replace, on a larger sheet in many chunks -------------------------
def numpy_membrane_rows(m: Membrane, x) -> np.ndarray:
    """The membrane's rows as NumPy over all triangles (A B^T C' B in chunks, then the node part)."""
    di = m.dm_inv
    g = np.stack([-(di[:, 0, :] + di[:, 1, :]), di[:, 0, :], di[:, 1, :]], axis=1)  # (f, 3 nodes, 2)
    e1, e2 = m.e1, m.weft
    c, s = m.yarn[:, 0, None], m.yarn[:, 1, None]
    b = np.zeros((m.count, 3, 9))
    for a in range(3):
        b[:, 0, 3 * a : 3 * a + 3] = g[:, a, 0, None] * e1
        b[:, 1, 3 * a : 3 * a + 3] = g[:, a, 1, None] * e2
        shear = g[:, a, 0, None] * e2 + g[:, a, 1, None] * e1
        b[:, 2, 3 * a : 3 * a + 3] = (shear - c * (b[:, 0, 3 * a : 3 * a + 3] + b[:, 1, 3 * a : 3 * a + 3])) / s
    law = m.stiffness.copy()
    law[:, :3] *= 1.0 - m.smoothing
    cm = np.zeros((m.count, 3, 3))
    cm[:, 0, 0], cm[:, 0, 1], cm[:, 1, 0], cm[:, 1, 1], cm[:, 2, 2] = (
        law[:, 0],
        law[:, 1],
        law[:, 1],
        law[:, 2],
        law[:, 3],
    )
    k = m.area[:, None, None] * np.matmul(b.transpose(0, 2, 1), np.matmul(cm, b))
    r = np.abs(k).sum(axis=2).reshape(-1, 3)
    node = m.triangles.reshape(-1)
    rows = np.stack([np.bincount(node, weights=r[:, j], minlength=len(x)) for j in range(3)], axis=1)
    if m.nodes is None:
        return rows
    avg, n, f = m.nodes, len(x), m.count
    w = avg.corner_weight * avg.inv_node_area[avg.corner_node]
    vals = w.reshape(1, 1, f, 3, 1) * b[:, :2].reshape(f, 2, 3, 3).transpose(1, 3, 0, 2)[:, :, :, None, :]
    key, inv = avg._pairs()
    absb = np.abs([np.bincount(inv, row, minlength=len(key)) for row in vals.reshape(6, 9 * f)])
    kn, kj = key // n, key % n
    l1 = [np.bincount(kn, absb[3 * a : 3 * a + 3].sum(axis=0), minlength=n) for a in range(2)]
    cn = np.abs(avg.node_law)
    s0 = (avg.node_area * (cn[:, 0] * l1[0] + cn[:, 1] * l1[1]))[kn]
    s1 = (avg.node_area * (cn[:, 1] * l1[0] + cn[:, 2] * l1[1]))[kn]
    nodal = np.stack([np.bincount(kj, absb[k] * s0 + absb[3 + k] * s1, minlength=n) for k in range(3)], axis=1)
    return rows + m.smoothing * nodal


def numpy_plate_rows(p: PlateBending, x) -> np.ndarray:
    """The plate's rows as NumPy over all stencil entries."""
    tri = p.triangles
    nn = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    nt = np.abs(nn / np.linalg.norm(nn, axis=1, keepdims=True))[p._rows()]
    ksum = np.zeros(len(p.stencil_node))
    length = np.diff(p.stencil_start)
    for size in np.unique(length):
        chunk = np.flatnonzero(length == size)
        k_idx = p.stencil_start[chunk][:, None] + np.arange(size)[None, :]
        c = p.stencil_coef[k_idx]  # (t, L, 3)
        rc = voigt_np(p.voigt[chunk], c.transpose(1, 0, 2)).transpose(1, 0, 2)
        ksum[k_idx] = p.area[chunk][:, None] * np.abs(np.matmul(c, rc.transpose(0, 2, 1))).sum(axis=2)
    contrib = ksum[:, None] * nt * nt.sum(axis=1, keepdims=True)
    return np.stack([np.bincount(p.stencil_node, weights=contrib[:, j], minlength=len(x)) for j in range(3)], axis=1)


def test_row_kernels_equal_numpy_in_any_chunking(monkeypatch):
    """A 41 x 33 curved sheet with oblique yarns and smoothing: the kernels' rows in one chunk and in chunks of 37
    elements (several per worker) against the NumPy rows, and the rest curvature against PlateBending.curvature."""
    net = warpnet.cloth_grid(41, 33, (0.4, 0.3))
    x = net.positions.copy()
    x[:, 2] = 0.5 * x[:, 0] ** 2 - 0.3 * x[:, 0] * x[:, 1] + 0.2 * np.sin(7.0 * x[:, 1])  # no flat part
    tri = split_triangles(net.faces, net.node_count).astype(np.int64)
    fixed = np.zeros(len(x), dtype=bool)
    fixed[net.boundary("top")] = True
    m = Membrane(x, tri, LAW, WARP, weft=WEFT, smoothing=0.6)
    p = PlateBending(x, tri, RIGIDITY, WARP, fixed)
    want_m, want_p = numpy_membrane_rows(m, x), numpy_plate_rows(p, x)
    s0 = p.curvature(x[None])[0]
    assert np.abs(s0).max() > 0.1
    assert np.abs(p.rest_curvature - s0).max() <= 1e-12 * np.abs(s0).max()
    assert not p.state_np(x).any()  # at rest, S = S0
    for chunk in (rk.CHUNK, 37):
        monkeypatch.setattr(rk, "CHUNK", chunk)
        for got, want in ((m.stiffness_rows(x), want_m), (p.stiffness_rows(x), want_p)):
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), chunk
    p.rest_curvature = np.zeros_like(s0)  # a new S0: the moments at the rest positions are C S0 again
    assert np.allclose(p.state_np(x), voigt_np(p.voigt, s0), rtol=1e-12, atol=0)

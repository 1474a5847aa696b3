"""The build's set-up kernels and vectorised host steps against per-element loops and the NumPy they replace: the
plate operator's edge list and neighbour lists (warpnet.core.terms.plate_edges), the welding and edges of from_mesh,
the sheet terms' rest frames (warpnet.core.terms.frame_kernels against membrane_frames and material_frame, refusals
named as before), and the membrane's Dm^-1, node averages and state, on the meshes of test_build_reference."""

import numpy as np
import pytest
from test_build_reference import IDS, LAW, MESHES, WARP, WEFT

import warpnet.core.terms.plate_operator as po
from warpnet.cloth import mesh_io
from warpnet.cloth.mesh import triangle_areas
from warpnet.core.terms.frame_kernels import triangle_frames
from warpnet.core.terms.membrane import MIN_YARN_ANGLE, Membrane, membrane_frames
from warpnet.core.terms.sheet_term import material_frame


# -- the plate operator's edges and neighbours, from_mesh's welding and edges ----------------------------------------
def test_edge_list_and_rings_equal_the_per_triangle_loop():
    """The edges (sorted by (a, b)), each slot's edge, each edge's triangles and every node's sorted neighbours of a
    shuffled irregular mesh, against dictionaries filled one triangle at a time; a non-manifold edge and two
    triangles wound the same way are named."""
    _, x, tri, _ = MESHES[1]
    perm = np.random.default_rng(5).permutation(len(x))
    tri = np.argsort(perm)[tri][np.random.default_rng(6).permutation(len(tri))]
    faces, ring = {}, [set() for _ in range(len(x))]
    for k, t in enumerate(tri):
        for i in range(3):
            a, b = sorted((int(t[(i + 1) % 3]), int(t[(i + 2) % 3])))
            faces.setdefault((a, b), []).append(k)
            ring[a].add(b)
            ring[b].add(a)
    edges, inv, adjacent = po._edge_list(tri, len(x))
    assert edges.tolist() == [list(e) for e in sorted(faces)]
    for k, t in enumerate(tri):
        for i in range(3):
            assert tuple(edges[inv[k, i]]) == tuple(sorted((t[(i + 1) % 3], t[(i + 2) % 3])))
    assert [[k for k in f if k >= 0] for f in adjacent.tolist()] == [faces[e] for e in sorted(faces)]
    start, nodes = po._rings(edges, len(x))
    assert [nodes[start[i] : start[i + 1]].tolist() for i in range(len(x))] == [sorted(r) for r in ring]
    with pytest.raises(ValueError, match=r"edge \[0, 1\]: shared by 3 triangles \(non-manifold\)"):
        po._edge_list(np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]), 5)
    with pytest.raises(ValueError, match=r"edge \[0, 1\]: its two triangles are wound the same way"):
        po._edge_list(np.array([[0, 1, 2], [0, 1, 3]]), 4)


def test_mesh_welding_and_edges_equal_numpy_unique():
    """from_mesh's welding groups (first occurrence, group of every vertex) and edges (sorted by (B, E)) with their
    areas, against np.unique on rows, on a shuffled irregular mesh whose vertices are all repeated once."""
    _, x, tri, _ = MESHES[1]
    rng = np.random.default_rng(8)
    twice = np.concatenate([x, x + 1e-13])  # within the welding distance
    order = rng.permutation(len(twice))
    verts = twice[order]
    where = np.argsort(order)  # the row of each of the doubled vertices in ``verts``
    faces = np.where(rng.random(tri.shape) < 0.5, where[tri], where[tri + len(x)])
    key = np.round(verts / (1e-9 * float(np.ptp(verts, axis=0).max())))
    first, inverse = mesh_io._unique_rows(key)
    _, want_first, want_inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    assert np.array_equal(first, want_first) and np.array_equal(inverse, want_inverse.reshape(-1))
    net = mesh_io.from_triangles(verts, faces, True, "arrays", False)
    assert net.node_count == len(x)
    pairs = np.sort(np.concatenate([net.faces[:, [0, 1]], net.faces[:, [1, 2]], net.faces[:, [2, 0]]]), axis=1)
    edges, inv = np.unique(pairs, axis=0, return_inverse=True)
    assert np.array_equal(net.edges, edges)
    a_e = np.zeros(len(edges))
    np.add.at(a_e, inv.reshape(-1), np.tile(triangle_areas(net.positions, net.faces), 3))
    assert np.array_equal(
        net.edge_weight, a_e / np.linalg.norm(net.positions[edges[:, 1]] - net.positions[edges[:, 0]], axis=1) ** 2
    )


# -- the membrane's set-up and state, per triangle and per node -------------------------------------------------------
def reference_membrane_state(m: Membrane, x0, x) -> tuple[np.ndarray, np.ndarray]:
    """(Dm^-1 (f, 2, 2) by np.linalg.inv of each triangle's oblique rest coordinates, the state S at ``x`` (f, 3)):
    the yarn strains per triangle, the node averages of strain and law by loops, S = L^T sigma in (E1, E2)."""
    f, n, a = m.count, len(x0), m.smoothing
    dm_inv, eps = np.zeros((f, 2, 2)), np.zeros((f, 3))
    node_area, node_sum, node_law = np.zeros(n), np.zeros((n, 2)), np.zeros((n, 3))
    for k, tn in enumerate(m.triangles):
        e1, e2 = m.e1[k], m.e2[k]
        c, s = m.weft[k] @ e1, m.weft[k] @ e2
        rest = [x0[tn[j]] - x0[tn[0]] for j in (1, 2)]
        dm_inv[k] = np.linalg.inv(np.array([(d @ e1 - c * (d @ e2) / s, (d @ e2) / s) for d in rest]).T)
        d1, d2 = x[tn[1]] - x[tn[0]], x[tn[2]] - x[tn[0]]
        f1, f2 = d1 * dm_inv[k, 0, 0] + d2 * dm_inv[k, 1, 0], d1 * dm_inv[k, 0, 1] + d2 * dm_inv[k, 1, 1]
        e11, e22 = 0.5 * (f1 @ f1 - 1.0), 0.5 * (f2 @ f2 - 1.0)
        eps[k] = e11, e22, (f1 @ f2 - c - c * (e11 + e22)) / s
        for j in tn:
            node_area[j] += m.area[k] / 3.0
            node_sum[j] += m.area[k] / 3.0 * eps[k, :2]
            node_law[j] += m.area[k] / 3.0 * m.stiffness[k, :3]
    out = np.zeros((f, 3))
    for k, tn in enumerate(m.triangles):
        c11, c12, c22, g = m.stiffness[k]
        own = np.array([c11 * eps[k, 0] + c12 * eps[k, 1], c12 * eps[k, 0] + c22 * eps[k, 1]])
        sbar = np.zeros(2)
        for j in tn:
            ln, en = node_law[j] / node_area[j], node_sum[j] / node_area[j]
            sbar += np.array([ln[0] * en[0] + ln[1] * en[1], ln[1] * en[0] + ln[2] * en[1]]) / 3.0
        sig = np.append(a * sbar + (1.0 - a) * own, g * eps[k, 2])
        c, s = m.weft[k] @ m.e1[k], m.weft[k] @ m.e2[k]
        p11, p22, p12 = sig[0] - c / s * sig[2], sig[1] - c / s * sig[2], sig[2] / s  # S = L^T sigma
        out[k] = p11 + c * (2 * p12 + c * p22), s * s * p22, s * (p12 + c * p22)
    return dm_inv, out


@pytest.mark.parametrize("name,x,tri,fixed", MESHES, ids=IDS)
def test_frame_kernel_equals_the_numpy_definitions(name, x, tri, fixed):
    """The rest frames of the kernel (normals, areas, E1, E2, the weft, the yarn angle, Dm^-1) against
    membrane_frames and material_frame, with and without an oblique weft; a refused triangle named as by them."""
    dirs = np.tile(WARP, (len(tri), 1))
    for weft in (None, np.tile(WEFT, (len(tri), 1))):
        nhat, area2, e1, e2, b, y, dm_inv, flag = triangle_frames(x, tri, dirs, weft, MIN_YARN_ANGLE)
        assert not flag.any()
        want = membrane_frames(x, tri, dirs, weft)
        got = (0.5 * area2, dm_inv, e1, e2, b, y)
        for g, w in zip(got, want, strict=True):
            assert np.abs(g - w).max() <= 1e-14 * np.abs(w).max()
        assert np.array_equal((e1, e2), material_frame(dirs, nhat))
    flat = tri.copy()
    flat[3, 2] = flat[3, 1]  # triangle 3 of zero area
    with pytest.raises(ValueError, match=r"^triangles\[3\] = .*: zero area"):
        Membrane(x, flat, LAW, WARP)
    up = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])[5]
    normal = np.tile(WARP, (len(tri), 1))
    normal[5] = up
    for make in (lambda: Membrane(x, tri, LAW, normal), lambda: po.plate_operator(x, tri, normal, fixed)):
        with pytest.raises(ValueError, match=r"^directions\[5\] = .*: normal to triangle 5 \(no warp\)"):
            make()


@pytest.mark.parametrize("weft", [None, WEFT])
def test_membrane_setup_and_state_equal_the_per_triangle_loop(weft):
    """Dm^-1 in closed form against np.linalg.inv per triangle, the node-smoothed state at a deformed position (the
    kernels of state_np and the NumPy of stress) against loops, on the curved cap."""
    _, x0, tri, _ = MESHES[2]
    m = Membrane(x0, tri, LAW * np.linspace(0.5, 1.5, len(tri))[:, None], WARP, weft=weft, smoothing=0.6)
    x = x0 + 2e-3 * np.random.default_rng(7).normal(size=x0.shape)
    dm_inv, state = reference_membrane_state(m, x0, x)
    assert np.abs(m.dm_inv - dm_inv).max() <= 1e-13 * np.abs(dm_inv).max()
    assert np.abs(m.state_np(x) - state).max() <= 1e-12 * np.abs(state).max()  # float64 kernels
    assert np.abs(m.stress(x) - state).max() <= 1e-12 * np.abs(state).max()  # NumPy
    values = np.random.default_rng(8).normal(size=(1, len(tri), 3))  # node averages: the kernel (one batch) sums
    assert np.array_equal(
        m.nodes.to_nodes(values), m.nodes.to_nodes(np.concatenate([values, values]))[:1]
    )  # as bincount

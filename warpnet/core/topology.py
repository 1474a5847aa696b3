"""Network topology: input checks, edge orientation and elbow enumeration (eqs. 1-4, 7).

Everything here is NumPy and runs before any Warp array exists, so that bad input is reported with the
offending element and value before a kernel is launched.
"""

from __future__ import annotations

import numpy as np

from .checks import as_float_array, as_index_array, per_element  # noqa: F401  (re-exported)

ELBOW_POLICIES = ("all", "straight", "none")


def check_edges(edges: np.ndarray, node_count: int) -> np.ndarray:
    """Validate edges and orient each as (B(p), E(p)) with B(p) < E(p), the paper's convention (sec. 2)."""
    if len(edges):
        out = np.flatnonzero((edges < 0).any(axis=1) | (edges >= node_count).any(axis=1))
        if len(out):
            p = out[0]
            raise ValueError(f"edges[{p}] = {edges[p].tolist()}: node index out of range [0, {node_count})")
        loops = np.flatnonzero(edges[:, 0] == edges[:, 1])
        if len(loops):
            p = loops[0]
            raise ValueError(f"edges[{p}] = {edges[p].tolist()}: self-loop (both ends are node {edges[p, 0]})")
    oriented = np.column_stack([np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])])
    if len(oriented):
        key = oriented[:, 0] * node_count + oriented[:, 1]
        order = np.argsort(key, kind="stable")
        dup = np.flatnonzero(key[order][1:] == key[order][:-1])
        if len(dup):
            first, second = sorted((order[dup[0]], order[dup[0] + 1]))
            raise ValueError(
                f"edges[{second}] = {edges[second].tolist()} repeats edges[{first}] = {edges[first].tolist()}"
            )
    return oriented


def edge_lengths(positions: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Edge lengths l_p of eq. (5), float64."""
    if len(edges) == 0:
        return np.zeros(0)
    x = np.ascontiguousarray(positions, dtype=np.float64)
    d = np.take(x, edges[:, 1], axis=0) - np.take(x, edges[:, 0], axis=0)  # np.take: faster than fancy indexing
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


def all_elbows(edges: np.ndarray, node_count: int) -> np.ndarray:
    """Every elbow [i; (p, q)], p > q, of eq. (4), as an (n, 3) array of (i, p, q), ordered by i, p, q."""
    if len(edges) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    node = np.concatenate([edges[:, 0], edges[:, 1]])
    edge = np.concatenate([np.arange(len(edges)), np.arange(len(edges))])
    order = np.lexsort((edge, node))
    node, edge = node[order], edge[order]
    starts = np.searchsorted(node, np.arange(node_count + 1))
    deg = np.diff(starts)
    out = []
    for d in np.unique(deg[deg >= 2]):  # the nodes of one degree at once
        nodes = np.flatnonzero(deg == d)
        inc = edge[starts[nodes][:, None] + np.arange(d)[None, :]]  # (nodes, d): their edges, ascending
        q, p = np.triu_indices(d, k=1)
        out.append(np.stack([np.repeat(nodes, len(p)), inc[:, p].reshape(-1), inc[:, q].reshape(-1)], axis=1))
    if not out:
        return np.zeros((0, 3), dtype=np.int64)
    out = np.concatenate(out)
    return out[np.argsort(out[:, 0], kind="stable")].astype(np.int64)  # by node; each node's pairs in order


def elbow_apices(elbows: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(i, j, k) per elbow: the apex i and the far ends j = a_i^p, k = a_i^q (eq. 6)."""
    i, p, q = elbows[:, 0], elbows[:, 1], elbows[:, 2]
    j = np.where(edges[p, 0] == i, edges[p, 1], edges[p, 0])
    k = np.where(edges[q, 0] == i, edges[q, 1], edges[q, 0])
    return np.column_stack([i, j, k]).astype(np.int64)


def elbow_angles(positions: np.ndarray, edges: np.ndarray, elbows: np.ndarray) -> np.ndarray:
    """Unsigned angle theta in [0, pi] between S_{i->j} and S_{i->k} (sec. 4.3), float64."""
    if len(elbows) == 0:
        return np.zeros(0)
    ijk = elbow_apices(elbows, edges)
    u = positions[ijk[:, 1]] - positions[ijk[:, 0]]
    w = positions[ijk[:, 2]] - positions[ijk[:, 0]]
    s = np.linalg.norm(np.cross(u, w), axis=1)
    return np.arctan2(s, np.einsum("ij,ij->i", u, w))


def check_elbows(elbows: np.ndarray, edges: np.ndarray, node_count: int) -> np.ndarray:
    """Validate an explicit elbow list of (i, p, q): p > q, both edges incident to i, no repeats."""
    m = len(edges)
    for col, label in ((1, "p"), (2, "q")):
        bad = np.flatnonzero((elbows[:, col] < 0) | (elbows[:, col] >= m))
        if len(bad):
            e = bad[0]
            raise ValueError(f"elbows[{e}] = {elbows[e].tolist()}: edge {label} out of range [0, {m})")
    bad = np.flatnonzero((elbows[:, 0] < 0) | (elbows[:, 0] >= node_count))
    if len(bad):
        e = bad[0]
        raise ValueError(f"elbows[{e}] = {elbows[e].tolist()}: node out of range [0, {node_count})")
    bad = np.flatnonzero(elbows[:, 1] <= elbows[:, 2])
    if len(bad):
        e = bad[0]
        raise ValueError(f"elbows[{e}] = {elbows[e].tolist()}: the paper's elbow [i; (p, q)] needs p > q")
    for col in (1, 2):
        ends = edges[elbows[:, col]]
        bad = np.flatnonzero((ends[:, 0] != elbows[:, 0]) & (ends[:, 1] != elbows[:, 0]))
        if len(bad):
            e = bad[0]
            raise ValueError(
                f"elbows[{e}] = {elbows[e].tolist()}: edge {elbows[e, col]} = {ends[bad[0]].tolist()} "
                f"does not meet node {elbows[e, 0]}"
            )
    if len(elbows):
        _, first, counts = np.unique(elbows, axis=0, return_index=True, return_counts=True)
        if (counts > 1).any():
            e = int(first[np.flatnonzero(counts > 1)[0]])
            raise ValueError(f"elbows[{e}] = {elbows[e].tolist()} appears more than once")
    return elbows


def select_elbows(policy, edges: np.ndarray, positions: np.ndarray, node_count: int, straight_tol: float) -> np.ndarray:
    """Elbows by policy: "all" (eq. 4), "straight" (rest angle within ``straight_tol`` rad of pi), "none"
    (the truss of eq. 50), or an explicit (n, 3) array of (i, p, q)."""
    if isinstance(policy, str):
        if policy not in ELBOW_POLICIES:
            raise ValueError(f"elbows: unknown policy {policy!r}; expected one of {ELBOW_POLICIES} or an array")
        if policy == "none":
            return np.zeros((0, 3), dtype=np.int64)
        elbows = all_elbows(edges, node_count)
        if policy == "straight":
            theta = elbow_angles(positions, edges, elbows)
            elbows = elbows[np.pi - theta <= straight_tol]
        return elbows
    return check_elbows(as_index_array("elbows", policy, 3), edges, node_count)


def enumerate_elbows(positions, edges, policy="all", straight_tol: float = 1e-3) -> np.ndarray:
    """Public helper: the (n, 3) elbow list (i, p, q) a Model built from these arrays would get.

    Use it to compute per-elbow stiffness before calling :meth:`warpnet.Model.from_arrays`.
    """
    positions = as_float_array("positions", positions, (-1, 3))
    edges = check_edges(as_index_array("edges", edges, 2), len(positions))
    return select_elbows(policy, edges, positions, len(positions), straight_tol)

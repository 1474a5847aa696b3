"""The plate-bending stencil of a triangle mesh (:func:`plate_operator`), built once from the rest geometry in float64:
per triangle, the coefficients c_Tk of S_T = sum_k c_Tk (n_T . (x_k - x_T0)) (see :mod:`warpnet.core.terms.plate`).

The per-element work runs in float64 Warp kernels on the CPU, in chunks of ``CHUNK`` edges or triangles on every
core (:mod:`warpnet.core.terms.plate_edges`: the triangles' normals, the edges' frames, 1-ring stencils and slope
fits; :mod:`warpnet.core.terms.plate_kernels`: the stencil assembly per triangle); the host sorts the edges out of
the triangles (one stable argsort), makes every node's sorted neighbour list and handles the few edges the kernels
leave to it (fits the normal equations cannot settle, and the widened stencils), vectorised.
The weighted least-squares fits of the edge slopes are solved by their normal equations on coordinates scaled by
the edge length (a vectorised Cholesky factorisation of the 6 x 6 or 3 x 3 Gram matrix, whose conditioning is then
that of the stencil's shape, not of its size); a fit that this cannot settle to rounding (its estimated condition
number above ``COND_MAX``, or its singular-value ratio within the estimate's factor of a threshold) is solved by SVD
as NumPy's ``pinv`` does, so both give the pseudo-inverse's weights to about 1e-13 of their size.
"""

from __future__ import annotations

import numpy as np

from . import plate_edges, plate_kernels
from .frame_kernels import NO_WARP, triangle_frames
from .sheet_term import material_frame

SLOPE_BOUND = 4.0
"""Largest l sum_k |alpha_k| [-] of an edge's 1-ring slope stencil kept as it is, l the edge's length; above it the
stencil is widened to the 2-ring. A grid's 1-ring stencils have at most 2.7 and its widened (boundary) ones 4.0; a
free edge of an irregular mesh can reach 1e3-1e4 (weights of a fit that can hardly tell v from v^2), which makes
its nodes 1e3-1e5 times stiffer in bending than the median node (docs/cloth_model.md, "Free edges")."""

SV_RATIO = 1e-8
"""The quadratic fit is used while the smallest singular value of its weighted design matrix (in metres) exceeds
SV_RATIO times the largest; otherwise the edge takes a plane fit and is widened."""
RCOND = 1e-10
"""Relative cut-off of small singular values in the fits (``numpy.linalg.pinv``'s rcond)."""
COND_MAX = 1e4
"""Largest estimated condition number (trace of the scaled Gram matrix times the trace of its inverse) of a fit
solved by its normal equations; above it, by SVD."""
CHUNK = 1 << 16
"""Edges or triangles handled at once."""

# the monomials c u^p v^q of the quadratic fit, in order 1, u, v, u^2/2, u v, v^2/2 (the slope dw/dnu is the v one)
_MONOMIALS = ((0, 0, 1.0), (1, 0, 1.0), (0, 1, 1.0), (2, 0, 0.5), (1, 1, 1.0), (0, 2, 0.5))


def plate_operator(positions, triangles, directions, fixed=None):
    """The curvature stencils of a triangle mesh (module docstring), in float64.

    Args:
        positions: rest node positions [m], (n, 3).
        triangles: (f, 3) node indices, consistently wound (every interior edge is crossed in opposite directions
            by its two triangles).
        directions: (f, 3) warp directions, projected on each triangle's plane (E1; E2 = n x E1).
        fixed: boolean (n,) mask of nodes held fixed: an edge with both ends held takes its gradient from the
            held nodes only (a clamp is flat), the fixed-edge rule of docs/cloth_model.md.

    Returns:
        (start, nodes, coef, area, kept): CSR of the stencils of the ``kept`` triangles ((f_kept + 1,), (nnz,),
        (nnz, 3) [1/m^2]), the rest triangle areas [m^2] (f_kept,) and the indices of the kept triangles (those
        whose stencil has a free node).
    """
    x = np.ascontiguousarray(positions, dtype=np.float64)  # np.take copies a strided array at every call
    tri = np.ascontiguousarray(triangles, dtype=np.int64)
    n, f = len(x), len(tri)
    fixed = np.zeros(n, dtype=bool) if fixed is None else np.ascontiguousarray(fixed, dtype=bool)
    dirs = np.broadcast_to(np.asarray(directions, dtype=np.float64).reshape(-1, 3), (f, 3))
    nhat, area2, e1, e2, *_, flag = triangle_frames(x, tri, dirs)  # E1, E2: the material frame
    bad = np.flatnonzero(area2 <= 1e-300)
    if len(bad):
        raise ValueError(f"triangles[{bad[0]}] = {tri[bad[0]].tolist()}: zero area")
    edges, inv, faces = _edge_list(tri, n)  # the edges sorted by (a, b), each slot's edge, each edge's triangles
    rings = _rings(edges, n)
    # edge frames (t along a -> b, N the mean normal of the adjacent triangles, nu = N x t) and the 1-ring
    # stencils of a and b, their slope fits; a fit the normal equations cannot settle is done here by SVD
    t, nu, ell, size = plate_edges.edge_frames(x, nhat, edges, faces, *rings, CHUNK)
    width = int(size.max()) if len(edges) else 1
    constants = (SV_RATIO, RCOND, COND_MAX, SLOPE_BOUND)
    sten, alpha, status = plate_edges.edge_fits(x, edges, rings, (t, nu, ell), fixed, width, constants, CHUNK)
    # an ill-conditioned fit (a free edge's one-sided stencil whose inner nodes lie at nearly one distance from it)
    # has weights far above a regular one's (status 1); widen it too (docs/cloth_model.md, "Free edges")
    singular = status == 1
    rest = np.flatnonzero(status == 2)
    if len(rest):
        held = (fixed[edges[rest, 0]] & fixed[edges[rest, 1]])[:, None] & (sten[rest] >= 0)
        held &= fixed[np.maximum(sten[rest], 0)]
        a_r, s_r = _normal_slope_weights(x, edges[rest], sten[rest], t[rest], nu[rest], ell[rest], held)
        s_r |= (ell[rest] * np.abs(a_r).sum(axis=1) > SLOPE_BOUND) & (held.sum(axis=1) < 3)
        alpha[rest], singular[rest] = a_r, s_r
    # too few nodes around (a corner) or ill-conditioned: widen to the 1-rings of their nodes
    wide = _widen(x, edges, sten, rings, singular, t, nu, ell)
    if (flag & NO_WARP).any():  # a warp normal to its triangle: the NumPy definition names it
        e1, e2 = material_frame(dirs, nhat)
    area = 0.5 * area2
    frames = (nhat, e1, e2, area)
    start, unode, coef, kept = plate_kernels.triangle_stencils(
        x, tri, frames, inv, (edges, sten, alpha, *wide, t, nu, ell), fixed, CHUNK
    )
    return start, unode, coef, area[kept], kept


def _rows(a: np.ndarray, idx) -> np.ndarray:
    """a[idx] along the first axis (np.take: several times faster than fancy indexing for rows)."""
    return np.take(a, idx, axis=0)


def _edge_list(tri: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(edges (ne, 2) sorted by (a, b), a < b; the edge of each triangle slot (f, 3); each edge's two triangles in
    triangle order (ne, 2), -1 where it has one) of the triangles ``tri`` (slot i: the edge from v_{i+1} to v_{i+2},
    opposite vertex i; :func:`warpnet.core.terms.plate_edges.edge_list`); a ValueError names an edge of more than two
    triangles, or of two wound the same way."""
    edges, inv, faces, flag, rank = plate_edges.edge_list(np.ascontiguousarray(tri, dtype=np.int64), n, CHUNK)
    over = np.flatnonzero(flag == 1)
    if len(over):
        e = over[0]
        count = np.searchsorted(rank, e + 1, side="right") - np.searchsorted(rank, e + 1)
        raise ValueError(f"edge {edges[e].tolist()}: shared by {count} triangles (non-manifold)")
    bad = np.flatnonzero(flag == 2)  # two triangles cross an edge in opposite directions
    if len(bad):
        raise ValueError(
            f"edge {edges[bad[0]].tolist()}: its two triangles are wound the same way (orient the mesh consistently)"
        )
    return edges, inv, faces


def _rings(edges: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The neighbours of every node, ascending, as CSR (start (n + 1,), nodes), of ``edges`` sorted by (a, b): node
    i's lower neighbours (the a of the edges (a, i), ascending), then its upper ones (the b of the edges (i, b))."""
    a, b = edges[:, 0], edges[:, 1]
    below, above = np.bincount(b, minlength=n), np.bincount(a, minlength=n)
    start = np.concatenate([[0], np.cumsum(below + above)])
    ring = np.empty(int(start[-1]), dtype=np.int64)
    by_b = np.argsort(b, kind="stable")  # within one b, the a ascending (the edges are sorted by a)
    bs = b[by_b]
    first_b = np.concatenate([[0], np.cumsum(below)])
    ring[start[bs] + np.arange(len(bs)) - first_b[bs]] = a[by_b]
    first_a = np.concatenate([[0], np.cumsum(above)])
    ring[start[a] + below[a] + np.arange(len(a)) - first_a[a]] = b
    return start, ring


def _row_union(cand: np.ndarray, descending: bool) -> np.ndarray:
    """The distinct non-negative entries of each row of ``cand`` (r, c), sorted, padded with -1 at the end (int64)."""
    both = np.sort(cand.astype(np.int32) if cand.size and cand.max() < 2**31 else cand, axis=1)
    both[:, 1:][both[:, 1:] == both[:, :-1]] = -1  # repeats become padding
    both.sort(axis=1)  # padding first, then the distinct entries ascending
    width = int((both >= 0).sum(axis=1).max()) if len(both) else 0
    both = both[:, both.shape[1] - width :]
    if descending:  # valid first (descending), padding last
        return both[:, ::-1].astype(np.int64)
    cnt = (both >= 0).sum(axis=1)
    src = (np.arange(width)[None, :] + (width - cnt)[:, None]) % max(width, 1)  # each row's valid part first
    return np.take_along_axis(both, src, axis=1).astype(np.int64)


def _edge_stencils(edges: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(ne, K) node indices of the 1-rings of each edge's two ends (both ends included), padded with -1, and the
    (n, dmax) neighbours of every node, padded with -1."""
    pairs = np.concatenate([edges, edges[:, ::-1]])
    order = np.argsort(pairs[:, 0], kind="stable")
    pairs = pairs[order]
    deg = np.bincount(pairs[:, 0], minlength=n)
    start = np.concatenate([[0], np.cumsum(deg)])
    dmax = int(deg.max()) if n else 0
    ring = np.full((n, dmax), -1, dtype=np.int64)
    col = np.arange(len(pairs)) - start[pairs[:, 0]]
    ring[pairs[:, 0], col] = pairs[:, 1]
    both = np.concatenate([ring[edges[:, 0]], ring[edges[:, 1]]], axis=1)
    return _row_union(both, descending=True), ring


def _normal_slope_weights(x, edges, sten, t, nu, ell, held) -> tuple[np.ndarray, np.ndarray]:
    """Weights alpha (ne, K) with sum_k alpha_k w_k = dw/dnu at the edge midpoint, exact for quadratic w, and
    the edges whose quadratic fit is singular.

    Weighted least squares over the stencil (weight 1 / (1 + (r/l)^2)); an edge with both ends held fits a plane
    through its held stencil nodes only. Falls back to a plane fit where the quadratic fit is singular (its
    design's singular values spread by more than 1 / ``SV_RATIO``).
    """
    valid = sten >= 0
    mid = 0.5 * (_rows(x, edges[:, 0]) + _rows(x, edges[:, 1]))
    d = _rows(x, np.maximum(sten, 0)) - mid[:, None, :]
    u, v = np.einsum("ekj,ej->ek", d, t), np.einsum("ekj,ej->ek", d, nu)
    wgt = 1.0 / (1.0 + (u * u + v * v) / (ell * ell)[:, None])
    alpha = np.zeros(sten.shape)
    singular = np.zeros(len(sten), dtype=bool)
    use_held = held.sum(axis=1) >= 3
    rows = np.flatnonzero(valid.any(axis=1) & ~use_held)  # the quadratic fit over the whole stencil
    if len(rows):
        w = np.where(valid[rows], wgt[rows], 0.0)
        slope, ok = _fit(u[rows], v[rows], ell[rows], w, 6, SV_RATIO)
        if not ok.all():  # a plane instead
            flat = np.flatnonzero(~ok)
            slope[flat] = _fit(u[rows[flat]], v[rows[flat]], ell[rows[flat]], w[flat], 3, RCOND)[0]
        alpha[rows], singular[rows] = slope, ~ok
    rows = np.flatnonzero(use_held)  # a plane through the held nodes
    if len(rows):
        w = np.where(held[rows], wgt[rows], 0.0)
        alpha[rows] = _fit(u[rows], v[rows], ell[rows], w, 3, RCOND)[0]
    return alpha, singular


def _fit(u, v, ell, w, cols: int, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Row 2 (the v coefficient) of pinv(A) sqrt(W), A = sqrt(W) Q the weighted design of the first ``cols``
    monomials at the stencil coordinates u, v (m, K) [m], weights w (m, K) (0 off the stencil), pinv's cut-off
    ``RCOND``: (weights (m, K) [1/m], full (m,): the singular values of A spread by less than 1 / ``ratio``).

    The normal equations of the design in coordinates scaled by l where they settle both to rounding
    (:func:`_scaled_fit`), SVD elsewhere."""
    slope, settled = plate_kernels.scaled_fit(u / ell[:, None], v / ell[:, None], ell, w, cols, ratio, COND_MAX)
    slope /= ell[:, None]
    full = settled.copy()
    rest = np.flatnonzero(~settled)
    if len(rest):
        sw = np.sqrt(w[rest])[:, :, None]
        ur, vr = u[rest], v[rest]
        q = np.stack([c * ur**p * vr**e for p, e, c in _MONOMIALS[:cols]], axis=-1) * sw
        slope[rest] = np.linalg.pinv(q, rcond=RCOND)[:, 2, :] * sw[:, :, 0]
        sv = np.linalg.svd(q, compute_uv=False)
        full[rest] = sv[:, -1] > ratio * sv[:, 0]
    return slope, full


def _scaled_fit(us, vs, ell, w, cols: int, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """The normal-equation weights of :func:`_fit` in scaled coordinates us = u/l, vs = v/l (the slope per unit
    of l) and where they settle the fit: the Cholesky factorisation of G = Q^T W Q went through, its estimated
    condition number tr(G) tr(G^-1) is below ``COND_MAX`` (the weights then within about COND_MAX eps of the
    pseudo-inverse's) and the singular values of the unscaled design (Gram matrix D G D, D = diag(l^(p+q))) spread
    by less than 1 / ``ratio`` for sure: sigma_max^2 lies in [max diag, trace] of D G D, 1/sigma_min^2 in that
    of D^-1 G^-1 D^-1."""
    mono = _MONOMIALS[:cols]
    up = [np.ones_like(us)]
    vp = [np.ones_like(vs)]
    for _ in range(4 if cols == 6 else 2):
        up.append(up[-1] * us)
        vp.append(vp[-1] * vs)
    wu = [w * a for a in up]
    moment = {}
    for pa, qa, _ in mono:
        for pb, qb, _ in mono:
            p, q = pa + pb, qa + qb
            if (p, q) not in moment:
                moment[p, q] = np.einsum("mk,mk->m", wu[p], vp[q])
    g = [[ca * cb * moment[pa + pb, qa + qb] for pb, qb, cb in mono] for pa, qa, ca in mono]
    low, ok = _cholesky(g)
    inv = _inverse_rows(low)  # g^-1 [i][j] for j <= i
    gi = lambda i, j: inv[max(i, j)][min(i, j)]  # noqa: E731
    tr, tri = sum(g[i][i] for i in range(cols)), sum(gi(i, i) for i in range(cols))
    ok &= tr * tri < COND_MAX
    scale = [ell ** (2 * (p + q)) for p, q, _ in mono]  # D^2
    big = [g[i][i] * scale[i] for i in range(cols)]
    small = [gi(i, i) / scale[i] for i in range(cols)]
    lo = 1.0 / (sum(big) * sum(small))  # (sigma_min / sigma_max)^2 >= lo
    ok &= lo > ratio * ratio * (1.0 + 1e-6)
    slope = sum((gi(2, j) * c)[:, None] * up[p] * vp[q] for j, (p, q, c) in enumerate(mono)) * w
    return slope, ok


def _cholesky(g: list) -> tuple[list, np.ndarray]:
    """The lower Cholesky factor L[i][j] (j <= i) of the SPD matrices g[i][j] (each an (m,) array) and where it
    went through (every pivot above 1e-12 of its diagonal entry; elsewhere L is finite but meaningless)."""
    c = len(g)
    low = [[None] * (i + 1) for i in range(c)]
    ok = np.ones(len(g[0][0]), dtype=bool)
    for j in range(c):
        s = g[j][j] - sum(low[j][k] * low[j][k] for k in range(j))
        good = s > 1e-12 * g[j][j]
        ok &= good
        low[j][j] = np.sqrt(np.where(good, s, 1.0))
        for i in range(j + 1, c):
            low[i][j] = (g[i][j] - sum(low[i][k] * low[j][k] for k in range(j))) / low[j][j]
    return low, ok


def _inverse_rows(low: list) -> list:
    """(L L^T)^-1 [i][j], j <= i, from the lower factor L (lists of (m,) arrays)."""
    c = len(low)
    m = [[None] * (i + 1) for i in range(c)]  # M = L^-1, lower triangular
    for i in range(c):
        m[i][i] = 1.0 / low[i][i]
        for j in range(i):
            m[i][j] = -sum(low[i][k] * m[k][j] for k in range(j, i)) / low[i][i]
    return [[sum(m[k][i] * m[k][j] for k in range(i, c)) for j in range(i + 1)] for i in range(c)]


def _widen(x, edges, sten, rings, singular, t, nu, ell):
    """The widened stencils of the ``singular`` edges, the union of the 1-rings of their stencil nodes (ascending,
    padded with -1), their slope weights and the row of every edge in them (-1: not widened)."""
    rows = np.flatnonzero(singular)
    where = np.full(len(edges), -1, dtype=np.int64)
    if not len(rows):
        return np.full((1, 1), -1, dtype=np.int64), np.zeros((1, 1)), where
    start, ring = rings
    s = sten[rows]
    nodes = np.unique(s[s >= 0])
    deg = np.diff(start)[nodes]
    col = np.arange(int(deg.max()))
    has = col[None, :] < deg[:, None]
    pad = np.full(has.shape, -1, dtype=np.int64)  # the neighbours of each stencil node
    pad[has] = ring[(start[nodes][:, None] + col[None, :])[has]]
    around = np.where(s[:, :, None] >= 0, pad[np.searchsorted(nodes, np.maximum(s, 0))], -1).reshape(len(rows), -1)
    sub = _row_union(np.concatenate([s, around], axis=1), descending=False)
    a_sub, _ = _normal_slope_weights(x, edges[rows], sub, t[rows], nu[rows], ell[rows], np.zeros(sub.shape, bool))
    where[rows] = np.arange(len(rows))
    return sub, a_sub, where

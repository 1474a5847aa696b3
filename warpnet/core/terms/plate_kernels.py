"""Warp kernels (float64, on the CPU) of :mod:`warpnet.core.terms.plate_operator`'s per-element loops: the normal
equations of the edges' slope fits (:data:`FIT_FUNC`: the Gram matrix, its Cholesky factor and inverse, the condition
checks and the slope weights of one edge; run per edge by the fused kernel of :mod:`warpnet.core.terms.plate_edges`
and by :func:`scaled_fit` on the host's rows) and the triangles' stencil assembly (one thread per triangle: its three
edges' gradients, a node's terms summed in column order, the nodes sorted). Each kernel computes what its NumPy
definition in ``plate_operator`` says, element by element, so the results agree to float64 rounding. The plate's
rest curvature (:func:`curvature`, one thread per triangle) is :meth:`.PlateBending.curvature`'s the same way.

The host arrays are passed without copies (``wp.array(..., copy=False)``); a launch on the CPU releases the GIL, so
the chunks of :func:`warpnet.core.threads.chunked` run side by side on every core.
"""

from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

_mat66d = wp.types.matrix(shape=(6, 6), dtype=wp.float64)
_vec6d = wp.types.vector(length=6, dtype=wp.float64)
_vec3l = wp.types.vector(length=3, dtype=wp.int64)
_DEVICE = "cpu"


@wp.func
def _monomials(us: wp.float64, vs: wp.float64) -> _vec6d:
    """1, u, v, u^2/2, u v, v^2/2 (plate_operator's _MONOMIALS)."""
    half = wp.float64(0.5)
    return _vec6d(wp.float64(1.0), us, vs, half * us * us, us * vs, half * vs * vs)


@wp.func
def _degree(i: int) -> wp.float64:
    """p + q of monomial i."""
    if i == 0:
        return wp.float64(0.0)
    if i < 3:
        return wp.float64(1.0)
    return wp.float64(2.0)


def _fit_func(cols: int):
    """The normal-equation fit of the first ``cols`` monomials (loops over them unrolled) as a function: row ``r`` of
    the scaled coordinates ``us``, ``vs`` and weights ``w`` (its first ``count`` entries), the edge length ``ell``;
    writes the weights (before the division by l) into row ``e`` of ``slope`` and returns whether the fit settled
    (plate_operator._scaled_fit)."""
    COLS = wp.constant(cols)

    @wp.func
    def fit(
        us: wp.array2d(dtype=wp.float64),
        vs: wp.array2d(dtype=wp.float64),
        w: wp.array2d(dtype=wp.float64),
        r: int,
        count: int,
        ell: wp.float64,
        ratio2: wp.float64,
        cond_max: wp.float64,
        slope: wp.array2d(dtype=wp.float64),
        e: int,
    ) -> int:
        zero = wp.float64(0.0)
        one = wp.float64(1.0)
        # G = Q^T W Q over the first ``cols`` monomials (lower triangle)
        g = _mat66d()
        for k in range(count):
            wk = w[r, k]
            q = _monomials(us[r, k], vs[r, k])
            for i in range(COLS):
                for j in range(COLS):
                    g[i, j] = g[i, j] + wk * q[i] * q[j]
        # Cholesky G = L L^T; a pivot at or below 1e-12 of its diagonal entry fails
        good = int(1)  # noqa: UP018 (a variable, not a constant)
        low = _mat66d()
        for j in range(COLS):
            s = g[j, j]
            for k in range(COLS):  # low[j, k] = 0 for k >= j so far: the sum over k < j
                s = s - low[j, k] * low[j, k]
            if not (s > wp.float64(1e-12) * g[j, j]):
                good = 0
                s = one
            low[j, j] = wp.sqrt(s)
            for i in range(COLS):
                if i > j:
                    v = g[i, j]
                    for k in range(COLS):  # low[j, k] = 0 for k > j, low[i, j] = 0 so far
                        v = v - low[i, k] * low[j, k]
                    low[i, j] = v / low[j, j]
        # M = L^-1 (lower), G^-1 = M^T M
        m = _mat66d()
        for i in range(COLS):
            m[i, i] = one / low[i, i]
            for j in range(COLS):
                if j < i:
                    s = zero
                    for k in range(COLS):  # m[k, j] = 0 for k < j, low[i, k] = 0 for k > i, m[i, j] = 0 so far
                        s = s + low[i, k] * m[k, j]
                    m[i, j] = -s / low[i, i]
        gi = _mat66d()
        for i in range(COLS):
            for j in range(COLS):
                s = zero
                for k in range(COLS):  # m[k, i] = 0 for k < i
                    s = s + m[k, i] * m[k, j]
                gi[i, j] = s
        tr = zero
        tri = zero
        big = zero
        small = zero
        for i in range(COLS):
            d2 = wp.pow(ell, wp.float64(2.0) * _degree(i))  # D^2
            tr = tr + g[i, i]
            tri = tri + gi[i, i]
            big = big + g[i, i] * d2
            small = small + gi[i, i] / d2
        if not (tr * tri < cond_max):
            good = 0
        if not (one / (big * small) > ratio2 * wp.float64(1.000001)):
            good = 0
        for k in range(count):
            q = _monomials(us[r, k], vs[r, k])
            s = zero
            for j in range(COLS):
                s = s + gi[2, j] * q[j]
            slope[e, k] = s * w[r, k]
        return good

    return fit


FIT_FUNC = {cols: _fit_func(cols) for cols in (3, 6)}
"""The fit functions of 3 (plane) and 6 (quadratic) monomials (:func:`_fit_func`)."""


def _fit_kernel(cols: int):
    """The fit kernel of the first ``cols`` monomials: one thread per row, every entry of the row."""
    fit_row = FIT_FUNC[cols]

    @wp.kernel
    def fit(
        us: wp.array2d(dtype=wp.float64),
        vs: wp.array2d(dtype=wp.float64),
        w: wp.array2d(dtype=wp.float64),
        ell: wp.array(dtype=wp.float64),
        ratio2: wp.float64,
        cond_max: wp.float64,
        slope: wp.array2d(dtype=wp.float64),
        ok: wp.array(dtype=wp.int32),
    ):
        e = wp.tid()
        ok[e] = fit_row(us, vs, w, e, us.shape[1], ell[e], ratio2, cond_max, slope, e)

    return fit


_FIT = {cols: _fit_kernel(cols) for cols in (3, 6)}


def scaled_fit(us, vs, ell, w, cols: int, ratio: float, cond_max: float) -> tuple[np.ndarray, np.ndarray]:
    """plate_operator._scaled_fit's (slope (m, K), settled (m,)) by the kernel of :func:`_fit_kernel`."""
    m, width = us.shape
    slope = np.zeros((m, width))
    ok = np.zeros(m, dtype=np.int32)
    if m:
        arrays = [wrap(np.ascontiguousarray(a, dtype=np.float64), wp.float64) for a in (us, vs, w, ell)]
        wp.launch(
            _FIT[cols],
            dim=m,
            inputs=[*arrays, float(ratio * ratio), float(cond_max)],
            outputs=[wrap(slope, wp.float64), wrap(ok, wp.int32)],
            device=_DEVICE,
        )
    return slope, ok.astype(bool)


@wp.func
def _sym(g: wp.vec3d, e1: wp.vec3d, e2: wp.vec3d, o1: wp.float64, o2: wp.float64, w: wp.float64) -> wp.vec3d:
    """The Voigt (S11, S22, S12) of w sym(g (x) o) in the frame (E1, E2) (plate_operator._sym)."""
    g1 = wp.dot(g, e1)
    g2 = wp.dot(g, e2)
    return w * wp.vec3d(g1 * o1, g2 * o2, wp.float64(0.5) * (g1 * o2 + g2 * o1))


@wp.func
def _entry(pos: int, cnt: int, desc: int) -> int:
    """The column of an edge's ``pos``-th smallest stencil node (its ``cnt`` nodes first in the row, in descending
    order if ``desc``, else ascending)."""
    if desc != 0:
        return cnt - 1 - pos
    return pos


@wp.func
def _node(sten: wp.array2d(dtype=wp.int64), wide: wp.array2d(dtype=wp.int64), tab: int, row: wp.int64, col: int):
    """Stencil node ``col`` of row ``row`` of the 1-ring table (``tab`` 0) or the widened one (``tab`` 1)."""
    if tab != 0:
        return wide[row, col]
    return sten[row, col]


@wp.func
def _weight(
    alpha: wp.array2d(dtype=wp.float64), walpha: wp.array2d(dtype=wp.float64), tab: int, row: wp.int64, col: int
):
    """Its weight alpha."""
    if tab != 0:
        return walpha[row, col]
    return alpha[row, col]


@wp.kernel
def _triangle_kernel(
    x: wp.array(dtype=wp.vec3d),
    tri: wp.array2d(dtype=wp.int64),
    nhat: wp.array(dtype=wp.vec3d),
    e1: wp.array(dtype=wp.vec3d),
    e2: wp.array(dtype=wp.vec3d),
    area: wp.array(dtype=wp.float64),
    inv: wp.array2d(dtype=wp.int64),
    edges: wp.array2d(dtype=wp.int64),
    sten: wp.array2d(dtype=wp.int64),
    alpha: wp.array2d(dtype=wp.float64),
    wide: wp.array2d(dtype=wp.int64),
    walpha: wp.array2d(dtype=wp.float64),
    widx: wp.array(dtype=wp.int64),
    tan: wp.array(dtype=wp.vec3d),
    nu: wp.array(dtype=wp.vec3d),
    ell: wp.array(dtype=wp.float64),
    fixed: wp.array(dtype=wp.uint8),
    base: int,
    start: wp.array(dtype=wp.int64),
    write: int,
    out_node: wp.array(dtype=wp.int64),
    out_coef: wp.array(dtype=wp.vec3d),
    count: wp.array(dtype=wp.int32),
):
    # the divergence theorem S_T = (1/A_T) sum_i l_i sym(g_i (x) o_i), g_i the gradient of edge i of T,
    # g = sum_k alpha_k w_k nu + (w_b - w_a)/l t, o_i its outward normal; a node's contributions summed.
    # The first pass (write 0) counts the nodes; the second writes them and their coefficients.
    t = base + wp.tid()
    if write != 0 and count[t] <= 0:
        return
    # per slot i (the edge opposite vertex i): its edge, its stencil's table, row, length and order, and with
    # ``write`` the parts along nu and t / l
    pnu = wp.mat33d()
    pt = wp.mat33d()
    ed = _vec3l()
    tab = wp.vec3i()
    row = _vec3l()
    cnt = wp.vec3i()
    desc = wp.vec3i()
    pos = wp.vec3i()
    for i in range(3):
        e = inv[t, i]
        ed[i] = e
        row[i] = e
        width = sten.shape[1]
        if widx[e] >= wp.int64(0):
            tab[i] = 1
            row[i] = widx[e]
            width = wide.shape[1]
        c = int(0)  # noqa: UP018 (a variable, not a constant)
        while c < width:
            if _node(sten, wide, tab[i], row[i], c) < wp.int64(0):
                break
            c += 1
        cnt[i] = c
        if c > 1:
            if _node(sten, wide, tab[i], row[i], 0) > _node(sten, wide, tab[i], row[i], 1):
                desc[i] = 1
        if write != 0:
            nh = nhat[t]
            f1 = e1[t]
            f2 = e2[t]
            p = tri[t, (i + 1) % 3]
            q = tri[t, (i + 2) % 3]
            side = x[q] - x[p]
            o = wp.cross(side, nh)
            o = o / wp.length(o)
            o1 = wp.dot(o, f1)
            o2 = wp.dot(o, f2)
            w = wp.length(side) / area[t]
            pnu[i] = _sym(nu[e], f1, f2, o1, o2, w)
            pt[i] = _sym(tan[e] / ell[e], f1, f2, o1, o2, w)
    # merge the three sorted stencils; a node's terms in column order: slot 0's stencil entry, its ends (-t/l at a,
    # +t/l at b), then slot 1's, slot 2's
    big = wp.int64(9223372036854775807)
    out = int(0)  # noqa: UP018 (a variable, not a constant)
    ends = int(0)  # noqa: UP018 (a variable, not a constant)
    free = int(0)  # noqa: UP018 (a variable, not a constant)
    while True:
        low = big
        for i in range(3):
            if pos[i] < cnt[i]:
                low = wp.min(low, _node(sten, wide, tab[i], row[i], _entry(pos[i], cnt[i], desc[i])))
        if low == big:
            break
        acc = wp.vec3d()
        for i in range(3):
            if pos[i] < cnt[i]:
                col = _entry(pos[i], cnt[i], desc[i])
                if _node(sten, wide, tab[i], row[i], col) == low:
                    if write != 0:
                        acc = acc + _weight(alpha, walpha, tab[i], row[i], col) * pnu[i]
                    pos[i] = pos[i] + 1
            if edges[ed[i], 0] == low:
                acc = acc - pt[i]
                ends += 1
            if edges[ed[i], 1] == low:
                acc = acc + pt[i]
                ends += 1
        if write != 0:
            out_node[start[t] + wp.int64(out)] = low
            out_coef[start[t] + wp.int64(out)] = acc
        if fixed[low] == wp.uint8(0):
            free = 1
        out += 1
    if write == 0:
        if ends != 6:  # an edge's ends lie in its stencil by construction
            out = -1
        elif free == 0:  # held nodes only: the triangle is dropped
            out = 0
        count[t] = out


def triangle_stencils(x, tri, frames, inv, stencils, fixed, chunk: int):
    """The CSR (start, node, coef) of the triangles' stencils (sorted by node) and the indices of the kept triangles
    (those with a free node), by :func:`_triangle_kernel`: a pass that counts each triangle's nodes, then one that
    writes them; each over chunks of ``chunk`` triangles on every core (:func:`warpnet.core.threads.chunked`).
    ``frames`` = (unit normal, E1, E2, area) of the triangles, ``inv`` (f, 3) their edges, ``stencils`` = (edges,
    1-ring stencil nodes (ne, K), their alpha, widened stencil nodes (nw, K'), their alpha, the row of each edge in
    the widened table or -1, t, nu, l) of all edges, ``fixed`` the held nodes."""
    from ..threads import chunked

    f = len(tri)
    vec = lambda a: wrap(np.ascontiguousarray(a, dtype=np.float64), wp.vec3d)  # noqa: E731
    idx = lambda a: wrap(np.ascontiguousarray(a, dtype=np.int64), wp.int64)  # noqa: E731
    real = lambda a: wrap(np.ascontiguousarray(a, dtype=np.float64), wp.float64)  # noqa: E731
    nhat, e1, e2, area = frames
    edges, sten, alpha, wide, walpha, widx, t, nu, ell = stencils
    args = [vec(x), idx(tri), vec(nhat), vec(e1), vec(e2), real(area), idx(inv), idx(edges), idx(sten), real(alpha)]
    args += [idx(wide), real(walpha), idx(widx), vec(t), vec(nu), real(ell)]
    args += [wrap(np.asarray(fixed).view(np.uint8), wp.uint8)]
    count = np.zeros(f, dtype=np.int32)
    offset = np.zeros(f, dtype=np.int64)
    out = [np.zeros(0, dtype=np.int64), np.zeros((0, 3))]

    def launch(write):
        outs = [wrap(out[0], wp.int64), wrap(out[1], wp.vec3d), wrap(count, wp.int32)]
        run = lambda s: wp.launch(  # noqa: E731
            _triangle_kernel,
            dim=min(chunk, f - s),
            inputs=[*args, s, wrap(offset, wp.int64), write],
            outputs=outs,
            device=_DEVICE,
        )
        chunked(run, f, chunk)

    if f:
        launch(0)
    if (count < 0).any():
        raise ValueError(f"triangles[{int(np.argmin(count))}]: an edge's end is not in its stencil")
    kept = np.flatnonzero(count > 0)
    start = np.concatenate([[0], np.cumsum(count[kept], dtype=np.int64)])
    offset[kept] = start[:-1]
    out[:] = [np.empty(int(start[-1]), dtype=np.int64), np.empty((int(start[-1]), 3))]
    if len(kept):
        launch(1)
    return start, out[0], out[1], kept


@wp.kernel
def _curvature_kernel(
    x: wp.array(dtype=wp.vec3d),
    tri: wp.array2d(dtype=wp.int64),
    start: wp.array(dtype=wp.int64),
    node: wp.array(dtype=wp.int64),
    coef: wp.array(dtype=wp.vec3d),
    base: int,
    out: wp.array(dtype=wp.vec3d),
):
    # S_T = sum_k c_k (n_T . (x_k - x_T0)), n_T the unit normal of T at x (warpnet.core.terms.plate)
    t = base + wp.tid()
    x0 = x[tri[t, 0]]
    nn = wp.cross(x[tri[t, 1]] - x0, x[tri[t, 2]] - x0)
    n = nn / wp.length(nn)
    s = wp.vec3d()
    for k in range(int(start[t]), int(start[t + 1])):
        s = s + coef[k] * wp.dot(n, x[node[k]] - x0)
    out[t] = s


def curvature(x, tri, start, node, coef, chunk: int) -> np.ndarray:
    """PlateBending.curvature's S_T (f, 3) at positions ``x`` (n, 3) by :func:`_curvature_kernel`: chunks of
    ``chunk`` triangles on every core, each writing its own rows."""
    from ..threads import chunked

    f = len(tri)
    out = np.zeros((f, 3))
    vec = lambda a: wrap(np.ascontiguousarray(a, dtype=np.float64), wp.vec3d)  # noqa: E731
    idx = lambda a: wrap(np.ascontiguousarray(a, dtype=np.int64), wp.int64)  # noqa: E731
    args = [vec(x), idx(tri), idx(start), idx(node), vec(coef)]
    res = wrap(out, wp.vec3d)
    run = lambda s: wp.launch(  # noqa: E731
        _curvature_kernel, dim=min(chunk, f - s), inputs=[*args, s], outputs=[res], device=_DEVICE
    )
    chunked(run, f, chunk)
    return out


def wrap(a: np.ndarray, dtype) -> wp.array:
    """A Warp view of the contiguous host array ``a`` (no copy)."""
    if not a.flags.c_contiguous:
        raise ValueError("plate kernels: a host array is not contiguous")
    return wp.array(a, dtype=dtype, device=_DEVICE, copy=False)

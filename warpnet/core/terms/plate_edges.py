"""Warp kernels (float64, on the CPU) of :mod:`warpnet.core.terms.plate_operator`'s per-edge set-up before the
stencil assembly, one thread per edge: its frame (t, nu, l), its 1-ring stencil (the sorted union of its two ends'
neighbours) and the normal-equation fit of its slope weights (:data:`warpnet.core.terms.plate_kernels.FIT_FUNC`, the
function the fit kernel of the widened edges runs). Each computes what the NumPy of ``plate_operator`` it replaced
did, element by element, so the results agree to float64 rounding; a fit the normal equations cannot settle is left
to the host (its status 2).

The host arrays are passed without copies; the chunks of :func:`warpnet.core.threads.chunked` run side by side on
every core (a launch on the CPU releases the GIL).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..threads import chunked
from .plate_kernels import FIT_FUNC, wrap

wp.set_module_options({"enable_backward": False})

_FIT3, _FIT6 = FIT_FUNC[3], FIT_FUNC[6]
_DEVICE = "cpu"


@wp.kernel
def _slot_keys(tri: wp.array2d(dtype=wp.int64), n: wp.int64, base: int, key: wp.array(dtype=wp.int64)):
    # slot i of triangle t (the edge from v_{i+1} to v_{i+2}): min * n + max of its ends
    t = base + wp.tid()
    for i in range(3):
        p = tri[t, (i + 1) % 3]
        q = tri[t, (i + 2) % 3]
        key[3 * t + i] = wp.min(p, q) * n + wp.max(p, q)


@wp.kernel
def _heads(key: wp.array(dtype=wp.int64), order: wp.array(dtype=wp.int64), base: int, head: wp.array(dtype=wp.int64)):
    # 1 where the sorted keys start an edge
    j = base + wp.tid()
    head[j] = wp.int64(1)
    if j > 0:
        if key[order[j]] == key[order[j - 1]]:
            head[j] = wp.int64(0)


@wp.func
def _forward(tri: wp.array2d(dtype=wp.int64), s: wp.int64) -> int:
    """1 if slot s = 3 t + i runs from its lower node to its higher one."""
    t = s // wp.int64(3)
    i = int(s % wp.int64(3))
    if tri[t, (i + 1) % 3] < tri[t, (i + 2) % 3]:
        return 1
    return 0


@wp.kernel
def _edge_kernel(
    tri: wp.array2d(dtype=wp.int64),
    key: wp.array(dtype=wp.int64),
    order: wp.array(dtype=wp.int64),
    rank: wp.array(dtype=wp.int64),
    n: wp.int64,
    base: int,
    inv: wp.array(dtype=wp.int64),
    edges: wp.array2d(dtype=wp.int64),
    faces: wp.array2d(dtype=wp.int64),
    flag: wp.array(dtype=wp.int32),
):
    # sorted slot j: its edge rank[j] - 1; an edge's first slot writes the edge, its triangles and its flag (1: more
    # than two triangles, 2: two wound the same way)
    j = base + wp.tid()
    s = order[j]
    e = rank[j] - wp.int64(1)
    inv[s] = e
    if j > 0:
        if rank[j - 1] == rank[j]:
            return
    k = key[s]
    edges[e, 0] = k // n
    edges[e, 1] = k % n
    faces[e, 0] = s // wp.int64(3)
    faces[e, 1] = wp.int64(-1)
    flag[e] = 0
    m = order.shape[0]
    if j + 1 < m:
        if rank[j + 1] == rank[j]:
            s2 = order[j + 1]
            faces[e, 1] = s2 // wp.int64(3)
            if _forward(tri, s) == _forward(tri, s2):
                flag[e] = 2
            if j + 2 < m:
                if rank[j + 2] == rank[j]:
                    flag[e] = 1


@wp.func
def _at(ring: wp.array(dtype=wp.int64), i: wp.int64, first: wp.int64) -> wp.int64:
    """ring[i] while i >= first, else -1 (below every node)."""
    if i >= first:
        return ring[i]
    return wp.int64(-1)


@wp.func
def _next(ring: wp.array(dtype=wp.int64), i: wp.int64, j: wp.int64, fa: wp.int64, fb: wp.int64):
    """One step of the descending merge of two ascending neighbour lists ring[fa..i] and ring[fb..j]: the next
    distinct node (-1 when both are used up) and the two positions after it."""
    va = _at(ring, i, fa)
    vb = _at(ring, j, fb)
    v = wp.max(va, vb)
    if v >= wp.int64(0):
        if va == v:
            i -= wp.int64(1)
        if vb == v:
            j -= wp.int64(1)
    return v, i, j


@wp.kernel
def _frame_kernel(
    x: wp.array(dtype=wp.vec3d),
    nhat: wp.array(dtype=wp.vec3d),
    edges: wp.array2d(dtype=wp.int64),
    faces: wp.array2d(dtype=wp.int64),
    ring_start: wp.array(dtype=wp.int64),
    ring: wp.array(dtype=wp.int64),
    base: int,
    tan: wp.array(dtype=wp.vec3d),
    nu: wp.array(dtype=wp.vec3d),
    ell: wp.array(dtype=wp.float64),
    count: wp.array(dtype=wp.int32),
):
    # t along (a -> b), N the mean normal of the edge's one or two triangles, nu = N x t; the stencil's size
    e = base + wp.tid()
    a = edges[e, 0]
    b = edges[e, 1]
    d = x[b] - x[a]
    length = wp.length(d)
    t = d / length
    n = nhat[faces[e, 0]]
    if faces[e, 1] >= wp.int64(0):
        n = n + nhat[faces[e, 1]]
    n = n / wp.length(n)
    v = wp.cross(n, t)
    tan[e] = t
    nu[e] = v / wp.length(v)
    ell[e] = length
    # the 1-ring stencil: the union of the neighbours of a and b (each in the other's list)
    i = ring_start[a + wp.int64(1)] - wp.int64(1)
    j = ring_start[b + wp.int64(1)] - wp.int64(1)
    c = int(0)  # noqa: UP018 (a variable, not a constant)
    while True:
        node, i, j = _next(ring, i, j, ring_start[a], ring_start[b])
        if node < wp.int64(0):
            break
        c += 1
    count[e] = c


@wp.kernel
def _fit_kernel(
    x: wp.array(dtype=wp.vec3d),
    edges: wp.array2d(dtype=wp.int64),
    ring_start: wp.array(dtype=wp.int64),
    ring: wp.array(dtype=wp.int64),
    tan: wp.array(dtype=wp.vec3d),
    nu: wp.array(dtype=wp.vec3d),
    ell: wp.array(dtype=wp.float64),
    fixed: wp.array(dtype=wp.uint8),
    quad_ratio2: wp.float64,
    plane_ratio2: wp.float64,
    cond_max: wp.float64,
    bound: wp.float64,
    base: int,
    sten: wp.array2d(dtype=wp.int64),
    alpha: wp.array2d(dtype=wp.float64),
    us: wp.array2d(dtype=wp.float64),
    vs: wp.array2d(dtype=wp.float64),
    w: wp.array2d(dtype=wp.float64),
    status: wp.array(dtype=wp.int32),
):
    # the 1-ring stencil (descending, padded with -1), the stencil coordinates u, v in the edge frame at its
    # midpoint, scaled by l, and the weights 1 / (1 + (r/l)^2); the quadratic fit over the whole stencil, or a plane
    # through the held nodes of an edge with both ends held (three of them at least). Status: 0 fitted, 1 fitted
    # and to be widened (l sum |alpha| above ``bound`` without a held plane), 2 not settled (for the host)
    r = wp.tid()
    e = base + r
    a = edges[e, 0]
    b = edges[e, 1]
    i = ring_start[a + wp.int64(1)] - wp.int64(1)
    j = ring_start[b + wp.int64(1)] - wp.int64(1)
    c = int(0)  # noqa: UP018 (a variable, not a constant)
    while True:
        node, i, j = _next(ring, i, j, ring_start[a], ring_start[b])
        if node < wp.int64(0):
            break
        sten[e, c] = node
        c += 1
    for k in range(c, sten.shape[1]):
        sten[e, k] = wp.int64(-1)
    one = wp.float64(1.0)
    mid = wp.float64(0.5) * (x[a] + x[b])
    length = ell[e]
    both = int(0)  # noqa: UP018 (a variable, not a constant)
    if fixed[a] != wp.uint8(0) and fixed[b] != wp.uint8(0):
        both = 1
    held = int(0)  # noqa: UP018 (a variable, not a constant)
    for k in range(c):
        s = sten[e, k]
        d = x[s] - mid
        u = wp.dot(d, tan[e])
        v = wp.dot(d, nu[e])
        us[r, k] = u / length
        vs[r, k] = v / length
        w[r, k] = one / (one + (u * u + v * v) / (length * length))
        if both != 0 and fixed[s] != wp.uint8(0):
            held += 1
    ok = int(0)  # noqa: UP018 (a variable, not a constant)
    if held >= 3:
        for k in range(c):
            if fixed[sten[e, k]] == wp.uint8(0):
                w[r, k] = wp.float64(0.0)
        ok = _FIT3(us, vs, w, r, c, length, plane_ratio2, cond_max, alpha, e)
    else:
        ok = _FIT6(us, vs, w, r, c, length, quad_ratio2, cond_max, alpha, e)
    if ok == 0:
        status[e] = 2
        return
    total = wp.float64(0.0)
    for k in range(c):
        alpha[e, k] = alpha[e, k] / length
        total += wp.abs(alpha[e, k])
    status[e] = 0
    if held < 3 and length * total > bound:
        status[e] = 1


def edge_list(tri: np.ndarray, n: int, chunk: int):
    """(edges (ne, 2) sorted by (a, b), a < b; the edge of each slot (f, 3); each edge's two triangles in triangle
    order (ne, 2), -1 where it has one; its flag (ne,): 1 more than two triangles, 2 two wound the same way; the
    sorted edge index of every sorted slot (3 f,), non-decreasing) of the triangles ``tri`` (f, 3) of ``n`` nodes: the
    slots' keys and the edges' records by kernels, the one stable argsort of the keys on the host."""
    f = len(tri)
    m = 3 * f
    key = np.empty(m, dtype=np.int64)
    tri_w = wrap(tri, wp.int64)
    chunked(lambda s: _launch(_slot_keys, min(chunk, f - s), [tri_w, n, s], [wrap(key, wp.int64)]), f, chunk)
    order = np.argsort(key, kind="stable")  # a slot's triangle order kept within an edge
    rank = np.empty(m, dtype=np.int64)
    args = [wrap(key, wp.int64), wrap(order, wp.int64)]
    chunked(lambda s: _launch(_heads, min(chunk, m - s), [*args, s], [wrap(rank, wp.int64)]), m, chunk)
    np.cumsum(rank, out=rank)
    ne = int(rank[-1]) if m else 0
    inv, edges, faces = np.empty(m, dtype=np.int64), np.empty((ne, 2), dtype=np.int64), np.empty((ne, 2), np.int64)
    flag = np.empty(ne, dtype=np.int32)
    args = [tri_w, *args, wrap(rank, wp.int64), n]
    outs = [wrap(inv, wp.int64), wrap(edges, wp.int64), wrap(faces, wp.int64), wrap(flag, wp.int32)]
    chunked(lambda s: _launch(_edge_kernel, min(chunk, m - s), [*args, s], outs), m, chunk)
    return edges, inv.reshape(f, 3), faces, flag, rank


def edge_frames(x, nhat, edges, faces, ring_start, ring, chunk: int):
    """(t (ne, 3), nu (ne, 3), l (ne,), the size of each edge's 1-ring stencil (ne,)) of the ``edges`` (ne, 2), their
    triangles ``faces`` (ne, 2; -1 for none) and the nodes' ascending neighbour lists (CSR ``ring_start``, ``ring``)."""
    ne = len(edges)
    t, nu, ell, count = np.empty((ne, 3)), np.empty((ne, 3)), np.empty(ne), np.empty(ne, dtype=np.int32)
    args = [wrap(x, wp.vec3d), wrap(nhat, wp.vec3d), wrap(edges, wp.int64), wrap(faces, wp.int64)]
    args += [wrap(ring_start, wp.int64), wrap(ring, wp.int64)]
    outs = [wrap(t, wp.vec3d), wrap(nu, wp.vec3d), wrap(ell, wp.float64), wrap(count, wp.int32)]
    chunked(lambda s: _launch(_frame_kernel, min(chunk, ne - s), [*args, s], outs), ne, chunk)
    return t, nu, ell, count


def edge_fits(x, edges, rings, frame, fixed, width: int, constants, chunk: int):
    """(stencils (ne, ``width``) descending and padded with -1, slope weights alpha (ne, ``width``), status (ne,))
    of every edge by :func:`_fit_kernel`; ``rings`` = (ring_start, ring), ``frame`` = (t, nu, l), ``constants`` =
    (the quadratic and the plane fits' singular-value ratios, the largest condition number, the slope bound)."""
    ne = len(edges)
    sten, alpha, status = np.empty((ne, width), dtype=np.int64), np.zeros((ne, width)), np.empty(ne, dtype=np.int32)
    quad, plane, cond_max, bound = constants
    args = [wrap(x, wp.vec3d), wrap(edges, wp.int64), wrap(rings[0], wp.int64), wrap(rings[1], wp.int64)]
    args += [wrap(frame[0], wp.vec3d), wrap(frame[1], wp.vec3d), wrap(frame[2], wp.float64)]
    args += [wrap(np.asarray(fixed).view(np.uint8), wp.uint8), quad * quad, plane * plane, cond_max, bound]

    def run(s):
        m = min(chunk, ne - s)
        scratch = [wrap(np.empty((m, width)), wp.float64) for _ in range(3)]  # u/l, v/l, w of the chunk
        outs = [wrap(sten, wp.int64), wrap(alpha, wp.float64), *scratch, wrap(status, wp.int32)]
        _launch(_fit_kernel, m, [*args, s], outs)

    chunked(run, ne, chunk)
    return sten, alpha, status


def _launch(kernel, dim: int, inputs: list, outputs: list) -> None:
    wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=_DEVICE)

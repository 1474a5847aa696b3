"""Warp kernels (float64) of the sheet terms' Gershgorin row bounds sum_j |K_ij| of the rest stiffness, the
``stiffness_rows`` of :class:`.Membrane` (its triangles and, with smoothing, its node strains:
:mod:`warpnet.core.terms.membrane_nodal`) and of :class:`~warpnet.core.terms.plate.PlateBending`, which
:func:`~warpnet.core.stability.critical_time_step` adds up. One thread per element (a triangle, or a node of the
smoothed membrane) adds its rows into the (n, 3) sums with ``wp.atomic_add``; each kernel computes what the term's
docstring defines, element by element, so the sums agree with a per-element float64 loop to rounding.

On the CPU a launch is serial and its atomic adds are plain additions, so :func:`row_sums` gives every worker thread
its own (n, 3) sums, launches the elements in chunks on the workers side by side (a CPU launch releases the GIL) and
adds the workers' sums at the end; on a CUDA device it is one launch. The host arrays are passed without copies on
the CPU.
"""

from __future__ import annotations

import sys
import threading

import numpy as np
import warp as wp

from ..threads import cores, thread_map

wp.set_module_options({"enable_backward": False})

CHUNK = 32768
"""Elements per CPU launch."""

_LOAD = threading.Lock()  # the terms' rows may be asked for side by side: the module is compiled or loaded once


@wp.func
def _corner_gradient(di: wp.mat22d, a: int) -> wp.vec2d:
    """d(xi_1, xi_2)/dx_a of a triangle's corner a (Dm^-1 = ``di``): -(row 0 + row 1), row 0, row 1."""
    if a == 0:
        return wp.vec2d(-(di[0, 0] + di[1, 0]), -(di[0, 1] + di[1, 1]))
    if a == 1:
        return wp.vec2d(di[0, 0], di[0, 1])
    return wp.vec2d(di[1, 0], di[1, 1])


@wp.kernel
def _membrane_rows(
    tri: wp.array2d(dtype=wp.int64),
    dm_inv: wp.array(dtype=wp.mat22d),
    e1: wp.array(dtype=wp.vec3d),
    weft: wp.array(dtype=wp.vec3d),
    yarn: wp.array(dtype=wp.vec2d),
    law: wp.array(dtype=wp.vec4d),
    area: wp.array(dtype=wp.float64),
    yarn_scale: wp.float64,
    base: int,
    rows: wp.array(dtype=wp.vec3d),
):
    # A B^T C' B of the triangle, B = d eps/dx at rest (rows: L times those of (E11, E22, 2 E12)), C' the law with
    # its yarn part (C11, C12, C22) scaled by ``yarn_scale``; node a's row sums of |.| into rows[tri[t, a]]
    t = base + wp.tid()
    di = dm_inv[t]
    f1 = e1[t]
    f2 = weft[t]  # F's columns at rest
    c = yarn[t][0]
    s = yarn[t][1]
    b0 = wp.mat33d()  # row a: the block of node a (3 components) of B's row 0 (warp), 1 (weft), 2 (shear)
    b1 = wp.mat33d()
    b2 = wp.mat33d()
    for a in range(3):
        g = _corner_gradient(di, a)
        u = g[0] * f1
        v = g[1] * f2
        b0[a] = u
        b1[a] = v
        b2[a] = (g[0] * f2 + g[1] * f1 - c * (u + v)) / s
    k = law[t]
    c11 = yarn_scale * k[0]
    c12 = yarn_scale * k[1]
    c22 = yarn_scale * k[2]
    cb0 = c11 * b0 + c12 * b1  # C' B
    cb1 = c12 * b0 + c22 * b1
    cb2 = k[3] * b2
    for a in range(3):
        r = wp.vec3d()
        for i in range(3):
            acc = wp.float64(0.0)
            for q in range(3):
                for j in range(3):
                    acc += wp.abs(area[t] * (b0[a, i] * cb0[q, j] + b1[a, i] * cb1[q, j] + b2[a, i] * cb2[q, j]))
            r[i] = acc
        wp.atomic_add(rows, int(tri[t, a]), r)


@wp.func
def _yarn_rows(
    tri: wp.array2d(dtype=wp.int64),
    dm_inv: wp.array(dtype=wp.mat22d),
    e1: wp.array(dtype=wp.vec3d),
    weft: wp.array(dtype=wp.vec3d),
    t: wp.int64,
    j: wp.int64,
    w: wp.float64,
):
    """w dE11/dx_j and w dE22/dx_j at rest of triangle t (zero where j is not one of its nodes)."""
    u = wp.vec3d()
    v = wp.vec3d()
    for a in range(3):
        if tri[t, a] == j:
            g = _corner_gradient(dm_inv[t], a)
            u = w * (g[0] * e1[t])
            v = w * (g[1] * weft[t])
    return u, v


@wp.func
def _seen(tri: wp.array2d(dtype=wp.int64), ring: wp.array(dtype=wp.int64), first: int, k: int, j: wp.int64) -> int:
    """1 if node j belongs to one of the triangles ring[first:k], else 0."""
    for m in range(first, k):
        t = ring[m]
        if tri[t, 0] == j or tri[t, 1] == j or tri[t, 2] == j:
            return 1
    return 0


@wp.func
def _node_entry(
    tri: wp.array2d(dtype=wp.int64),
    dm_inv: wp.array(dtype=wp.mat22d),
    e1: wp.array(dtype=wp.vec3d),
    weft: wp.array(dtype=wp.vec3d),
    area: wp.array(dtype=wp.float64),
    ring: wp.array(dtype=wp.int64),
    k: int,
    last: int,
    j: wp.int64,
    inv_area: wp.float64,
):
    """|B_n| at node j: the absolute node strain gradients sum_T (A_T/3)/A_n dE_T/dx_j over the triangles ring[k:last]
    of node n (the earlier ones do not hold j), dE11 and dE22."""
    u = wp.vec3d()
    v = wp.vec3d()
    for m in range(k, last):
        t = ring[m]
        du, dv = _yarn_rows(tri, dm_inv, e1, weft, t, j, (area[t] / wp.float64(3.0)) * inv_area)
        u += du
        v += dv
    return wp.vec3d(wp.abs(u[0]), wp.abs(u[1]), wp.abs(u[2])), wp.vec3d(wp.abs(v[0]), wp.abs(v[1]), wp.abs(v[2]))


@wp.kernel
def _node_rows(
    tri: wp.array2d(dtype=wp.int64),
    dm_inv: wp.array(dtype=wp.mat22d),
    e1: wp.array(dtype=wp.vec3d),
    weft: wp.array(dtype=wp.vec3d),
    area: wp.array(dtype=wp.float64),
    ring_start: wp.array(dtype=wp.int64),
    ring: wp.array(dtype=wp.int64),
    node_area: wp.array(dtype=wp.float64),
    inv_node_area: wp.array(dtype=wp.float64),
    node_law: wp.array(dtype=wp.vec3d),
    base: int,
    rows: wp.array(dtype=wp.vec3d),
):
    # node n's A_n |B_n|^T |C_n| |B_n| 1 (warpnet.core.terms.membrane_nodal.NodeAverage.stiffness_rows), B_n's entry at
    # each node j of n's triangles ring[first:last] summed before its absolute value; pass 1 the l1 norms of its
    # two rows, pass 2 the rows of every j
    n = base + wp.tid()
    first = int(ring_start[n])
    last = int(ring_start[n + 1])
    inv = inv_node_area[n]
    l0 = wp.float64(0.0)
    l1 = wp.float64(0.0)
    for k in range(first, last):
        t = ring[k]
        for a in range(3):
            j = tri[t, a]
            if _seen(tri, ring, first, k, j) == 0:
                u, v = _node_entry(tri, dm_inv, e1, weft, area, ring, k, last, j, inv)
                l0 += u[0] + u[1] + u[2]
                l1 += v[0] + v[1] + v[2]
    c = node_law[n]
    c0 = wp.abs(c[0])
    c1 = wp.abs(c[1])
    c2 = wp.abs(c[2])
    s0 = node_area[n] * (c0 * l0 + c1 * l1)
    s1 = node_area[n] * (c1 * l0 + c2 * l1)
    for k in range(first, last):
        t = ring[k]
        for a in range(3):
            j = tri[t, a]
            if _seen(tri, ring, first, k, j) == 0:
                u, v = _node_entry(tri, dm_inv, e1, weft, area, ring, k, last, j, inv)
                wp.atomic_add(rows, int(j), u * s0 + v * s1)


@wp.kernel
def _plate_rows(
    x: wp.array(dtype=wp.vec3d),
    tri: wp.array2d(dtype=wp.int64),
    start: wp.array(dtype=wp.int64),
    node: wp.array(dtype=wp.int64),
    coef: wp.array(dtype=wp.vec3d),
    rigidity: wp.array(dtype=wp.vec4d),
    area: wp.array(dtype=wp.float64),
    base: int,
    rows: wp.array(dtype=wp.vec3d),
):
    # stencil entry l of triangle t: A sum_m |c_l . C c_m| |n| |n|_1 into rows[node_l], n the unit normal at rest
    t = base + wp.tid()
    x0 = x[tri[t, 0]]
    nn = wp.cross(x[tri[t, 1]] - x0, x[tri[t, 2]] - x0)
    nh = nn / wp.length(nn)
    nh = wp.vec3d(wp.abs(nh[0]), wp.abs(nh[1]), wp.abs(nh[2]))
    w = nh * (nh[0] + nh[1] + nh[2])
    r = rigidity[t]  # (D11, D12, D22, 4 D66)
    first = int(start[t])
    last = int(start[t + 1])
    for l in range(first, last):
        cl = coef[l]
        acc = wp.float64(0.0)
        for m in range(first, last):
            cm = coef[m]
            rc = wp.vec3d(r[0] * cm[0] + r[1] * cm[1], r[1] * cm[0] + r[2] * cm[1], r[3] * cm[2])
            acc += wp.abs(wp.dot(cl, rc))
        wp.atomic_add(rows, int(node[l]), (area[t] * acc) * w)


def _array(a: np.ndarray, dtype, device) -> wp.array:
    """``a`` as a Warp array of ``dtype`` on ``device``: a view without a copy on the CPU."""
    a = np.ascontiguousarray(a, dtype=np.int64 if dtype is wp.int64 else np.float64)
    return wp.array(a, dtype=dtype, device=device, copy=not device.is_cpu)


def row_sums(kernel, count: int, node_count: int, inputs: list, device="cpu") -> np.ndarray:
    """The (node_count, 3) float64 sums that ``kernel(*inputs, base, rows)`` adds up over its ``count`` elements
    (module docstring): one launch on a CUDA ``device``; on the CPU chunks of :data:`CHUNK` elements on every
    core, each worker into its own sums."""
    dev = wp.get_device(device)
    if count == 0:
        return np.zeros((node_count, 3))
    with _LOAD:  # before any launch, and before the threads launch
        wp.load_module(sys.modules[__name__], device=dev)
    if not dev.is_cpu:
        rows = wp.zeros(node_count, dtype=wp.vec3d, device=dev)
        wp.launch(kernel, dim=count, inputs=[*inputs, 0], outputs=[rows], device=dev)
        return rows.numpy()
    chunks = list(range(0, count, CHUNK))
    workers = min(cores(), len(chunks))

    def work(w: int) -> np.ndarray:
        out = np.zeros((node_count, 3))
        rows = wp.array(out, dtype=wp.vec3d, device=dev, copy=False)
        for s in chunks[w::workers]:
            wp.launch(kernel, dim=min(CHUNK, count - s), inputs=[*inputs, s], outputs=[rows], device=dev)
        return out

    parts = thread_map(work, range(workers))
    total = parts[0]
    for p in parts[1:]:
        total += p
    return total


def membrane_rows(term, node_count: int, yarn_scale: float, device="cpu") -> np.ndarray:
    """The triangles' part (n, 3) of a Membrane ``term``'s rows, its yarn law scaled by ``yarn_scale``."""
    dev = wp.get_device(device)
    inputs = [
        _array(term.triangles, wp.int64, dev),
        _array(term.dm_inv, wp.mat22d, dev),
        _array(term.e1, wp.vec3d, dev),
        _array(term.weft, wp.vec3d, dev),
        _array(term.yarn, wp.vec2d, dev),
        _array(term.stiffness, wp.vec4d, dev),
        _array(term.area, wp.float64, dev),
        float(yarn_scale),
    ]
    return row_sums(_membrane_rows, term.count, node_count, inputs, dev)


def node_rows(term, device="cpu") -> np.ndarray:
    """The node strains' part (n, 3) of a smoothed Membrane ``term``'s rows (without the weight a)."""
    dev = wp.get_device(device)
    avg = term.nodes
    n = avg.node_count
    ring, ring_start = avg.node_triangles, avg.node_start  # each node's triangles, in ascending order
    inputs = [
        _array(term.triangles, wp.int64, dev),
        _array(term.dm_inv, wp.mat22d, dev),
        _array(term.e1, wp.vec3d, dev),
        _array(term.weft, wp.vec3d, dev),
        _array(term.area, wp.float64, dev),
        _array(ring_start, wp.int64, dev),
        _array(ring, wp.int64, dev),
        _array(avg.node_area, wp.float64, dev),
        _array(avg.inv_node_area, wp.float64, dev),
        _array(avg.node_law, wp.vec3d, dev),
    ]
    return row_sums(_node_rows, n, n, inputs, dev)


def plate_rows(term, x: np.ndarray, device="cpu") -> np.ndarray:
    """A PlateBending ``term``'s rows (n, 3) at rest positions ``x``."""
    dev = wp.get_device(device)
    inputs = [
        _array(x, wp.vec3d, dev),
        _array(term.triangles, wp.int64, dev),
        _array(term.stencil_start, wp.int64, dev),
        _array(term.stencil_node, wp.int64, dev),
        _array(term.stencil_coef, wp.vec3d, dev),
        _array(term.voigt, wp.vec4d, dev),
        _array(term.area, wp.float64, dev),
    ]
    return row_sums(_plate_rows, term.count, len(x), inputs, dev)

"""The membrane's per-triangle host work in float64 Warp kernels on the CPU's cores: the sheet terms' rest frames (one
kernel: the unit normal and twice the area, the material frame (E1 the warp direction projected on the triangle,
E2 = n x E1: :func:`warpnet.core.terms.sheet_term.material_frame`), the membrane's yarn frame and Dm^-1 in its
oblique coordinates: :func:`warpnet.core.terms.membrane.membrane_frames`), and the membrane's state S at given
positions (:meth:`warpnet.core.terms.membrane.Membrane.stress`; its node averages on the host). Each computes what
its NumPy definition does, triangle by triangle, so the results agree to float64 rounding. The frame kernel also
marks the triangles that the definitions' checks refuse (zero area, a warp normal to the triangle, a weft too close
to the warp); the callers then run the NumPy definition, whose ValueError names the first of them.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..threads import chunked
from .plate_kernels import wrap

wp.set_module_options({"enable_backward": False})

CHUNK = 1 << 16
"""Triangles per launch."""
ZERO_AREA, NO_WARP, BAD_WEFT = wp.constant(1), wp.constant(2), wp.constant(4)
"""The flags of the refused triangles."""


@wp.kernel
def _frames_kernel(
    x: wp.array(dtype=wp.vec3d),
    tri: wp.array2d(dtype=wp.int64),
    warp_dir: wp.array(dtype=wp.vec3d),
    weft_dir: wp.array(dtype=wp.vec3d),
    has_weft: int,
    min_angle: wp.float64,
    base: int,
    nhat: wp.array(dtype=wp.vec3d),
    area2: wp.array(dtype=wp.float64),
    e1: wp.array(dtype=wp.vec3d),
    e2: wp.array(dtype=wp.vec3d),
    weft: wp.array(dtype=wp.vec3d),
    yarn: wp.array(dtype=wp.vec2d),
    dm_inv: wp.array(dtype=wp.mat22d),
    flag: wp.array(dtype=wp.int32),
):
    t = base + wp.tid()
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    x0 = x[tri[t, 0]]
    d1 = x[tri[t, 1]] - x0
    d2 = x[tri[t, 2]] - x0
    nn = wp.cross(d1, d2)
    a2 = wp.length(nn)
    n = nn / a2
    nhat[t] = n
    area2[t] = a2
    bad = int(0)  # noqa: UP018 (a variable, not a constant)
    if a2 <= wp.float64(1e-300):
        bad = bad | ZERO_AREA
    # E1: the warp projected on the plane, normalised; E2 = n x E1
    d = warp_dir[t]
    p = d - wp.dot(d, n) * n
    pn = wp.length(p)
    if pn < wp.float64(1e-9) * wp.max(wp.length(d), wp.float64(1e-300)):
        bad = bad | NO_WARP
    f1 = p / pn
    f2 = wp.cross(n, f1)
    e1[t] = f1
    e2[t] = f2
    # the weft b = c E1 + s E2, s > 0 (membrane.yarn_frame); E2 itself without one
    c = zero
    s = one
    b = f2
    if has_weft != 0:
        w = weft_dir[t]
        c = wp.dot(w, f1)
        s = wp.dot(w, f2)
        r = wp.sqrt(c * c + s * s)
        rr = one
        if r > zero:
            rr = r
        sign = zero
        if s > zero:
            sign = one
        elif s < zero:
            sign = -one
        c = sign * c / rr
        s = wp.abs(s) / rr
        angle = wp.degrees(wp.atan2(s, wp.abs(c)))  # between the yarn lines, in [0, 90]
        if not (angle >= min_angle) or not (r > wp.float64(1e-9) * wp.length(w)):
            bad = bad | BAD_WEFT
        b = c * f1 + s * f2
    weft[t] = b
    yarn[t] = wp.vec2d(c, s)
    # Dm = [[p, q], [r, u]] in the oblique coordinates (d = xi_1 a + xi_2 b), inverted in closed form
    xr = wp.dot(d1, f2) / s
    xp = wp.dot(d1, f1) - c * xr
    xu = wp.dot(d2, f2) / s
    xq = wp.dot(d2, f1) - c * xu
    det = xp * xu - xq * xr
    dm_inv[t] = wp.mat22d(xu / det, -xq / det, -xr / det, xp / det)
    flag[t] = bad


def triangle_frames(x, tri, directions, weft=None, min_angle: float = 0.0):
    """(unit normals (f, 3), twice the areas (f,), E1, E2 (f, 3), the unit weft (f, 3), (cos, sin) of the yarn angle
    (f, 2), Dm^-1 (f, 2, 2), the flags of the refused triangles (f,)) of the triangles ``tri`` at positions ``x``
    with the warp ``directions`` (f, 3) and the weft ``weft`` ((f, 3), or None: E2), float64."""
    f = len(tri)
    out = [np.empty((f, 3)), np.empty(f), np.empty((f, 3)), np.empty((f, 3)), np.empty((f, 3)), np.empty((f, 2))]
    out += [np.empty((f, 2, 2)), np.empty(f, dtype=np.int32)]
    if f == 0:
        return out
    vec = lambda a: wrap(np.ascontiguousarray(a, dtype=np.float64), wp.vec3d)  # noqa: E731
    d = vec(np.broadcast_to(directions, (f, 3)))
    w = d if weft is None else vec(np.broadcast_to(weft, (f, 3)))
    args = [vec(x), wrap(np.ascontiguousarray(tri, dtype=np.int64), wp.int64), d, w, int(weft is not None)]
    types = (wp.vec3d, wp.float64, wp.vec3d, wp.vec3d, wp.vec3d, wp.vec2d, wp.mat22d, wp.int32)
    outs = [wrap(a, dt) for a, dt in zip(out, types, strict=True)]
    chunked(lambda s: _launch(_frames_kernel, min(CHUNK, f - s), [*args, float(min_angle), s], outs), f, CHUNK)
    return out


@wp.kernel
def _strain_kernel(
    x: wp.array(dtype=wp.vec3d),
    tri: wp.array2d(dtype=wp.int64),
    dm_inv: wp.array(dtype=wp.mat22d),
    yarn: wp.array(dtype=wp.vec2d),
    base: int,
    eps: wp.array(dtype=wp.vec3d),
):
    # F = [x1 - x0, x2 - x0] Dm^-1 = [f1, f2]; eps = ((f1.f1 - 1)/2, (f2.f2 - 1)/2, (f1.f2 - c - c (e11 + e22)) / s)
    t = base + wp.tid()
    x0 = x[tri[t, 0]]
    d1 = x[tri[t, 1]] - x0
    d2 = x[tri[t, 2]] - x0
    di = dm_inv[t]
    f1 = d1 * di[0, 0] + d2 * di[1, 0]
    f2 = d1 * di[0, 1] + d2 * di[1, 1]
    c = yarn[t][0]
    s = yarn[t][1]
    half = wp.float64(0.5)
    one = wp.float64(1.0)
    e11 = half * (wp.dot(f1, f1) - one)
    e22 = half * (wp.dot(f2, f2) - one)
    eps[t] = wp.vec3d(e11, e22, (wp.dot(f1, f2) - c - c * (e11 + e22)) / s)


@wp.kernel
def _state_kernel(
    tri: wp.array2d(dtype=wp.int64),
    eps: wp.array(dtype=wp.vec3d),
    law: wp.array(dtype=wp.vec4d),
    yarn: wp.array(dtype=wp.vec2d),
    node_stress: wp.array(dtype=wp.vec2d),
    blend: wp.float64,
    smoothed: int,
    base: int,
    out: wp.array(dtype=wp.vec3d),
):
    # sigma = C eps (its yarn part a Sbar + (1 - a) C eps with smoothing, Sbar the mean of the three nodes' C_n E_n),
    # S = L^T sigma, then S in the orthonormal frame (Membrane.stress)
    t = base + wp.tid()
    e = eps[t]
    m = law[t]
    s0 = m[0] * e[0] + m[1] * e[1]
    s1 = m[1] * e[0] + m[2] * e[1]
    s2 = m[3] * e[2]
    if smoothed != 0:
        sb = (node_stress[tri[t, 0]] + node_stress[tri[t, 1]] + node_stress[tri[t, 2]]) / wp.float64(3.0)
        keep = wp.float64(1.0) - blend
        s0 = blend * sb[0] + keep * s0
        s1 = blend * sb[1] + keep * s1
    c = yarn[t][0]
    s = yarn[t][1]
    k = c / s
    p0 = s0 - k * s2
    p1 = s1 - k * s2
    p2 = s2 / s
    out[t] = wp.vec3d(p0 + c * (wp.float64(2.0) * p2 + c * p1), s * s * p1, s * (p2 + c * p1))


@wp.kernel
def _node_sum_kernel(
    start: wp.array(dtype=wp.int64),
    triangles: wp.array(dtype=wp.int64),
    values: wp.array2d(dtype=wp.float64),
    weight: wp.array(dtype=wp.float64),
    scale: wp.array(dtype=wp.float64),
    base: int,
    out: wp.array2d(dtype=wp.float64),
):
    # node i: sum over its triangles t (ascending) of weight_t values_t, times scale_i
    i = base + wp.tid()
    for k in range(values.shape[1]):
        s = wp.float64(0.0)
        for c in range(int(start[i]), int(start[i + 1])):
            t = triangles[c]
            p = values[t, k] * weight[t]
            s = s + p
        out[i, k] = s * scale[i]


def node_sums(start: np.ndarray, triangles: np.ndarray, values: np.ndarray, weight: np.ndarray, scale: np.ndarray):
    """(n, k): scale_i sum_{t of node i} weight_t values_t (k,), the triangles of node i ``triangles[start[i]:start[i
    + 1]]`` ascending (the order in which ``np.bincount`` adds the corners of a triangle-major corner list)."""
    n, k = len(start) - 1, values.shape[1]
    out = np.empty((n, k))
    args = [wrap(start, wp.int64), wrap(triangles, wp.int64), wrap(np.ascontiguousarray(values), wp.float64)]
    args += [wrap(np.ascontiguousarray(weight), wp.float64), wrap(scale, wp.float64)]
    chunked(lambda s: _launch(_node_sum_kernel, min(CHUNK, n - s), [*args, s], [wrap(out, wp.float64)]), n, CHUNK)
    return out


def membrane_state(term, x: np.ndarray) -> np.ndarray:
    """:meth:`.Membrane.stress` of the Membrane ``term`` at positions ``x`` (n, 3), (f, 3): the triangles' strains and
    stresses by float64 kernels on every core, the node averages of the smoothed yarn strain on the host."""
    f = term.count
    eps, out = np.empty((f, 3)), np.empty((f, 3))
    if f == 0:
        return out
    tri = wrap(np.ascontiguousarray(term.triangles, dtype=np.int64), wp.int64)
    yarn = wrap(np.ascontiguousarray(term.yarn), wp.vec2d)
    args = [wrap(np.ascontiguousarray(x, dtype=np.float64), wp.vec3d), tri, wrap(term.dm_inv, wp.mat22d), yarn]
    chunked(lambda s: _launch(_strain_kernel, min(CHUNK, f - s), [*args, s], [wrap(eps, wp.vec3d)]), f, CHUNK)
    smoothed = term.nodes is not None
    node = term.nodes.node_stress(eps[None, :, :2])[0] if smoothed else np.zeros((1, 2))
    args = [tri, wrap(eps, wp.vec3d), wrap(term.stiffness, wp.vec4d), yarn, wrap(np.ascontiguousarray(node), wp.vec2d)]
    args += [float(term.smoothing), int(smoothed)]
    chunked(lambda s: _launch(_state_kernel, min(CHUNK, f - s), [*args, s], [wrap(out, wp.vec3d)]), f, CHUNK)
    return out


def _launch(kernel, dim: int, inputs: list, outputs: list) -> None:
    wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device="cpu")

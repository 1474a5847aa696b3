"""The sheet terms' per-triangle rest frames in one float64 Warp kernel on the CPU's cores: the unit normal and twice
the area, the material frame (E1 the warp direction projected on the triangle, E2 = n x E1:
:func:`warpnet.core.terms.sheet_term.material_frame`), and the membrane's yarn frame and Dm^-1 in its oblique
coordinates (:func:`warpnet.core.terms.membrane.membrane_frames`). It computes what those NumPy definitions do,
triangle by triangle, so the results agree to float64 rounding; it also marks the triangles that their checks
refuse (zero area, a warp normal to the triangle, a weft too close to the warp), and the callers then run the NumPy
definition, whose ValueError names the first of them.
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
    chunked(
        lambda s: wp.launch(
            _frames_kernel, dim=min(CHUNK, f - s), inputs=[*args, float(min_angle), s], outputs=outs, device="cpu"
        ),
        f,
        CHUNK,
    )
    return out

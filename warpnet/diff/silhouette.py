"""A smooth silhouette of a draped sheet seen from above, and the drape coefficient from it, with gradients.

The shadow of a drape held on a disk is star-shaped about the disk's axis: along each direction theta it reaches
out to a radius r(theta). Here r is sampled in ``bins`` angular bins theta_k = 2 pi k / K (width dtheta = 2 pi / K)
by a soft maximum of the radial distances rho_i of points (a mesh's nodes and points along its edges,
:func:`edge_samples`; or a target outline's points) from the axis, the positions projected on the horizontal plane
(z dropped, as :mod:`warpnet.cloth.measure` does):

    w_ik = 1 - S(|d_ik| / dtheta) for |d_ik| < dtheta, else 0      (d_ik: the point's angle less theta_k)
    r_k  = sum_i rho_i e_ik / sum_i e_ik,  e_ik = w_ik g_i exp((rho_i - m_k) / T)

with S(u) = 10 u^3 - 15 u^4 + 6 u^5 (0 at u = 0, 1 at u = 1, its first two derivatives 0 at both ends). r_k is a
softmax-weighted mean of the radii with temperature T [m]: the points within about T of the window's outermost one
decide it, r_k -> the largest rho_i of the window as T -> 0, and a ring of points at one radius R gives r_k = R
whatever T. The window weights are a partition of unity (a point between theta_k and theta_k+1 gives 1 - S to the
one and S to the other) and twice continuously differentiable, so r_k is a smooth function of the positions: a
point crossing from one bin to the next, or overtaking another as the outermost, moves r_k without a jump in it or
in its first two derivatives. The axis has no direction: g_i = S(rho_i / 4T) fades the points within 4 T of it out
(g = 1 beyond). m_k, the largest rho of the window, only keeps the exponentials in range (r_k does not depend on
it) and is taken off the tape.

The area inside the sampled outline is A = 1/2 sum_k r_k^2 dtheta, and the drape coefficient
DC = (A - A_disk) / (A_specimen - A_disk) (Cusick's, :func:`warpnet.cloth.measure.drape_coefficient`), with
A_specimen and A_disk the same area of the flat specimen and of the held triangles, so that the flat sheet gives 1
(:class:`warpnet.diff.targets.DrapeCoefficient`).

The window sums and the radii are float64 Warp kernels recorded on a :class:`warp.Tape`:
:meth:`Silhouette.radii_and_grad` returns dL/dX for a loss's dL/dr, which seeds the rollout's adjoint
(:meth:`~warpnet.diff.DifferentiableSimulator.backward`).
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
import warp as wp

from ..core.checks import as_float_array, count, positive


@wp.func
def _polar(p: wp.vec3d, center: wp.vec2d, dtheta: wp.float64, bins: int):
    """(rho, first bin k0, weight of k0, weight of k0 + 1) of a point; its angle lies in [theta_k0, theta_k0+1)."""
    dx = p[0] - center[0]
    dy = p[1] - center[1]
    rho = wp.sqrt(dx * dx + dy * dy)
    u = wp.atan2(dy, dx) / dtheta  # in [-K/2, K/2]; K added below 0 (not 2 pi: a kernel's float literal is float32)
    if u < wp.float64(0.0):
        u = u + wp.float64(bins)
    k0 = int(wp.floor(u))
    s = _step(u - wp.float64(k0))
    return rho, k0, wp.float64(1.0) - s, s


@wp.func
def _step(f: wp.float64):
    """S(f) = 10 f^3 - 15 f^4 + 6 f^5 on [0, 1]: 0 -> 1, its first two derivatives 0 at both ends."""
    return f * f * f * (wp.float64(10.0) + f * (wp.float64(-15.0) + wp.float64(6.0) * f))


@wp.func
def _sample(
    x: wp.array(dtype=wp.vec3d), a: wp.array(dtype=int), b: wp.array(dtype=int), t: wp.array(dtype=wp.float64), j: int
):
    """Sample point j: x[a] + t (x[b] - x[a])."""
    return x[a[j]] + t[j] * (x[b[j]] - x[a[j]])


@wp.kernel
def _window_max(
    x: wp.array(dtype=wp.vec3d),
    a: wp.array(dtype=int),
    b: wp.array(dtype=int),
    t: wp.array(dtype=wp.float64),
    center: wp.vec2d,
    dtheta: wp.float64,
    bins: int,
    peak: wp.array(dtype=wp.float64),
):
    j = wp.tid()
    rho, k0, w0, w1 = _polar(_sample(x, a, b, t, j), center, dtheta, bins)
    if rho > wp.float64(0.0):
        if w0 > wp.float64(0.0):
            wp.atomic_max(peak, k0 % bins, rho)
        if w1 > wp.float64(0.0):
            wp.atomic_max(peak, (k0 + 1) % bins, rho)


@wp.kernel
def _window_sums(
    x: wp.array(dtype=wp.vec3d),
    a: wp.array(dtype=int),
    b: wp.array(dtype=int),
    t: wp.array(dtype=wp.float64),
    center: wp.vec2d,
    dtheta: wp.float64,
    inv_t: wp.float64,
    core: wp.float64,
    bins: int,
    peak: wp.array(dtype=wp.float64),
    s0: wp.array(dtype=wp.float64),
    s1: wp.array(dtype=wp.float64),
):
    j = wp.tid()
    rho, k0, w0, w1 = _polar(_sample(x, a, b, t, j), center, dtheta, bins)
    if rho > wp.float64(0.0):
        ka = k0 % bins
        kb = (k0 + 1) % bins
        g = wp.float64(1.0)
        if rho < core:  # the axis has no direction: points near it fade out, smoothly
            g = _step(rho / core)
        ea = g * w0 * wp.exp((rho - peak[ka]) * inv_t)
        eb = g * w1 * wp.exp((rho - peak[kb]) * inv_t)
        wp.atomic_add(s0, ka, ea)
        wp.atomic_add(s1, ka, ea * rho)
        wp.atomic_add(s0, kb, eb)
        wp.atomic_add(s1, kb, eb * rho)


@wp.kernel
def _ratio(s0: wp.array(dtype=wp.float64), s1: wp.array(dtype=wp.float64), r: wp.array(dtype=wp.float64)):
    k = wp.tid()
    r[k] = s1[k] / s0[k]


def edge_samples(triangles, nodes, per_edge: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, b, t) of the sample points of a mesh: the nodes ``nodes`` (a = b, t = 0), then ``per_edge`` - 1 points
    evenly along every edge of ``triangles`` (t = 1/per_edge, ...). The outline of the projected triangles is made
    of pieces of their edges, so points along the edges follow it between the nodes."""
    tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    edges = np.unique(np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    steps = np.arange(1, count("per_edge", per_edge, minimum=1)) / per_edge
    nodes = np.asarray(nodes, dtype=np.int64)
    a = np.concatenate([nodes, np.repeat(edges[:, 0], len(steps))])
    b = np.concatenate([nodes, np.repeat(edges[:, 1], len(steps))])
    t = np.concatenate([np.zeros(len(nodes)), np.tile(steps, len(edges))])
    return a, b, t


class Silhouette:
    """The soft outline r_k (module docstring) of point sets about an axis.

    Args:
        center: the axis (x, y) [m].
        bins: K, the angular bins (at least 8).
        temperature: T [m], the soft maximum's length.
        device: where the kernels run.
    """

    def __init__(self, center, bins: int, temperature: float, device=None):
        self.center = as_float_array("center", center, (2,))
        self.bins = count("bins", bins, minimum=8)
        self.temperature = positive("temperature", temperature)
        self.dtheta = 2.0 * math.pi / self.bins
        self.device = wp.get_device(device)

    @property
    def angles(self) -> np.ndarray:
        """theta_k [rad]."""
        return np.arange(self.bins) * self.dtheta

    def area(self, r: np.ndarray) -> float:
        """1/2 sum r_k^2 dtheta [m^2]."""
        return 0.5 * self.dtheta * float(np.dot(r, r))

    def radii(self, points, samples=None, what: str = "points") -> np.ndarray:
        """r_k [m] of ``points`` ((n, 2) or (n, 3), z dropped), or of the ``samples`` (a, b, t) along them
        (:func:`edge_samples`); ``ValueError`` naming ``what`` and the first bin whose window holds no point."""
        return self._run(points, samples, what, None)[0]

    def radii_and_grad(self, points, grad_r, samples=None, what: str = "points") -> tuple[np.ndarray, np.ndarray]:
        """(r_k, dL/d(points) (n, 3)) for a loss L whose gradient dL/dr is ``grad_r(r)`` (K,)."""
        return self._run(points, samples, what, grad_r)

    def _run(self, points, samples, what: str, grad_r):
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 2 and p.shape[1] == 2:
            p = np.column_stack([p, np.zeros(len(p))])
        p = as_float_array(what, p, (-1, 3))
        if samples is None:
            samples = (np.arange(len(p)), np.arange(len(p)), np.zeros(len(p)))
        dev, k, grad = self.device, self.bins, grad_r is not None
        x = wp.array(p, dtype=wp.vec3d, device=dev, requires_grad=grad)
        a, b = (wp.array(np.asarray(v, dtype=np.int32), dtype=int, device=dev) for v in samples[:2])
        t = wp.array(np.asarray(samples[2], dtype=np.float64), dtype=wp.float64, device=dev)
        geometry = [a, b, t, wp.vec2d(*self.center), wp.float64(self.dtheta)]
        peak = wp.zeros(k, dtype=wp.float64, device=dev)
        wp.launch(_window_max, dim=len(t), inputs=[x, *geometry, k], outputs=[peak], device=dev)
        s0, s1, r = (wp.zeros(k, dtype=wp.float64, device=dev, requires_grad=grad) for _ in range(3))
        tape = wp.Tape() if grad else None
        inv_t = wp.float64(1.0 / self.temperature)
        with tape if grad else contextlib.nullcontext():
            wp.launch(
                _window_sums,
                dim=len(t),
                inputs=[x, *geometry, inv_t, wp.float64(4.0 * self.temperature), k, peak],
                outputs=[s0, s1],
                device=dev,
            )
            wp.launch(_ratio, dim=k, inputs=[s0, s1], outputs=[r], device=dev)
        empty = np.flatnonzero(s0.numpy() <= 0.0)
        if len(empty):
            j = int(empty[0])
            raise ValueError(
                f"{what}: the angular bin {j} of {k} (theta = {math.degrees(j * self.dtheta):.1f} deg about the axis "
                f"({self.center[0]:.4g}, {self.center[1]:.4g}) m) holds no point; use fewer bins"
            )
        radii = r.numpy()
        if not grad:
            return radii, None
        r.grad.assign(np.asarray(grad_r(radii), dtype=np.float64))
        tape.backward()
        return radii, x.grad.numpy()

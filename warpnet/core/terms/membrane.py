"""The membrane term of a sheet: constant-strain triangles with an orthotropic plane-stress law in the yarn frame,
the stress carried as state (docs/cloth_model.md).

**Yarn frame.** Each triangle has a unit warp a (E1, the warp direction projected on its rest plane) and a unit
weft b in the same plane, at a rest angle theta0 to the warp: c = cos theta0 = a . b, s = sin theta0 = b . E2 > 0
(E2 = n x E1). b is the weft direction given (the v lines of the UVs: warpnet.cloth.shell), or E2 itself (c = 0,
s = 1: orthogonal yarns). The rest triangle is written in the oblique coordinates (xi_1, xi_2) of X = X0 + xi_1 a +
xi_2 b, Dm = [X1 - X0, X2 - X0] in them, and F = [x1 - x0, x2 - x0] Dm^-1 = [f1, f2] (3 x 2): f1 = dx/dxi_1 is the
current warp element (of rest length 1), f2 the weft's. With the rest metric G = [[1, c], [c, 1]] the Green strain
E = (F^T F - G)/2 gives the yarn strains (for any UV scale: eps_a = E_uu / G_uu in the u, v coordinates)

    eps_a = E11 = (f1.f1 - 1)/2,   eps_b = E22 = (f2.f2 - 1)/2,   gamma = (2 E12 - c (E11 + E22)) / s,

gamma the shear: linearised, minus the change of the yarn angle (d cos theta = 2 dE12 - c (dE11 + dE22)); exactly
(cos theta - cos theta0)/sin theta0 when the yarns keep their lengths; 0 under a uniform dilation. It is linear in
E: eps = L e, e = (E11, E22, 2 E12), L = [[1, 0, 0], [0, 1, 0], [-c/s, -c/s, 1/s]]. The law (per unit width)

    sigma = C eps,   C = [[C11, C12, 0], [C12, C22, 0], [0, 0, G]],   W = sum_T A_T/2 eps . C eps,

is the tension law of eq. (44) for a sheet (d sigma/dt = C d eps/dt, integrated exactly), refreshed from the
geometry every substep like the edges' T; sigma = (warp tension, weft tension, shear stress) [N/m].

**Forces.** dW = A sigma . L de = A S : dE with the second Piola-Kirchhoff stress in the oblique coordinates
S = L^T sigma, Voigt (S11, S22, S12) = (sigma_a - (c/s) tau, sigma_b - (c/s) tau, tau / s); with dE = sym(F^T dF)
the forces are -A P Dm^-T, P = F S, the exact negative gradient. For orthogonal yarns (c = 0, s = 1) L = I and
every formula is the orthonormal frame's. A uniform strain is represented exactly on any triangulation (the patch
test), so stretch and shear do not depend on the mesh. Stiffness-proportional damping adds beta C d eps/dt to sigma
in the force (d eps/dt = L (f1.df1/dt, f2.df2/dt, f1.df2/dt + f2.df1/dt)).

**Tangent** (warpnet.core.terms.membrane_tangent). Along a direction d of the nodes (dF = [d1 - d0, d2 - d0] Dm^-1),
d^2 W = A (d eps . C d eps + S : dF^T dF), d eps = L sym(F^T dF): the Gauss-Newton part A d eps . C d eps is positive
semi-definite; the geometric part is kept with S (oblique components) projected on its non-negative eigenvalues,
still positive semi-definite (S : dF^T dF = sum_ij S_ij dF_i . dF_j >= 0 for S >= 0 in any basis).

**State.** ``state.terms["membrane"]`` is S in the orthonormal frame (E1, E2): S^ij g_i g_j with g_1 = a,
g_2 = c E1 + s E2, i.e. (S11 + c (2 S12 + c S22), s^2 S22, s (S12 + c S22)), the orthonormal case's S itself.

With ``smoothing`` a > 0 the warp and weft part of the energy is taken (with weight a) on node-averaged yarn strains
(eps_a, eps_b), which keeps a mesh whose edges do not follow the yarns from locking (warpnet.core.terms.membrane_nodal);
sigma's yarn part is then averaged over the triangle's three nodes, tau and the conversion to S unchanged.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..checks import as_float_array, vec3
from .frame_kernels import membrane_state, triangle_frames
from .membrane_nodal import (
    NodalArrays,
    NodeAverage,
    auto_blend,
    bind_nodal,
    check_smoothing,
    columns,
    launch_node_sums,
    orthonormal,
    piola,
    smoothed_stress,
    yarn_constants,
    yarn_rate,
    yarn_strain,
)
from .membrane_tangent import membrane_tangent, membrane_tangent_blocks
from .sheet_term import (
    SheetInput,
    SheetOutput,
    SheetTerm,
    damping_time,
    material_frame,
    orthotropic_law,
    voigt,
    voigt_np,
)

MIN_YARN_ANGLE = 10.0
"""The smallest rest angle [deg] between the warp and weft lines of a triangle (below it the weft is refused)."""


def yarn_frame(e1: np.ndarray, e2: np.ndarray, nhat: np.ndarray, weft) -> tuple[np.ndarray, np.ndarray]:
    """(b, (c, s)): the unit weft b (f, 3) of every triangle, ``weft`` ((f, 3), (3,) or None: E2) projected on its
    plane and turned so that b . E2 > 0, and (cos, sin) (f, 2) of its rest angle to the warp E1, b = c E1 + s E2;
    a ValueError names a weft within ``MIN_YARN_ANGLE`` degrees of the warp line (or normal to its triangle)."""
    f = len(e1)
    if weft is None:
        return e2.copy(), np.column_stack([np.zeros(f), np.ones(f)])
    w = np.broadcast_to(_checked_weft(weft, f), nhat.shape)
    c, s = np.einsum("ij,ij->i", w, e1), np.einsum("ij,ij->i", w, e2)
    r = np.hypot(c, s)
    c, s = np.sign(s) * c / np.where(r > 0, r, 1.0), np.abs(s) / np.where(r > 0, r, 1.0)
    angle = np.degrees(np.arctan2(s, np.abs(c)))  # between the yarn lines, in [0, 90]
    bad = np.flatnonzero(~(angle >= MIN_YARN_ANGLE) | ~(r > 1e-9 * np.linalg.norm(w, axis=1)))
    if len(bad):
        k = bad[0]
        raise ValueError(
            f"weft[{k}] = {w[k].tolist()}: crosses the warp of triangle {k} at {angle[k]:.3g} degrees "
            f"(at least {MIN_YARN_ANGLE:g} needed)"
        )
    return c[:, None] * e1 + s[:, None] * e2, np.column_stack([c, s])


def _checked_weft(weft, f: int) -> np.ndarray:
    return vec3("weft", weft) if np.ndim(weft) == 1 else as_float_array("weft", weft, (f, 3))


def rest_frames(positions, triangles, directions, weft=None):
    """:func:`membrane_frames` by the float64 kernel of :mod:`warpnet.core.terms.frame_kernels` on every core; where
    it refuses a triangle, by the NumPy definition (whose ValueError names the first)."""
    x, tri = np.asarray(positions, dtype=np.float64), np.asarray(triangles, dtype=np.int64)
    f = len(tri)
    w = None if weft is None else _checked_weft(weft, f)
    dirs = np.broadcast_to(np.asarray(directions, dtype=np.float64), (f, 3))
    _, area2, e1, e2, b, y, dm_inv, flag = triangle_frames(x, tri, dirs, w, MIN_YARN_ANGLE)
    if flag.any():
        return membrane_frames(x, tri, directions, weft)
    return 0.5 * area2, dm_inv, e1, e2, b, y


def membrane_frames(positions, triangles, directions, weft=None):
    """Rest area [m^2] (f,), Dm^-1 (f, 2, 2) of every triangle in its oblique yarn coordinates (module docstring),
    the orthonormal frame (E1, E2), the unit weft b and the yarn angle's (cos, sin) (:func:`yarn_frame`)."""
    x = np.ascontiguousarray(positions, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)
    x0 = np.take(x, tri[:, 0], axis=0)  # np.take: several times faster than fancy indexing for rows
    d1, d2 = np.take(x, tri[:, 1], axis=0) - x0, np.take(x, tri[:, 2], axis=0) - x0
    nn = np.cross(d1, d2)
    a2 = np.linalg.norm(nn, axis=1)
    bad = np.flatnonzero(a2 <= 1e-300)
    if len(bad):
        raise ValueError(f"triangles[{bad[0]}] = {tri[bad[0]].tolist()}: zero area")
    nhat = nn / a2[:, None]
    e1, e2 = material_frame(directions, nhat)
    b, y = yarn_frame(e1, e2, nhat, weft)
    xi = []  # d = xi_1 a + xi_2 b: d . E2 = s xi_2, d . E1 = xi_1 + c xi_2
    for d in (d1, d2):
        xi2 = np.einsum("ij,ij->i", d, e2) / y[:, 1]
        xi.append((np.einsum("ij,ij->i", d, e1) - y[:, 0] * xi2, xi2))
    (p, r), (q, t) = xi  # Dm = [[p, q], [r, t]], its inverse in closed form
    det = p * t - q * r
    dm_inv = np.empty((len(tri), 2, 2))
    dm_inv[:, 0, 0], dm_inv[:, 0, 1], dm_inv[:, 1, 0], dm_inv[:, 1, 1] = t / det, -q / det, -r / det, p / det
    return 0.5 * a2, dm_inv, e1, e2, b, y


@wp.struct
class MembraneArrays:
    """A membrane term on the device."""

    tri: wp.array(dtype=wp.vec3i)
    dm_inv: wp.array(dtype=wp.mat22)  # Dm^-1 [1/m]
    area: wp.array(dtype=float)  # rest area [m^2]
    stiffness: wp.array(dtype=wp.vec4)  # (C11, C12, C22, G) [N/m]
    yarn: wp.array(dtype=wp.vec4)  # (c, s, c/s, 1/s), c and s the cosine and sine of the rest yarn angle
    damping: float  # beta [s]


@wp.func
def _strain_stress(term: MembraneArrays, s: SheetInput, t: int):
    """F's columns, the yarn stresses C eps and (with damping) C d eps/dt of triangle t."""
    tn = term.tri[t]
    di = term.dm_inv[t]
    y = term.yarn[t]
    f1, f2 = columns(s.positions, tn, di)  # dx/dxi_1, dx/dxi_2: the current warp and weft elements
    c = term.stiffness[t]  # (C11, C12, C22, G)
    sigma = voigt(c, yarn_strain(f1, f2, y))
    rate = wp.vec3(0.0)
    if term.damping > 0.0 and s.write_forces != 0:  # the velocities are read only when there is damping
        g1, g2 = columns(s.velocities, tn, di)  # dF/dt
        rate = voigt(c, yarn_rate(f1, f2, g1, g2, y))
    return f1, f2, sigma, rate


@wp.func
def _add_forces(term: MembraneArrays, o: SheetOutput, t: int, f1: wp.vec3, f2: wp.vec3, sigma: wp.vec3):
    """The forces -A P Dm^-T, P = F S, of triangle t with the stress ``sigma`` (Voigt, oblique coordinates)."""
    tn = term.tri[t]
    di = term.dm_inv[t]
    p1 = sigma[0] * f1 + sigma[2] * f2  # P = F S
    p2 = sigma[2] * f1 + sigma[1] * f2
    a = term.area[t]
    h1 = -a * (p1 * di[0, 0] + p2 * di[0, 1])  # forces on nodes 1 and 2
    h2 = -a * (p1 * di[1, 0] + p2 * di[1, 1])
    wp.atomic_add(o.forces, tn[1], h1)
    wp.atomic_add(o.forces, tn[2], h2)
    wp.atomic_sub(o.forces, tn[0], h1 + h2)


@wp.kernel
def _membrane_forces(term: MembraneArrays, s: SheetInput, o: SheetOutput):
    t = wp.tid()
    f1, f2, sigma, rate = _strain_stress(term, s, t)
    y = term.yarn[t]
    o.state[t] = orthonormal(piola(sigma, y), y)
    if s.write_forces != 0:
        _add_forces(term, o, t, f1, f2, piola(sigma + term.damping * rate, y))


@wp.kernel
def _membrane_forces_smoothed(term: MembraneArrays, nodal: NodalArrays, s: SheetInput, o: SheetOutput):
    """The same with the yarn stress from the node strains (warpnet.core.terms.membrane_nodal), the node sums made."""
    t = wp.tid()
    f1, f2, own, own_rate = _strain_stress(term, s, t)
    sigma, rate = smoothed_stress(nodal, term.tri[t], own, own_rate)
    y = term.yarn[t]
    o.state[t] = orthonormal(piola(sigma, y), y)
    if s.write_forces != 0:
        _add_forces(term, o, t, f1, f2, piola(sigma + term.damping * rate, y))


class Membrane(SheetTerm):
    """The membrane term of a sheet (module docstring), an internal term of the model (``model.terms``).

    Args:
        positions: rest node positions [m], (n, 3).
        triangles: (f, 3) triangles.
        stiffness: (f, 4) or (4,) plane-stress (C11, C12, C22, G) [N/m] in each triangle's yarn frame.
        directions: (f, 3) or (3,) warp directions (E1).
        weft: (f, 3) or (3,) weft directions, each projected on its triangle (the yarn frame: module docstring;
            at least ``MIN_YARN_ANGLE`` degrees off the warp line), or None: the weft perpendicular to the warp.
        damping: stiffness-proportional damping time beta [s], >= 0.
        smoothing: the weight a in [0, 1] of the node-smoothed yarn strain in the yarn energy (0: every triangle
            its own strain; 1: node strains only; warpnet.core.terms.membrane_nodal), or "auto":
            1 - G / (2 sqrt(C11 C22)) (:func:`~warpnet.core.terms.membrane_nodal.auto_blend`). The shear stays per
            triangle.
    """

    name = "membrane"
    kernel = _membrane_forces

    def __init__(
        self,
        positions,
        triangles,
        stiffness,
        directions,
        *,
        weft=None,
        damping: float = 0.0,
        smoothing: float | str = 0.0,
    ):
        tri = np.asarray(triangles, dtype=np.int64)
        f = len(tri)
        c = orthotropic_law("membrane stiffness", stiffness, f, ("C11", "C12", "C22", "G"))
        damping = damping_time("stretch damping", damping)
        smoothing = check_smoothing("membrane smoothing", smoothing)
        if smoothing == "auto":
            smoothing = auto_blend(c)
        self.triangles = tri
        """(f, 3) int64."""
        self.area, self.dm_inv, self.e1, self.e2, self.weft, self.yarn = rest_frames(positions, tri, directions, weft)
        """Rest area [m^2] (f,), Dm^-1 [1/m] (f, 2, 2) in the oblique yarn coordinates, the orthonormal rest frame
        E1 (the warp), E2 = n x E1 (f, 3), the unit weft (f, 3) and (cos, sin) of the yarn angle (f, 2)."""
        self.stiffness = c
        """(C11, C12, C22, G) [N/m] per triangle."""
        self.damping = float(damping)
        """Stiffness-proportional damping time beta [s]."""
        self.smoothing = float(smoothing)
        """The weight a of the node strains in the yarn energy [-]."""
        self.nodes = NodeAverage(tri, self.area, c, len(positions)) if self.smoothing > 0 else None
        """The node averaging (:class:`~warpnet.core.terms.membrane_nodal.NodeAverage`) when ``smoothing`` > 0."""
        self.count = f

    # -- float64 reference (host) --------------------------------------------------------------------------------
    def _columns(self, x):
        tri = self.triangles
        x0 = np.take(x, tri[:, 0], axis=-2)
        d1, d2 = np.take(x, tri[:, 1], axis=-2) - x0, np.take(x, tri[:, 2], axis=-2) - x0
        di = self.dm_inv
        f1 = d1 * di[:, 0, 0, None] + d2 * di[:, 1, 0, None]
        f2 = d1 * di[:, 0, 1, None] + d2 * di[:, 1, 1, None]
        return f1, f2

    def strain(self, x: np.ndarray) -> np.ndarray:
        """The yarn strains (eps_a, eps_b, gamma) per triangle at positions ``x`` (..., n, 3): (..., f, 3); for
        orthogonal yarns (E11, E22, 2 E12)."""
        f1, f2 = self._columns(np.asarray(x, dtype=np.float64))
        dot = lambda a, b: np.einsum("...j,...j->...", a, b)  # noqa: E731
        c, s = self.yarn[:, 0], self.yarn[:, 1]
        e11, e22 = 0.5 * (dot(f1, f1) - 1.0), 0.5 * (dot(f2, f2) - 1.0)
        return np.stack([e11, e22, (dot(f1, f2) - c - c * (e11 + e22)) / s], axis=-1)

    def piola(self, sigma: np.ndarray) -> np.ndarray:
        """S = L^T sigma (S11, S22, S12) in the oblique coordinates of the yarn stresses ``sigma`` (..., f, 3)."""
        k, s = self.yarn[:, 0] / self.yarn[:, 1], self.yarn[:, 1]
        t = sigma[..., 2]
        return np.stack([sigma[..., 0] - k * t, sigma[..., 1] - k * t, t / s], axis=-1)

    def stress(self, x: np.ndarray) -> np.ndarray:
        """The state: S [N/m] per triangle in the orthonormal frame (E1, E2) at positions ``x`` (..., n, 3):
        (..., f, 3) (module docstring); for orthogonal yarns the yarn stresses themselves."""
        p = self.piola(self.yarn_stress(x))
        c, s = self.yarn[:, 0], self.yarn[:, 1]
        return np.stack(
            [p[..., 0] + c * (2 * p[..., 2] + c * p[..., 1]), s * s * p[..., 1], s * (p[..., 2] + c * p[..., 1])], -1
        )

    def yarn_stress(self, x: np.ndarray) -> np.ndarray:
        """sigma = C eps [N/m] per triangle at positions ``x`` (..., n, 3): (..., f, 3) (warp and weft tension,
        shear stress), the yarn part a Sbar_T + (1 - a) C_T eps_T with smoothing (warpnet.core.terms.membrane_nodal)."""
        e = self.strain(x)
        own = voigt_np(self.stiffness, e)
        if self.nodes is None:
            return own
        a = self.smoothing
        batch = e.reshape(-1, *e.shape[-2:])
        sbar = self.nodes.triangle_stress(batch[..., :2]).reshape(*e.shape[:-1], 2)
        return np.concatenate([a * sbar + (1.0 - a) * own[..., :2], own[..., 2:]], axis=-1)

    def state_np(self, x: np.ndarray) -> np.ndarray:
        """The state S [N/m] (orthonormal frame) at positions ``x`` (n, 3): (f, 3); :meth:`stress` by float64
        kernels on every core (warpnet.core.terms.frame_kernels)."""
        x = np.asarray(x, dtype=np.float64)
        return membrane_state(self, x) if x.ndim == 2 else self.stress(x)

    def energy_parts_np(self, x: np.ndarray) -> tuple[float, float]:
        """(yarn, shear) energies [J] at positions ``x`` (n, 3): the warp and weft (with C12) part and the G part."""
        e = self.strain(x)
        own = 0.5 * np.sum(self.area[:, None] * e * voigt_np(self.stiffness, e), axis=0)
        yarn = float(own[0] + own[1])
        if self.nodes is not None:
            a = self.smoothing
            yarn = a * float(self.nodes.energy(e[None, :, :2])[0]) + (1.0 - a) * yarn
        return yarn, float(own[2])

    def energy_np(self, x: np.ndarray) -> float:
        return sum(self.energy_parts_np(x))

    def forces_np(self, x: np.ndarray) -> np.ndarray:
        """-dE/dx [N] at positions ``x`` (b, n, 3) or (n, 3), float64 (no damping)."""
        x = np.asarray(x, dtype=np.float64)
        batch = x.reshape(-1, *x.shape[-2:])
        nb, n = batch.shape[:2]
        f1, f2 = self._columns(batch)
        s = self.piola(self.yarn_stress(batch))
        p1 = s[..., 0:1] * f1 + s[..., 2:3] * f2
        p2 = s[..., 2:3] * f1 + s[..., 1:2] * f2
        di, a = self.dm_inv, self.area[:, None]
        h1 = -a * (p1 * di[:, 0, 0, None] + p2 * di[:, 0, 1, None])
        h2 = -a * (p1 * di[:, 1, 0, None] + p2 * di[:, 1, 1, None])
        tri = self.triangles
        base = np.arange(nb)[:, None] * n
        idx = np.concatenate([base + tri[None, :, 1], base + tri[None, :, 2], base + tri[None, :, 0]], axis=1).reshape(
            -1
        )
        val = np.concatenate([h1, h2, -(h1 + h2)], axis=1).reshape(-1, 3)
        out = np.stack([np.bincount(idx, weights=val[:, c], minlength=nb * n) for c in range(3)], axis=1)
        return out.reshape(x.shape)

    def element_nodes(self) -> list[np.ndarray]:
        """Node sets of the term's elements: the triangles, and with smoothing each node's patch of triangles."""
        return list(self.triangles) + ([] if self.nodes is None else self.nodes.patches())

    def stiffness_rows(self, x: np.ndarray, device="cpu") -> np.ndarray:
        """Gershgorin row sums sum_j |K_ij| [N/m] of the rest (linear) stiffness, per node and component (n, 3);
        with smoothing a, a times the node part's bound plus the triangles' with their yarn law scaled by 1 - a (the
        row sums of a sum are at most the sums of its parts' row sums). A triangle's part is |A B^T C B|, B = d eps/dx
        at rest (the yarn frame's L included); the node part is sum_n A_n |B_n|^T |C_n| |B_n| 1, B_n = sum_T (A_T/3)/A_n
        B_T the node strain's rest gradient (E11, E22), summed before its absolute value (|K| <= |B|^T |A C| |B|
        entry by entry). Float64 Warp kernels (row_kernels.py) on ``device``: the CPU's cores, or CUDA."""
        from .row_kernels import membrane_rows, node_rows

        rows = membrane_rows(self, len(x), 1.0 - self.smoothing, device)
        if self.nodes is not None:
            rows += self.smoothing * node_rows(self, device)
        return rows

    # -- device ----------------------------------------------------------------------------------------------------
    def bind(self, device) -> None:
        dev = wp.get_device(device)
        self.arrays = MembraneArrays()
        """The term on the device (:class:`MembraneArrays`)."""
        self.arrays.tri = wp.array(self.triangles.astype(np.int32), dtype=wp.vec3i, device=dev)
        self.arrays.dm_inv = wp.array(self.dm_inv, dtype=wp.mat22, device=dev)
        self.arrays.area = wp.array(self.area, dtype=float, device=dev)
        self.arrays.stiffness = wp.array(self.stiffness, dtype=wp.vec4, device=dev)
        self.arrays.yarn = wp.array(yarn_constants(self.yarn), dtype=wp.vec4, device=dev)
        self.arrays.damping = self.damping
        if self.nodes is not None:
            self.nodal = bind_nodal(self.nodes, self.smoothing, dev)
            """The node sums and node law on the device (:class:`~warpnet.core.terms.membrane_nodal.NodalArrays`)."""

    def launch(self, model, state, forces: wp.array, out: wp.array, write_forces: bool = True) -> None:
        if self.nodes is None or self.count == 0:
            return super().launch(model, state, forces, out, write_forces)
        inp, outp = self.kernel_io(state, forces, out, write_forces)
        launch_node_sums(self, model, inp)
        inputs = [self.arrays, self.nodal, inp]
        wp.launch(_membrane_forces_smoothed, dim=self.count, inputs=inputs, outputs=[outp], device=model.device)

    def tangent(self, model, state, direction: wp.array, out: wp.array, stiffness: float, damping: float) -> None:
        """out += stiffness K d + damping beta K_mat d (:mod:`warpnet.core.terms.membrane_tangent`)."""
        if self.count:
            membrane_tangent(self, model, state, direction, out, stiffness, damping)

    def tangent_blocks(self, model, state, out: wp.array, stiffness: float, damping: float) -> None:
        """out += the 3 x 3 diagonal blocks of stiffness K + damping beta K_mat (mat33 per node)."""
        if self.count:
            membrane_tangent_blocks(self, model, state, out, stiffness, damping)

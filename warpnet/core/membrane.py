"""The membrane term of a sheet: constant-strain triangles with an orthotropic plane-stress law, the stress carried
as state (docs/cloth_model.md).

Each triangle maps its rest shape, in its material frame (E1 = warp, E2 = weft), to the current one by the
deformation gradient F = [x1 - x0, x2 - x0] Dm^-1 (3 x 2). The Green strain E = (F^T F - I)/2 gives the stress
per unit width (second Piola-Kirchhoff, Voigt order 11, 22, 12) [N/m]

    sigma = C (E11, E22, 2 E12),    C = [[C11, C12, 0], [C12, C22, 0], [0, 0, G]],

the tension law of eq. (44) for a sheet (d sigma/dt = C dE/dt, integrated exactly), refreshed from the geometry
every substep like the edges' T. The energy is sum_T A_T/2 E . C E and the forces -A_T P Dm^-T, P = F S, are its
exact negative gradient. A uniform strain is represented exactly on any triangulation, so stretch and shear do not
depend on the mesh. Stiffness-proportional damping adds beta C dE/dt to the stress in the force.

With ``smoothing`` a > 0 the warp and weft part of the energy is taken (with weight a) on node-averaged strains,
which keeps a mesh whose edges do not follow the yarns from locking (warpnet.core.membrane_nodal); the kernel is
then the same with the yarn stress averaged over the triangle's three nodes.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .membrane_nodal import (
    NodalArrays,
    NodeAverage,
    auto_blend,
    bind_nodal,
    check_smoothing,
    columns,
    launch_node_sums,
    smoothed_stress,
)
from .membrane_tangent import membrane_tangent, membrane_tangent_blocks
from .sheet_term import (
    SheetArgs,
    SheetTerm,
    damping_time,
    material_frame,
    orthotropic_law,
    voigt,
    voigt_np,
)


def membrane_frames(positions, triangles, directions):
    """Rest area [m^2] (f,), Dm^-1 (f, 2, 2) of every triangle in its material frame, and the frame (E1, E2)."""
    x = np.asarray(positions, dtype=np.float64)
    tri = np.asarray(triangles, dtype=np.int64)
    d1, d2 = x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]
    nn = np.cross(d1, d2)
    a2 = np.linalg.norm(nn, axis=1)
    bad = np.flatnonzero(a2 <= 1e-300)
    if len(bad):
        raise ValueError(f"triangles[{bad[0]}] = {tri[bad[0]].tolist()}: zero area")
    nhat = nn / a2[:, None]
    e1, e2 = material_frame(directions, nhat)
    dm = np.empty((len(tri), 2, 2))
    dm[:, 0, 0], dm[:, 1, 0] = np.einsum("ij,ij->i", d1, e1), np.einsum("ij,ij->i", d1, e2)
    dm[:, 0, 1], dm[:, 1, 1] = np.einsum("ij,ij->i", d2, e1), np.einsum("ij,ij->i", d2, e2)
    return 0.5 * a2, np.linalg.inv(dm), e1, e2


@wp.struct
class MembraneArrays:
    """A membrane term on the device."""

    tri: wp.array(dtype=wp.vec3i)
    dm_inv: wp.array(dtype=wp.mat22)  # Dm^-1 [1/m]
    area: wp.array(dtype=float)  # rest area [m^2]
    stiffness: wp.array(dtype=wp.vec4)  # (C11, C12, C22, G) [N/m]
    damping: float  # beta [s]


@wp.func
def _strain_stress(term: MembraneArrays, s: SheetArgs, t: int):
    """F's columns, C E and (with damping) C dE/dt of triangle t."""
    tn = term.tri[t]
    di = term.dm_inv[t]
    f1, f2 = columns(s.positions, tn, di)  # dx/dxi_1, dx/dxi_2
    c = term.stiffness[t]  # (C11, C12, C22, G)
    sigma = voigt(c, wp.vec3(0.5 * (wp.dot(f1, f1) - 1.0), 0.5 * (wp.dot(f2, f2) - 1.0), wp.dot(f1, f2)))
    rate = wp.vec3(0.0)
    if term.damping > 0.0 and s.write_forces != 0:  # the velocities are read only when there is damping
        g1, g2 = columns(s.velocities, tn, di)  # dF/dt
        rate = voigt(c, wp.vec3(wp.dot(f1, g1), wp.dot(f2, g2), wp.dot(f1, g2) + wp.dot(f2, g1)))
    return f1, f2, sigma, rate


@wp.func
def _add_forces(term: MembraneArrays, s: SheetArgs, t: int, f1: wp.vec3, f2: wp.vec3, sigma: wp.vec3):
    """The forces -A P Dm^-T, P = F S, of triangle t with the stress ``sigma`` (Voigt, material frame)."""
    tn = term.tri[t]
    di = term.dm_inv[t]
    p1 = sigma[0] * f1 + sigma[2] * f2  # P = F S
    p2 = sigma[2] * f1 + sigma[1] * f2
    a = term.area[t]
    h1 = -a * (p1 * di[0, 0] + p2 * di[0, 1])  # forces on nodes 1 and 2
    h2 = -a * (p1 * di[1, 0] + p2 * di[1, 1])
    wp.atomic_add(s.forces, tn[1], h1)
    wp.atomic_add(s.forces, tn[2], h2)
    wp.atomic_sub(s.forces, tn[0], h1 + h2)


@wp.kernel
def _membrane_forces(term: MembraneArrays, s: SheetArgs):
    t = wp.tid()
    f1, f2, sigma, rate = _strain_stress(term, s, t)
    s.out[t] = sigma
    if s.write_forces != 0:
        _add_forces(term, s, t, f1, f2, sigma + term.damping * rate)


@wp.kernel
def _membrane_forces_smoothed(term: MembraneArrays, nodal: NodalArrays, s: SheetArgs):
    """The same with the yarn stress from the node strains (warpnet.core.membrane_nodal), the node sums made."""
    t = wp.tid()
    f1, f2, own, own_rate = _strain_stress(term, s, t)
    sigma, rate = smoothed_stress(nodal, term.tri[t], own, own_rate)
    s.out[t] = sigma
    if s.write_forces != 0:
        _add_forces(term, s, t, f1, f2, sigma + term.damping * rate)


class Membrane(SheetTerm):
    """The membrane term of a sheet (module docstring), an internal term of the model (``model.terms``).

    Args:
        positions: rest node positions [m], (n, 3).
        triangles: (f, 3) triangles.
        stiffness: (f, 4) or (4,) plane-stress (C11, C12, C22, G) [N/m] in each triangle's material frame.
        directions: (f, 3) or (3,) warp directions (E1).
        damping: stiffness-proportional damping time beta [s], >= 0.
        smoothing: the weight a in [0, 1] of the node-smoothed yarn strain in the yarn energy (0: every triangle
            its own strain; 1: node strains only; warpnet.core.membrane_nodal), or "auto":
            1 - G / (2 sqrt(C11 C22)) (:func:`~warpnet.core.membrane_nodal.auto_blend`). The shear stays per
            triangle.
    """

    name = "membrane"
    kernel = _membrane_forces

    def __init__(
        self, positions, triangles, stiffness, directions, *, damping: float = 0.0, smoothing: float | str = 0.0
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
        self.area, self.dm_inv, self.e1, self.e2 = membrane_frames(positions, tri, directions)
        """Rest area [m^2] (f,), Dm^-1 [1/m] (f, 2, 2), rest material frame E1, E2 (f, 3)."""
        self.stiffness = c
        """(C11, C12, C22, G) [N/m] per triangle."""
        self.damping = float(damping)
        """Stiffness-proportional damping time beta [s]."""
        self.smoothing = float(smoothing)
        """The weight a of the node strains in the yarn energy [-]."""
        self.nodes = NodeAverage(tri, self.area, c, len(positions)) if self.smoothing > 0 else None
        """The node averaging (:class:`~warpnet.core.membrane_nodal.NodeAverage`) when ``smoothing`` > 0."""
        self.count = f

    # -- float64 reference (host) --------------------------------------------------------------------------------
    def _columns(self, x):
        tri = self.triangles
        d1, d2 = x[..., tri[:, 1], :] - x[..., tri[:, 0], :], x[..., tri[:, 2], :] - x[..., tri[:, 0], :]
        di = self.dm_inv
        f1 = d1 * di[:, 0, 0, None] + d2 * di[:, 1, 0, None]
        f2 = d1 * di[:, 0, 1, None] + d2 * di[:, 1, 1, None]
        return f1, f2

    def strain(self, x: np.ndarray) -> np.ndarray:
        """(E11, E22, 2 E12) per triangle at positions ``x`` (..., n, 3): (..., f, 3)."""
        f1, f2 = self._columns(np.asarray(x, dtype=np.float64))
        dot = lambda a, b: np.einsum("...j,...j->...", a, b)  # noqa: E731
        return np.stack([0.5 * (dot(f1, f1) - 1.0), 0.5 * (dot(f2, f2) - 1.0), dot(f1, f2)], axis=-1)

    def stress(self, x: np.ndarray) -> np.ndarray:
        """sigma [N/m] per triangle at positions ``x`` (..., n, 3): (..., f, 3), the yarn part a Sbar_T +
        (1 - a) C_T E_T with smoothing (warpnet.core.membrane_nodal)."""
        e = self.strain(x)
        own = voigt_np(self.stiffness, e)
        if self.nodes is None:
            return own
        a = self.smoothing
        batch = e.reshape(-1, *e.shape[-2:])
        sbar = self.nodes.triangle_stress(batch[..., :2]).reshape(*e.shape[:-1], 2)
        return np.concatenate([a * sbar + (1.0 - a) * own[..., :2], own[..., 2:]], axis=-1)

    def state_np(self, x: np.ndarray) -> np.ndarray:
        """sigma [N/m] at positions ``x`` (n, 3): (f, 3)."""
        return self.stress(x)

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
        s = self.stress(batch)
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

    def stiffness_rows(self, x: np.ndarray) -> np.ndarray:
        """Gershgorin row sums sum_j |K_ij| [N/m] of the rest (linear) stiffness, per node and component (n, 3);
        with smoothing a, a times the node part's bound (warpnet.core.membrane_nodal) plus the triangles' with
        their yarn law scaled by 1 - a (the row sums of a sum are at most the sums of its parts' row sums)."""
        di = self.dm_inv
        # dF_j / dx_a = G[a, j] (scalar), a = 0, 1, 2
        g = np.stack([-(di[:, 0, :] + di[:, 1, :]), di[:, 0, :], di[:, 1, :]], axis=1)  # (f, 3 nodes, 2)
        e1, e2 = self.e1, self.e2
        b = np.zeros((self.count, 3, 9))
        for a in range(3):
            b[:, 0, 3 * a : 3 * a + 3] = g[:, a, 0, None] * e1
            b[:, 1, 3 * a : 3 * a + 3] = g[:, a, 1, None] * e2
            b[:, 2, 3 * a : 3 * a + 3] = g[:, a, 0, None] * e2 + g[:, a, 1, None] * e1
        c = self.stiffness.copy()
        c[:, :3] *= 1.0 - self.smoothing
        cm = np.zeros((self.count, 3, 3))
        cm[:, 0, 0], cm[:, 0, 1], cm[:, 1, 0], cm[:, 1, 1], cm[:, 2, 2] = c[:, 0], c[:, 1], c[:, 1], c[:, 2], c[:, 3]
        r = np.empty((self.count, 9))
        for s in range(0, self.count, 8192):  # A B^T C B in chunks that stay in cache
            bs = b[s : s + 8192]
            k = self.area[s : s + 8192, None, None] * np.matmul(bs.transpose(0, 2, 1), np.matmul(cm[s : s + 8192], bs))
            r[s : s + 8192] = np.abs(k).sum(axis=2)
        r = r.reshape(-1, 3)  # (3 f, 3): the rows of every corner's node
        node = self.triangles.reshape(-1)
        rows = np.stack([np.bincount(node, weights=r[:, j], minlength=len(x)) for j in range(3)], axis=1)
        if self.nodes is not None:
            rows += self.smoothing * self.nodes.stiffness_rows(b[:, :2])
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
        self.arrays.damping = self.damping
        if self.nodes is not None:
            self.nodal = bind_nodal(self.nodes, self.smoothing, dev)
            """The node sums and node law on the device (:class:`~warpnet.core.membrane_nodal.NodalArrays`)."""

    def launch(self, model, state, forces: wp.array, out: wp.array, write_forces: bool = True) -> None:
        if self.nodes is None or self.count == 0:
            return super().launch(model, state, forces, out, write_forces)
        args = self.args(state, forces, out, write_forces)
        launch_node_sums(self, model, args)
        inputs = [self.arrays, self.nodal, args]
        wp.launch(_membrane_forces_smoothed, dim=self.count, inputs=inputs, device=model.device)

    def tangent(self, model, state, direction: wp.array, out: wp.array, stiffness: float, damping: float) -> None:
        """out += stiffness K d + damping beta K_mat d (:mod:`warpnet.core.membrane_tangent`)."""
        if self.count:
            membrane_tangent(self, model, state, direction, out, stiffness, damping)

    def tangent_blocks(self, model, state, out: wp.array, stiffness: float, damping: float) -> None:
        """out += the 3 x 3 diagonal blocks of stiffness K + damping beta K_mat (mat33 per node)."""
        if self.count:
            membrane_tangent_blocks(self, model, state, out, stiffness, damping)

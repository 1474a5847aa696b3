"""The node-smoothed yarn strain of the membrane (:class:`~warpnet.core.terms.membrane.Membrane` with ``smoothing > 0``;
docs/cloth_model.md, "Node-smoothed yarn strain").

A constant-strain triangle whose edges do not follow warp and weft locks on a doubly curved shape: its two yarn
strains (E11, E22) are two stiff constraints per triangle, about four per node against three degrees of freedom,
so the sheet stretches its yarns rather than shear. Here the yarn part of the energy is taken on node strains

    E_n = sum_{T ∋ n} (A_T / 3) E_T / A_n,        A_n = sum_{T ∋ n} A_T / 3,

two constraints per node as on a grid whose edges follow the yarns, with the node law C_n = sum (A_T / 3) C_T / A_n
(the area average of the triangles' (C11, C12, C22)); the shear G (2 E12) stays per triangle. The energy

    W = a sum_n A_n/2 E_n . C_n E_n + (1 - a) sum_T A_T/2 E_T . C_T E_T  (yarn parts)  + sum_T A_T/2 G (2 E12_T)^2

has the gradient of the constant-strain triangle with its yarn stress replaced by a Sbar_T + (1 - a) C_T E_T,
Sbar_T = (1/3) sum_{n in T} C_n E_n (dE_n/dx = sum_T (A_T / 3) / A_n dE_T/dx and the sum over nodes regrouped by
triangle). A uniform strain gives E_n = E_T: the patch test holds. On the device it is two launches after a
memset of the node sums: every triangle adds (A_T / 3) (E11, E22, dE11/dt, dE22/dt) to its nodes, then every
triangle gathers its three nodes' stresses (the damping stress beta C dE/dt the same way, the rate of the same
energy's strain).

The strains of neighbouring triangles are added as components of one frame: exact where the triangles' material
frames agree (a flat rest sheet with one warp direction, or UVs without rotation); where they turn by an angle phi
from one triangle to the next (a curved rest shape with the warp projected on each facet, a UV seam) the node
strain mixes warp, weft and shear at O(phi). With oblique yarns (warpnet.core.terms.membrane, "yarn frame") the
averaged (E11, E22) are the Green strains along each triangle's own warp and weft, which UVs carry continuously from
one triangle to the next. The yarn frame's maps (``yarn_map``, ``yarn_strain``, ``piola``, ``orthonormal``) live here
because the force and tangent kernels share them with the node pass.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .frame_kernels import node_sums
from .sheet_term import SheetInput, triangle_edges, voigt


def check_smoothing(name: str, value) -> float | str:
    """A smoothing weight: "auto" or a real number in [0, 1], else a ValueError naming ``name``."""
    if isinstance(value, str) and value == "auto":
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f'{name} = {value!r}: expected "auto" or a number in [0, 1]')
    if not (0.0 <= float(value) <= 1.0):
        raise ValueError(f'{name} = {value!r}: must lie in [0, 1] (or "auto")')
    return float(value)


def auto_blend(law: np.ndarray) -> float:
    """The default weight a = 1 - G / (2 sqrt(C11 C22)) in [0, 1] of the node strains for the laws ``law`` (f, 4)
    (their means): the constant-strain yarn stiffness left, (1 - a) sqrt(C11 C22), is half the shear stiffness.

    It holds the in-plane modes of a free patch that the node strains alone leave too soft (a = 1 on a grid: the
    lowest mode of an isotropic sheet 30 % low) without bringing back the locking of a = 0 (the lowest ten modes of a
    grid, an irregular mesh and a turned lattice spread by up to 371 % on a shear-soft cloth); measured over
    G / sqrt(C11 C22) = 0.01-0.5 by benchmarks/membrane_modes.py (docs/cloth_model.md, "Node-smoothed yarn
    strain")."""
    c = np.mean(np.asarray(law, dtype=np.float64).reshape(-1, 4), axis=0)
    k = float(np.sqrt(c[0] * c[2]))
    return 0.0 if k <= 0.0 else float(np.clip(1.0 - 0.5 * c[3] / k, 0.0, 1.0))


class NodeAverage:
    """The averaging E_n = sum_{T ∋ n} (A_T/3) E_T / A_n of a mesh and the area-averaged node law (host, float64).

    Args:
        triangles: (f, 3) int64 node indices.
        area: (f,) rest triangle areas [m^2].
        law: (f, 4) (C11, C12, C22, G) [N/m] per triangle.
        node_count: number of nodes n.
    """

    def __init__(self, triangles: np.ndarray, area: np.ndarray, law: np.ndarray, node_count: int):
        self.triangles = triangles
        self.node_count = node_count
        self.corner_node = triangles.reshape(-1)
        """The node of every triangle corner (3 f,), triangle-major."""
        self.corner_weight = np.repeat(area / 3.0, 3)
        """A_T / 3 of every corner [m^2] (3 f,)."""
        self.node_area = np.bincount(self.corner_node, self.corner_weight, minlength=node_count)
        """A_n [m^2] (n,): 0 at a node of no triangle."""
        self.inv_node_area = np.divide(1.0, self.node_area, out=np.zeros(node_count), where=self.node_area > 0)
        """1 / A_n [1/m^2] (n,), 0 at a node of no triangle."""
        self.node_triangles = np.argsort(self.corner_node, kind="stable") // 3
        """The triangles of every node, ascending, node after node (3 f,): CSR with :attr:`node_start`."""
        self.node_start = np.concatenate([[0], np.cumsum(np.bincount(self.corner_node, minlength=node_count))])
        """Where each node's triangles start in :attr:`node_triangles` (n + 1,)."""
        self.node_law = self.to_nodes(law[None, :, :3])[0]
        """(C11, C12, C22) [N/m] per node (n, 3): the area average of its triangles' laws."""

    def to_nodes(self, values: np.ndarray) -> np.ndarray:
        """Node averages (b, n, k) of per-triangle ``values`` (b, f, k)."""
        b, _, k = values.shape
        n = self.node_count
        if b == 1:  # a float64 kernel on every core, the corners summed in bincount's order
            w = self.corner_weight[::3]
            return node_sums(self.node_start, self.node_triangles, values[0], w, self.inv_node_area)[None]
        idx = self.corner_node if b == 1 else (np.arange(b)[:, None] * n + self.corner_node[None, :]).reshape(-1)
        v = values * self.corner_weight[::3][None, :, None]  # (A_T / 3) v_T, the same for the three corners
        out = np.empty((b * n, k))
        for c in range(k):  # each corner's value, triangle-major
            out[:, c] = np.bincount(idx, weights=np.repeat(v[..., c], 3, axis=1).reshape(-1), minlength=b * n)
        return out.reshape(b, n, k) * self.inv_node_area[None, :, None]

    def node_stress(self, yarn: np.ndarray) -> np.ndarray:
        """C_n E_n (b, n, 2) [N/m] of the node averages of the triangles' yarn strains ``yarn`` (b, f, 2)."""
        e = self.to_nodes(yarn)
        c = self.node_law
        return np.stack([c[:, 0] * e[..., 0] + c[:, 1] * e[..., 1], c[:, 1] * e[..., 0] + c[:, 2] * e[..., 1]], -1)

    def energy(self, yarn: np.ndarray) -> np.ndarray:
        """sum_n A_n/2 E_n . C_n E_n [J] per batch (b,) of the triangles' yarn strains ``yarn`` (b, f, 2)."""
        e = self.to_nodes(yarn)
        return 0.5 * np.einsum("n,bnk,bnk->b", self.node_area, e, self.node_stress(yarn))

    def triangle_stress(self, yarn: np.ndarray) -> np.ndarray:
        """Sbar_T = (1/3) sum_{n in T} C_n E_n (b, f, 2) [N/m]."""
        s = self.node_stress(yarn)
        tri = self.triangles
        return (np.take(s, tri[:, 0], axis=1) + np.take(s, tri[:, 1], axis=1) + np.take(s, tri[:, 2], axis=1)) / 3.0

    def _pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(keys n * node_count + j of the pairs (node n, node j of a triangle at n), sorted and distinct; the index
        in them of each of the 9 f (corner, node of its triangle) pairs, triangle-major)."""
        key = np.repeat(self.corner_node, 3) * self.node_count + np.repeat(self.triangles, 3, axis=0).reshape(-1)
        order = np.argsort(key, kind="stable")
        key = key[order]
        first = np.ones(len(key), dtype=bool)
        first[1:] = key[1:] != key[:-1]
        inv = np.empty(len(key), dtype=np.int64)
        inv[order] = np.cumsum(first) - 1
        return key[first], inv

    def patches(self) -> list[np.ndarray]:
        """The nodes of each node's triangles (its energy's support), for sparsity patterns."""
        n = self.node_count
        key = self._pairs()[0]
        return np.split(key % n, np.searchsorted(key // n, np.arange(1, n))) if n else []


@wp.struct
class NodalArrays:
    """The node-smoothed yarn strain on the device."""

    node_sum: wp.array(dtype=wp.vec4)  # sum (A_T/3) (E11, E22, dE11/dt, dE22/dt) [m^2], (1/s m^2)
    inv_node_area: wp.array(dtype=float)  # 1 / A_n [1/m^2]
    node_law: wp.array(dtype=wp.vec3)  # (C11, C12, C22) [N/m]
    blend: float  # a, the weight of the node strains in the yarn energy


@wp.func
def columns(values: wp.array(dtype=wp.vec3), tn: wp.vec3i, di: wp.mat22):
    """The columns d/dxi_1, d/dxi_2 of the gradient of a linear field (x: F, v: dF/dt) over a triangle."""
    u0, u1, u2 = triangle_edges(values, tn)
    return u1 * di[0, 0] + u2 * di[1, 0], u1 * di[0, 1] + u2 * di[1, 1]


@wp.func
def yarn_map(e: wp.vec3, y: wp.vec4):
    """L e: (e0, e1, (e2 - c (e0 + e1)) / s) for the yarn frame ``y`` = (c, s, c/s, 1/s), c and s the cosine and
    sine of the rest yarn angle (membrane.py): (E11, E22, 2 E12) to the yarn strains (eps_a, eps_b, gamma),
    or their rates. Orthogonal yarns (c = 0, then s = 1 exactly) skip the arithmetic: L = I."""
    if y[0] == 0.0:
        return e
    return wp.vec3(e[0], e[1], (e[2] - y[0] * (e[0] + e[1])) * y[3])


@wp.func
def yarn_strain(f1: wp.vec3, f2: wp.vec3, y: wp.vec4):
    """(eps_a, eps_b, gamma) of a triangle whose F has the columns f1, f2 (oblique yarn coordinates)."""
    return yarn_map(wp.vec3(0.5 * (wp.dot(f1, f1) - 1.0), 0.5 * (wp.dot(f2, f2) - 1.0), wp.dot(f1, f2) - y[0]), y)


@wp.func
def yarn_rate(f1: wp.vec3, f2: wp.vec3, g1: wp.vec3, g2: wp.vec3, y: wp.vec4):
    """d(eps_a, eps_b, gamma) along dF = [g1, g2] (a velocity or a direction)."""
    return yarn_map(wp.vec3(wp.dot(f1, g1), wp.dot(f2, g2), wp.dot(f1, g2) + wp.dot(f2, g1)), y)


@wp.func
def piola(sigma: wp.vec3, y: wp.vec4):
    """S = L^T sigma (S11, S22, S12), oblique coordinates, of the yarn stresses ``sigma`` (sigma_a, sigma_b, tau)."""
    if y[0] == 0.0:
        return sigma
    return wp.vec3(sigma[0] - y[2] * sigma[2], sigma[1] - y[2] * sigma[2], sigma[2] * y[3])


@wp.func
def orthonormal(p: wp.vec3, y: wp.vec4):
    """The tensor of oblique components ``p`` (S11, S22, S12) in the orthonormal frame (E1, E2)."""
    c = y[0]
    if c == 0.0:
        return p
    return wp.vec3(p[0] + c * (2.0 * p[2] + c * p[1]), y[1] * y[1] * p[1], y[1] * (p[2] + c * p[1]))


def yarn_constants(yarn: np.ndarray) -> np.ndarray:
    """(c, s, c/s, 1/s) (f, 4) of the yarn angles' (cos, sin) ``yarn`` (f, 2): what the kernels read."""
    c, s = yarn[:, 0], yarn[:, 1]
    return np.column_stack([c, s, c / s, 1.0 / s])


@wp.func
def _node_stress(nodal: NodalArrays, n: int):
    """(C_n E_n, C_n dE_n/dt) of node n, yarn components (11, 22) as the first two of two vec3 (shear 0)."""
    e = nodal.node_sum[n] * nodal.inv_node_area[n]
    c = nodal.node_law[n]
    law = wp.vec4(c[0], c[1], c[2], 0.0)
    return voigt(law, wp.vec3(e[0], e[1], 0.0)), voigt(law, wp.vec3(e[2], e[3], 0.0))


@wp.kernel
def strain_to_nodes(
    # Model:
    tri: wp.array(dtype=wp.vec3i),
    dm_inv: wp.array(dtype=wp.mat22),
    area: wp.array(dtype=float),
    damping: float,
    # State in:
    s: SheetInput,
    # State out:
    nodal: NodalArrays,
):
    """Every triangle adds (A_T/3) (E11, E22, dE11/dt, dE22/dt) to its three node sums (module docstring)."""
    t = wp.tid()
    tn = tri[t]
    di = dm_inv[t]
    f1, f2 = columns(s.positions, tn, di)
    rate = wp.vec2(0.0)
    if damping > 0.0 and s.write_forces != 0:
        g1, g2 = columns(s.velocities, tn, di)
        rate = wp.vec2(wp.dot(f1, g1), wp.dot(f2, g2))
    w = area[t] / 3.0
    add = w * wp.vec4(0.5 * (wp.dot(f1, f1) - 1.0), 0.5 * (wp.dot(f2, f2) - 1.0), rate[0], rate[1])
    for k in range(3):
        wp.atomic_add(nodal.node_sum, tn[k], add)


@wp.func
def smoothed_stress(nodal: NodalArrays, tn: wp.vec3i, own: wp.vec3, own_rate: wp.vec3):
    """The triangle's stress with its yarn part a Sbar_T + (1 - a) C_T E_T (the same for the rates); ``own`` and
    ``own_rate`` its constant-strain C_T E_T and C_T dE_T/dt."""
    s0, r0 = _node_stress(nodal, tn[0])
    s1, r1 = _node_stress(nodal, tn[1])
    s2, r2 = _node_stress(nodal, tn[2])
    a = nodal.blend
    sbar = (s0 + s1 + s2) / 3.0
    rbar = (r0 + r1 + r2) / 3.0
    sig = wp.vec3(a * sbar[0] + (1.0 - a) * own[0], a * sbar[1] + (1.0 - a) * own[1], own[2])
    rate = wp.vec3(a * rbar[0] + (1.0 - a) * own_rate[0], a * rbar[1] + (1.0 - a) * own_rate[1], own_rate[2])
    return sig, rate


def launch_node_sums(term, model, args: SheetInput) -> None:
    """Zero the node sums of ``term`` (a smoothed Membrane) and add its triangles' strains to them."""
    a = term.arrays
    term.nodal.node_sum.zero_()
    wp.launch(
        strain_to_nodes,
        dim=term.count,
        inputs=[a.tri, a.dm_inv, a.area, a.damping, args],
        outputs=[term.nodal],
        device=model.device,
    )


def bind_nodal(avg: NodeAverage, blend: float, device) -> NodalArrays:
    """The device arrays of ``avg`` with the blend ``a``."""
    dev = wp.get_device(device)
    nodal = NodalArrays()
    nodal.node_sum = wp.zeros(avg.node_count, dtype=wp.vec4, device=dev)
    nodal.inv_node_area = wp.array(avg.inv_node_area, dtype=float, device=dev)
    nodal.node_law = wp.array(avg.node_law, dtype=wp.vec3, device=dev)
    nodal.blend = float(blend)
    return nodal

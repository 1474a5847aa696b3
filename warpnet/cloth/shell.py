"""The mesh-independent mapping of a :class:`~warpnet.ClothMaterial` onto a sheet (docs/cloth_model.md).

* **Masses** m_i = rho_A A_i, A_i the node's lumped area (as the legacy mapping).
* **Stretch and shear**: every triangle (quads split along (a, c)) is a constant-strain membrane element
  (:class:`~warpnet.core.membrane.Membrane`) with the plane-stress law of ``material.membrane_stiffness()`` in its
  material frame, its warp and weft energy on node-smoothed strains (``material.membrane_smoothing``,
  :mod:`~warpnet.core.membrane_nodal`). A uniform strain is exact on any triangulation, so the stretch, the
  shear and the Poisson coupling do not depend on the mesh.
* **Bending**: :class:`~warpnet.core.plate.PlateBending` with ``material.bending_rigidity()``: a curvature per
  triangle from a stencil exact for quadratic surfaces and a discrete patch test, so the bending stiffness
  converges to D on any triangulation (measured in docs/cloth_validation.md).
* The mesh edges stay in the model for output and contact, with K = 0; there are no elbows.
* **Material frame**: ``material.warp_direction`` when given; else the u axis of the network's UVs
  (``net.uvs``, (n, 2)) where a triangle's UVs are not degenerate; else the grid's first axis; else x. Each is
  projected on the triangle's plane (E1 = warp, E2 = n x E1 = weft).
"""

from __future__ import annotations

import numpy as np

from ..core.membrane import Membrane
from ..core.plate import PlateBending
from .mesh import triangles as split_triangles


def warp_directions(net, material) -> np.ndarray:
    """(f, 3) warp direction of every triangle of ``net`` (module docstring)."""
    x = net.positions
    tri = split_triangles(net.faces, len(x)).astype(np.int64)
    if material.warp_direction is not None:
        return np.broadcast_to(np.asarray(material.warp_direction, dtype=np.float64), (len(tri), 3)).copy()
    frame = net.meta.get("frame") if isinstance(net.meta, dict) else None
    fallback = np.asarray(frame[0], dtype=np.float64) if frame is not None else np.array([1.0, 0.0, 0.0])
    out = np.broadcast_to(fallback, (len(tri), 3)).copy()
    nrm = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    uvs = getattr(net, "uvs", None)
    if uvs is not None:
        uv = np.asarray(uvs, dtype=np.float64).reshape(len(x), 2)
        du1, du2 = uv[tri[:, 1]] - uv[tri[:, 0]], uv[tri[:, 2]] - uv[tri[:, 0]]
        det = du1[:, 0] * du2[:, 1] - du2[:, 0] * du1[:, 1]
        ok = np.abs(det) > 1e-12 * np.maximum(np.abs(du1).sum(1) * np.abs(du2).sum(1), 1e-300)
        d1, d2 = x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]
        # [d1 d2] = [dX/du dX/dv] [[du1_u, du2_u], [du1_v, du2_v]]  ->  dX/du = (d1 du2_v - d2 du1_v) / det
        dxdu = (d1 * du2[:, 1:2] - d2 * du1[:, 1:2]) / np.where(ok, det, 1.0)[:, None]
        out[ok] = dxdu[ok]
    # a fallback direction normal to a triangle (a vertical sheet and the x axis...): use the triangle's first edge
    tang = out - np.einsum("ij,ij->i", out, nrm)[:, None] * nrm
    bad = np.linalg.norm(tang, axis=1) < 1e-6 * np.linalg.norm(out, axis=1)
    out[bad] = x[tri[bad, 1]] - x[tri[bad, 0]]
    return out


def shell_terms(net, material, fixed=None) -> list:
    """[Membrane, PlateBending] of ``net`` in ``material``; ``fixed`` (n,) marks held nodes (the plate's clamp rule)."""
    tri = split_triangles(net.faces, net.node_count).astype(np.int64)
    dirs = warp_directions(net, material)
    terms = [
        Membrane(
            net.positions,
            tri,
            material.membrane_stiffness(),
            dirs,
            damping=material.stretch_damping,
            smoothing=material.membrane_smoothing,
        )
    ]
    rig = material.bending_rigidity()
    if rig[0] > 0.0 or rig[2] > 0.0:
        terms.append(PlateBending(net.positions, tri, rig, dirs, fixed, damping=material.bending_damping))
    return terms

"""What :class:`~warpnet.io.usd.UsdExporter` derives from the state for a render: the per-vertex fields of a sheet's
membrane and plate terms, the elbow moments of an edge network, the velocities that motion blur reads, and the
colouring a model gets by default (``color_by="auto"``). NumPy only; no ``pxr``.

* **Sheet fields** (a cloth of membrane + plate terms, ``model.terms``; their per-triangle state in
  ``state.terms``, Voigt order 11, 22, 12 in the triangle's material frame): per triangle the principal value of
  largest magnitude, with its sign, of the symmetric tensor [[v11, v12], [v12, v22]],

      p = (v11 + v22)/2 + sign(v11 + v22) sqrt(((v11 - v22)/2)^2 + v12^2),

  so ``|p|`` is the tensor's magnitude (its spectral norm) and the sign tells traction (> 0) from compression
  (< 0). Per vertex: the mean of its triangles' ``p`` weighted by their rest areas (0 where no triangle of the
  term touches the vertex). ``stress`` is the membrane stress resultant sigma [N/m]; ``moment`` the plate's bending
  moment per unit width M [N m/m = N].
* **Edge networks**: ``moment`` is the elbow moments M [N m] summed at their apex nodes.
* **Velocities** (:func:`frame_velocities`): ``"central"`` (the default) is the frame-averaged velocity
  (x[k+1] - x[k-1]) / (t[k+1] - t[k-1]), one-sided at the first and last frame, zero for a single frame: the
  velocity a renderer's shutter centred on the frame needs to reproduce the written motion to second order.
  ``"backward"`` is (x[k] - x[k-1]) / (t[k] - t[k-1]) (forward at the first frame), for a shutter that closes on
  the frame. ``"state"`` writes the simulator's instantaneous velocities (at the end of the frame's last substep):
  in contact they can be several times the frame-to-frame motion, which a motion blur smears.
"""

from __future__ import annotations

import numpy as np

VELOCITIES = ("central", "backward", "state")
SHEET_FIELDS = {"membrane": "stress", "plate": "moment"}
"""The sheet term (``model.terms``, by name) behind each per-vertex field."""


def principal(v: np.ndarray) -> np.ndarray:
    """The signed principal value of largest magnitude of (k, 3) Voigt (11, 22, 12) tensors (module docstring)."""
    v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
    mean = 0.5 * (v[:, 0] + v[:, 1])
    radius = np.hypot(0.5 * (v[:, 0] - v[:, 1]), v[:, 2])
    return mean + np.where(mean >= 0.0, radius, -radius)


def triangle_to_nodes(triangles: np.ndarray, area: np.ndarray, values: np.ndarray, node_count: int) -> np.ndarray:
    """Area-weighted mean over each node's triangles of the per-triangle ``values`` (0 at untouched nodes)."""
    corners = np.asarray(triangles, dtype=np.int64).ravel()
    w = np.repeat(np.asarray(area, dtype=np.float64), 3)
    total = np.bincount(corners, weights=w * np.repeat(values, 3), minlength=node_count)
    weight = np.bincount(corners, weights=w, minlength=node_count)
    return np.divide(total, weight, out=np.zeros(node_count), where=weight > 0)


def is_sheet(model) -> bool:
    """True for a model with a membrane term (a sheet cloth)."""
    return any(t.name == "membrane" for t in getattr(model, "terms", ()))


def node_fields(model, state, elbow_moments: bool = False) -> dict[str, np.ndarray]:
    """Per-node fields of ``state`` (module docstring): ``stress`` and ``moment`` of a sheet's terms, or, with
    ``elbow_moments``, the elbow moments of an edge network summed at their apex nodes."""
    n = model.node_count
    out = {}
    for term in getattr(model, "terms", ()):
        name = SHEET_FIELDS.get(term.name)
        if name is None or term.count == 0:
            continue
        p = principal(state.terms[term.name].numpy())
        out[name] = triangle_to_nodes(term.triangles, term.area, p, n)
    if elbow_moments and "moment" not in out and model.elbow_count:
        m = state.moments.numpy().astype(np.float64)
        out["moment"] = np.bincount(model.elbows[:, 0], weights=m, minlength=n)
    return out


def auto_color(color_by: str | None, has_stress: bool, has_edges: bool) -> str | None:
    """``color_by`` with "auto" resolved: the membrane's stress for a sheet, the edge tension otherwise."""
    if color_by != "auto":
        return color_by
    return "stress" if has_stress else "tension" if has_edges else None


def frame_velocities(mode: str, prev: tuple | None, cur: tuple, nxt: tuple | None, fps: float) -> np.ndarray:
    """Velocities [units/s] of frame ``cur`` = (time code, positions, given velocities or None), from its
    neighbours (same tuples, None at the ends) by ``mode`` (module docstring); codes are divided by ``fps``."""
    tc, pos, given = cur[:3]
    if mode == "state" and given is not None:
        return given
    if mode == "backward" and prev is not None:
        lo, hi = prev, cur
    else:
        lo = prev if (mode != "backward" and prev is not None) else cur
        hi = nxt if nxt is not None else cur
    dt = (hi[0] - lo[0]) / fps
    return (hi[1] - lo[1]) / dt if dt > 0 else np.zeros_like(pos)

"""A 1 m sheet hanging from its two top corners, each held by a 5 cm patch (every node within 5 cm of the corner),
the drape scene's material: the top edge's middle sags by the same amount on a grid, an irregular Delaunay mesh and
a square lattice turned by 30 degrees. The patches lie in the plane the sheet hangs in, as clips holding a curtain;
a sheet that starts horizontal keeps horizontal patches, which force a 90 degree fold at their rim that these meshes
do not resolve (docs/cloth_validation.md, section 6).

The sag is the implicit integrator's after 1.5 s from the flat vertical sheet with an air damping of 4 /s: within
0.01 mm of ``solve_static``'s equilibrium (13.08, 13.02, 12.99 mm) in half its time."""

from __future__ import annotations

import numpy as np
import pytest
import sheet_reference as ref

import warpnet
from warpnet.core.sim import Simulator
from warpnet.integrators import ImplicitSolver

N = 24  # nodes per side: h = 43.5 mm, three nodes in each patch
PATCH = 0.05  # [m]


def _sheet(kind: str) -> warpnet.ClothNetwork:
    """The 1 m square in the vertical xz plane (top edge at z = 1 m), of spacing 1 / (N - 1)."""
    if kind == "grid":
        return warpnet.cloth_grid(N, N, (1.0, 1.0), orientation="xz")
    h = 1.0 / (N - 1)
    if kind == "irregular":
        pts = ref.strip_points(1.0, 1.0, 0.0, h, "irregular", seed=7)
    else:
        pts = ref.strip_points(1.0, 1.0, 0.0, h, "grid", angle_deg=30.0)
    x, tri = ref.delaunay(np.unique(np.round(pts, 12), axis=0))
    return warpnet.from_mesh((x[:, [0, 2, 1]], tri), weld=False)


def _sag(kind: str) -> float:
    """Sag [m] of the top edge's node nearest to its middle."""
    net = _sheet(kind)
    x0 = net.positions
    corners = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    held = np.flatnonzero(np.linalg.norm(x0[:, None] - corners[None], axis=2).min(axis=1) <= PATCH + 1e-9)
    assert len(held) >= 6  # three nodes or more in each patch
    mat = warpnet.ClothMaterial(0.2, 2000.0, 2e-5, shear_stiffness=20.0)
    model = net.model(mat, "cpu", pinned=held, gravity=(0.0, 0.0, -9.81), damping=4.0)
    sim = Simulator(model, dt=1.0 / 150.0, substeps=5, solver=ImplicitSolver(model, tol=1e-2))
    mid = int(np.argmin(np.linalg.norm(x0 - [0.5, 0.0, 1.0], axis=1)))
    assert abs(x0[mid, 0] - 0.5) < 0.6 / (N - 1) and x0[mid, 2] > 1.0 - 0.6 / (N - 1)
    sim.run(40)
    before = x0[mid, 2] - sim.state.positions.numpy()[mid, 2]
    sim.run(5)
    sag = float(x0[mid, 2] - sim.state.positions.numpy()[mid, 2])
    assert sag == pytest.approx(before, rel=0.01)  # settled
    return sag


@pytest.mark.slow
def test_corner_patches_sag_alike_on_three_meshes():
    sags = {kind: _sag(kind) for kind in ("grid", "irregular", "lattice-30")}
    assert 0.005 < sags["grid"] < 0.05, sags  # a sag, not a hang from the patches nor a flat top edge
    spread = (max(sags.values()) - min(sags.values())) / np.mean(list(sags.values()))
    assert spread < 0.10, sags

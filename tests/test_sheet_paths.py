"""The solver's paths on a sheet cloth agree: the left-out edge pass (edges of zero stiffness and zero offsets)
against the edge kernel, on a perturbed, moving, damped 12 x 12 drape cloth; and the scatter substep against
gather on the same cloth."""

import numpy as np
import pytest
import warp as wp
from tolerances import TWO_PATHS

import warpnet
from warpnet.scenes import builtin_scene


def _cloth(device, damped=True):
    sc = builtin_scene("drape").with_overrides({"network.nx": 12, "network.ny": 12})
    if damped:
        sc = sc.with_overrides({"material.stretch_damping": 1e-4, "material.bending_damping": 1e-3})
    model, _, _ = sc.build(device)
    rng = np.random.default_rng(3)
    x = model.initial_positions + 0.01 * rng.standard_normal((model.node_count, 3))
    v = rng.standard_normal((model.node_count, 3))
    return model, model.state(positions=x, velocities=v)


def _forces(solver, state):
    f = wp.zeros(solver.model.node_count, dtype=wp.vec3, device=solver.model.device)
    solver.internal_forces(state, f)
    terms = {k: a.numpy().astype(np.float64) for k, a in state.terms.items()}
    return f.numpy().astype(np.float64), terms


@pytest.mark.parametrize("damped", [False, True])
def test_left_out_edge_pass_matches_the_edge_kernel(device, damped):
    model, state = _cloth(device, damped)
    idle = warpnet.SemiImplicitSolver(model)
    assert idle._zero_edges
    full = warpnet.SemiImplicitSolver(model)
    full._zero_edges = False  # the edge kernel runs: its zero forces and T = T_off = 0
    fa, ta = _forces(idle, state)
    fb, tb = _forces(full, state)
    scale = np.abs(fb).max()
    assert scale > 1e-3
    np.testing.assert_allclose(fa, fb, rtol=0, atol=2e-6 * scale)
    for name in ("membrane", "plate"):
        np.testing.assert_allclose(ta[name], tb[name], rtol=0, atol=TWO_PATHS * np.abs(tb[name]).max())
    assert not np.any(state.tensions.numpy())


def test_prestressed_edges_keep_the_edge_pass(device):
    model, _ = _cloth(device, damped=False)
    state = model.state(tensions=np.full(model.edge_count, 0.5))
    solver = warpnet.SemiImplicitSolver(model)
    assert not solver._edges_idle(state)  # T_off = 0.5 N: the edges pull
    f = wp.zeros(model.node_count, dtype=wp.vec3, device=model.device)
    solver.internal_forces(state, f)
    corner = 0  # two edges of T = 0.5 N along +x and +y from the corner node
    np.testing.assert_allclose(f.numpy()[corner, :2], [0.5, 0.5], atol=1e-3)


def test_sheet_substeps_scatter_equal_gather(device):
    model, state = _cloth(device)
    out = []
    for acc in ("scatter", "gather"):
        solver = warpnet.SemiImplicitSolver(model, accumulate=acc)
        a, b = state.clone(), state.clone()
        for _ in range(20):
            solver.step(a, b, 2e-5)
            a, b = b, a
        out.append(a.positions.numpy().astype(np.float64))
    moved = np.abs(out[0] - state.positions.numpy()).max()
    assert moved > 1e-5
    np.testing.assert_allclose(out[0], out[1], rtol=0, atol=1e-5 * moved)

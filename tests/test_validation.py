"""Bad input gets a ValueError naming the element and the value, before any kernel runs."""

import re

import numpy as np
import pytest

import warpnet

X = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0], [0.0, 1.0, 0.5]])
E = np.array([[0, 1], [1, 2], [2, 3]])


def build(**kw):
    args = dict(positions=X, edges=E, masses=1.0, edge_stiffness=1.0, elbow_stiffness=1.0, device="cpu")
    args.update(kw)
    return warpnet.Model.from_arrays(**args)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(edges=[[0, 1], [2, 2]]), r"edges\[1\] = \[2, 2\]: self-loop"),
        (dict(edges=[[0, 1], [1, 2], [1, 0]]), r"edges\[2\] = \[1, 0\] repeats edges\[0\]"),
        (dict(edges=[[0, 1], [1, 7]]), r"edges\[1\] = \[1, 7\]: node index out of range"),
        (dict(edges=[[0, 1], [-1, 2]]), r"edges\[1\].*out of range"),
        (dict(positions=np.vstack([X, X[:1]]), edges=[[0, 4]]), r"edges\[0\] = \[0, 4\]: zero length"),
        (
            dict(positions=np.where(np.arange(12).reshape(4, 3) == 7, np.nan, X)),
            r"positions\[2\] is not finite",
        ),
        (dict(masses=[1.0, 1.0, 0.0, 1.0]), r"masses\[2\] = 0.0: a free node needs a positive mass"),
        (dict(masses=[1.0, -1.0, 1.0, 1.0]), r"masses\[1\] = -1.0"),
        (dict(edge_stiffness=[1.0, -2.0, 1.0]), r"edge_stiffness\[1\] = -2.0: must be >= 0"),
        (dict(elbow_stiffness=[1.0, -3.0]), r"elbow_stiffness\[1\] = -3.0: must be >= 0"),
        (dict(edge_stiffness=[1.0, 1.0]), r"edge_stiffness: expected shape \(3,\), got \(2,\)"),
        (dict(positions=X[:, :2]), r"positions: expected shape \(n, 3\), got \(4, 2\)"),
        (dict(edges=E.astype(float)), r"edges: expected an integer array, got dtype float64"),
        (dict(edges=E[:, :1]), r"edges: expected shape \(n, 2\)"),
        (dict(positions=X.astype(str)), r"positions: expected a real numeric array"),
        (dict(elbows="some"), r"elbows: unknown policy 'some'"),
        (dict(elbows=[[1, 0, 1]], elbow_stiffness=1.0), r"elbows\[0\] = \[1, 0, 1\]: .*p > q"),
        (
            dict(elbows=[[0, 1, 0]], elbow_stiffness=1.0),
            r"elbows\[0\] = \[0, 1, 0\]: edge 1 = \[1, 2\] does not meet node 0",
        ),
        (dict(rest_lengths=[1.0, np.inf, 1.0]), r"rest_lengths\[1\] is not finite"),
        (dict(damping=-1.0), r"damping = -1.0"),
        (dict(pinned=[9]), r"pinned\[0\] = 9: node index out of range"),
    ],
)
def test_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        build(**kw)


def test_pinned_node_may_have_zero_mass():
    model = build(masses=[0.0, 1.0, 1.0, 1.0], pinned=[0])
    assert model.node_inv_mass.numpy()[0] == 0.0


def test_blow_up_names_substep_and_node():
    # a stiff spring far too stiff for dt: the explicit scheme diverges and must stop with a clear error
    model = warpnet.Model.from_arrays(
        [[0.0, 0, 0], [1.0, 0, 0]], [[0, 1]], 1e-3, 1e9, device="cpu", pinned=[0], rest_lengths=[0.5]
    )
    sim = warpnet.Simulator(model, dt=1e-2, substeps=20)
    with pytest.raises(warpnet.NonFiniteStateError, match=r"^substep \d+, node 1: "):
        sim.run(10)


def test_blow_up_names_the_time_of_a_run_that_starts_late():
    # a run resumed at t = 5 s: the substep the guard names and the time it prints are those of the device clock
    model = warpnet.Model.from_arrays(
        [[0.0, 0, 0], [1.0, 0, 0]], [[0, 1]], 1e-3, 1e9, device="cpu", pinned=[0], rest_lengths=[0.5]
    )
    state = model.state()
    start, dt = 5.0, 1e-2
    state.time.assign(np.array([start]))
    sim = warpnet.Simulator(model, dt=dt, substeps=20, state=state)
    assert sim.time == start
    with pytest.raises(warpnet.NonFiniteStateError) as err:
        sim.run(10)
    k, t = re.match(r"^substep (\d+), .*, t = ([0-9.e+-]+) s\)", str(err.value)).groups()
    assert float(t) == pytest.approx(start + (int(k) + 1) * dt, rel=1e-6)

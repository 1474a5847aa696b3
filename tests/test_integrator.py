"""The substepped semi-implicit integrator against closed forms."""

import numpy as np
import pytest
import reference as ref
import warp as wp
from tolerances import TWO_PATHS

import warpnet
from warpnet.beams import chain_beam


def test_two_mass_spring_frequency(device):
    m1, m2, k = 0.3, 0.7, 50.0
    omega = np.sqrt(k * (1 / m1 + 1 / m2))
    model = warpnet.Model.from_arrays([[0.0, 0, 0], [1.0, 0, 0]], [[0, 1]], [m1, m2], k, device=device)
    state = model.state(positions=[[0.0, 0, 0], [1.05, 0, 0]])
    dt = 0.01 / omega
    sim = warpnet.Simulator(model, dt=dt, substeps=50, state=state)
    ext = []
    sim.run(400, lambda s: ext.append(float(s.state.tensions.numpy()[0])))
    ext = np.array(ext)
    t = dt * 50 * np.arange(1, len(ext) + 1)
    # upward zero crossings of the tension, linearly interpolated
    up = np.flatnonzero((ext[:-1] < 0) & (ext[1:] >= 0))
    tc = t[up] - ext[up] * (t[up + 1] - t[up]) / (ext[up + 1] - ext[up])
    period = np.diff(tc).mean()
    assert 2 * np.pi / period == pytest.approx(omega, rel=5e-3)


@pytest.mark.slow
def test_free_network_energy_is_conserved(device):
    rng = np.random.default_rng(11)
    x, e = ref.random_network(rng, n=10, extra_edges=8)
    model = warpnet.Model.from_arrays(x, e, rng.uniform(0.5, 1.5, len(x)), 100.0, 0.5, "all", device)
    v = rng.normal(scale=0.3, size=x.shape)
    v -= np.average(v, axis=0, weights=model.node_mass_np)
    state = model.state(velocities=v)
    e0 = warpnet.total_energy(model, state)
    sim = warpnet.Simulator(model, dt=2e-4, substeps=1000, state=state)
    energies = []
    sim.run(100, lambda s: energies.append(warpnet.total_energy(model, s.state)))
    assert sim.frame * sim.substeps == 100_000
    assert np.abs(np.array(energies) - e0).max() <= 0.01 * e0


@pytest.mark.parametrize("segments,correction,tol", [(20, True, 0.005), (80, False, 0.02)])
@pytest.mark.slow
def test_chain_cantilever_static_tip_load(segments, correction, tol):
    length, EA, EI, rhoA, P = 1.0, 1e3, 1.0, 1.0, 1e-3
    beam = chain_beam(segments, length=length, EA=EA, EI=EI, rhoA=rhoA, clamp_correction=correction)
    forces = np.zeros((len(beam.positions), 3))
    forces[beam.tip, 1] = -P
    omega1 = 1.8751**2 * np.sqrt(EI / (rhoA * length**4))
    model = beam.model("cpu", pinned=beam.clamp, node_forces=forces, damping=2 * omega1)
    h = length / segments
    dt = 0.25 * h * h / np.sqrt(EI / rhoA)  # below the stability limit of the chain's shortest bending wave
    sim = warpnet.Simulator(model, dt=dt, substeps=2000)
    frames = int(np.ceil(12.0 / omega1 / sim.frame_dt))
    sim.run(frames)
    tip = sim.state.positions.numpy()[beam.tip, 1]
    assert -tip == pytest.approx(P * length**3 / (3 * EI), rel=tol)


@pytest.mark.slow
def test_tension_and_moment_do_not_drift():
    # 10^6 substeps of a vibrating, prestressed triangle with a bent elbow: T - K (l - l0) and M + J (theta - theta0)
    # must equal their initial offsets to round-off
    x = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.2, 0.9, 0.1]])
    e = np.array([[0, 1], [1, 2], [0, 2]])
    model = warpnet.Model.from_arrays(x, e, 1.0, 40.0, 2.0, "all", "cpu")
    t0 = np.array([1.0, -0.5, 0.25])
    m0 = np.array([0.1, -0.2, 0.3])
    v = np.array([[0.0, 0, 0], [0.1, 0.2, 0], [-0.1, 0.0, 0.3]])
    v -= v.mean(axis=0)  # no net momentum, so the bounded-motion check below is meaningful
    state = model.state(tensions=t0, moments=m0, velocities=v)
    sim = warpnet.Simulator(model, dt=1e-3, substeps=10_000, state=state)
    sim.run(100)
    assert sim.frame * sim.substeps == 1_000_000
    s = sim.state
    xs = s.positions.numpy().astype(np.float64)
    net = ref.Network(model.edges, model.elbows, model.node_count)
    ell, _ = ref.directors(net, xs)
    off_t = s.tensions.numpy() - model.edge_stiffness_np * (ell - model.edge_rest_length_np)
    off_m = s.moments.numpy() + model.elbow_stiffness_np * (ref.angles(net, xs) - (np.pi - model.elbow_rest_bend_np))
    init_t = state.tension_offset.numpy()
    init_m = state.moment_offset.numpy()
    # round-off of one float32 evaluation: a few ulps of K l and J theta
    assert np.abs(off_t - init_t).max() <= 8 * np.finfo(np.float32).eps * 40.0 * ell.max()
    assert np.abs(off_m - init_m).max() <= 8 * np.finfo(np.float32).eps * 2.0 * np.pi
    assert np.abs(xs).max() < 10.0  # it stayed a bounded oscillation


@pytest.mark.parametrize("set_later", [False, True])
def test_gravity_and_damping_closed_form(device, set_later):
    """The closed form, with the damping given to the Model or set on it afterwards (``model.damping = alpha``)."""
    g, alpha, dt, n = -9.81, 0.5, 1e-3, 400
    model = warpnet.Model.from_arrays(
        [[0.0, 0, 0], [1.0, 0, 0]],
        np.zeros((0, 2), dtype=int),
        1.0,
        0.0,
        device=device,
        gravity=(0, 0, g),
        damping=0.0 if set_later else alpha,
    )
    if set_later:
        model.damping = alpha
    sim = warpnet.Simulator(model, dt=dt, substeps=n)
    sim.run(1)
    # v_{k+1} = (v_k + g dt) / (1 + alpha dt), x_{k+1} = x_k + dt v_{k+1}
    r = 1.0 / (1.0 + alpha * dt)
    v = np.zeros(n + 1)
    for k in range(n):
        v[k + 1] = (v[k] + g * dt) * r
    z = dt * v[1:].sum()
    assert sim.state.positions.numpy()[:, 2] == pytest.approx(z, rel=1e-4)
    assert sim.state.velocities.numpy()[:, 2] == pytest.approx(v[-1], rel=1e-4)
    assert sim.state.t == pytest.approx(n * dt, rel=1e-12)


def test_pinned_and_driven_nodes(device):
    spin = warpnet.SpinUp(omega=2.0, duration=1.0)
    x = np.array([[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0], [0.0, 0, 5.0]])
    rot = warpnet.RigidRotation(nodes=[0, 1], angle=spin)
    model = warpnet.Model.from_arrays(
        x, [[0, 1], [1, 2], [2, 3]], 1.0, 100.0, 1.0, "all", device, drivers=[rot], pinned=[3]
    )
    sim = warpnet.Simulator(model, dt=1e-3, substeps=250)
    sim.run(6)
    th, w = spin(1.5)
    xs, vs = sim.state.positions.numpy(), sim.state.velocities.numpy()
    assert xs[0] == pytest.approx([np.cos(th), np.sin(th), 0.0], abs=1e-5)
    assert xs[1] == pytest.approx([2 * np.cos(th), 2 * np.sin(th), 0.0], abs=1e-5)
    assert vs[1] == pytest.approx([-2 * w * np.sin(th), 2 * w * np.cos(th), 0.0], abs=1e-4)
    assert xs[3] == pytest.approx([0.0, 0.0, 5.0], abs=0.0)


def test_host_prescribed_motion_matches_in_kernel_rotation():
    spin = warpnet.SpinUp(omega=3.0, duration=0.5)
    x = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    runs = []
    for angle in (spin, lambda t: spin(t)):  # in-kernel profile, then the same profile from Python
        rot = warpnet.RigidRotation(nodes=[0, 1], angle=angle)
        model = warpnet.Model.from_arrays(x, [[0, 1], [1, 2]], 1.0, 100.0, 1.0, "all", "cpu", drivers=[rot])
        sim = warpnet.Simulator(model, dt=1e-3, substeps=100)
        assert sim.use_graph == (angle is spin)
        sim.run(7)
        runs.append(sim.state.positions.numpy())
    assert np.abs(runs[0] - runs[1]).max() <= 1e-5


def test_spin_up_profile_continuous_at_Ts():
    s = warpnet.SpinUp(6.0, 15.0)
    eps = 1e-9
    (a, da), (b, db) = s(15.0 - eps), s(15.0 + eps)
    assert a == pytest.approx(b, abs=1e-7) and a == pytest.approx(6.0 * 7.5, rel=1e-9)
    assert da == pytest.approx(db, abs=1e-7) and db == 6.0
    # derivative is the finite difference of the angle
    h = 1e-6
    for t in (1.0, 7.5, 14.9, 16.0):
        assert s(t)[1] == pytest.approx((s(t + h)[0] - s(t - h)[0]) / (2 * h), rel=1e-6)


def test_gather_substep_matches_scatter(device):
    # the node-centric option must follow the same trajectory as the default atomic scatter, with every term on
    rng = np.random.default_rng(21)
    x, e = ref.random_network(rng, n=16, extra_edges=14)
    forces = rng.normal(scale=0.1, size=x.shape)
    rot = warpnet.RigidRotation(nodes=[0], angle=warpnet.SpinUp(2.0, 0.5))
    model = warpnet.Model.from_arrays(
        x,
        e,
        rng.uniform(0.5, 1.5, len(x)),
        80.0,
        0.7,
        "all",
        device,
        pinned=[1],
        gravity=(0, 0, -9.81),
        node_forces=forces,
        damping=0.3,
        drivers=[rot],
    )
    v = rng.normal(scale=0.2, size=x.shape)
    runs = []
    for mode in ("scatter", "gather"):
        state = model.state(velocities=v, tensions=np.full(model.edge_count, 0.5))  # prestressed
        sim = warpnet.Simulator(
            model, dt=5e-4, substeps=100, state=state, solver=warpnet.SemiImplicitSolver(model, accumulate=mode)
        )
        sim.run(5)
        runs.append((sim.state.positions.numpy(), sim.state.tensions.numpy(), sim.state.moments.numpy()))
    (xa, ta, ma), (xb, tb, mb) = runs
    assert np.abs(xa - xb).max() <= 1e-5 * np.abs(xa).max()
    assert np.abs(ta - tb).max() <= 1e-4 * np.abs(ta).max()
    assert np.abs(ma - mb).max() <= 1e-4 * np.abs(ma).max()


def test_accumulate_option_is_checked():
    model = warpnet.Model.from_arrays([[0.0, 0, 0], [1.0, 0, 0]], [[0, 1]], 1.0, 1.0, device="cpu")
    with pytest.raises(ValueError, match="accumulate = 'atomic'"):
        warpnet.SemiImplicitSolver(model, accumulate="atomic")


@pytest.mark.parametrize("policy", [pytest.param("straight", marks=pytest.mark.slow), "all"])
def test_fused_force_pass_matches_the_split_kernels(device, policy):
    # The default force pass (edges paired with elbows, one launch) against one launch per term: the same forces,
    # T and M (from the geometry and from the state), and the same trajectory, on a prestressed random network
    # whose edges are shared by several elbows ("all") or by at most two (a cloth grid, "straight").
    rng = np.random.default_rng(5)
    if policy == "all":
        x, e = ref.random_network(rng, n=40, extra_edges=40)
    else:
        g = np.stack(np.meshgrid(np.arange(9.0), np.arange(7.0), indexing="ij"), -1).reshape(-1, 2)
        x = np.c_[g, np.zeros(len(g))]  # straight at rest; deformed below
        idx = np.arange(len(g)).reshape(9, 7)
        e = np.concatenate(
            [np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1), np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1)]
        )
    model = warpnet.Model.from_arrays(
        x,
        e,
        rng.uniform(0.5, 1.5, len(x)),
        rng.uniform(50.0, 90.0, len(e)),
        0.7,
        policy,
        device,
        pinned=[1],
        gravity=(0, 0, -9.81),
        node_forces=rng.normal(scale=0.1, size=x.shape),
        damping=0.3,
    )
    fused = warpnet.SemiImplicitSolver(model, fuse=True)
    split = warpnet.SemiImplicitSolver(model, fuse=False)
    pairs = fused._pairs
    code = pairs.elbow_pair.numpy()
    paired = code[code >= 0] // 2
    # every edge evaluated exactly once: by one elbow (one of its own two edges) or as a lone edge
    assert len(np.unique(paired)) == len(paired) == pairs.paired_edges
    assert np.array_equal(np.sort(np.r_[paired, pairs.lone_edges.numpy()]), np.arange(model.edge_count))
    arms = model.elbows[code >= 0, 1:3]
    assert np.all(arms[np.arange(len(paired)), code[code >= 0] % 2] == paired)
    if policy == "straight":
        assert pairs.paired_edges > 0.7 * model.edge_count  # most edges ride along with an elbow
    y = x + rng.normal(scale=0.1, size=x.shape)
    for from_geometry in (True, False):
        out = []
        for solver in (fused, split):
            state = model.state(positions=y)
            if not from_geometry:
                state.tensions.assign(np.linspace(-1.0, 2.0, model.edge_count))
                state.moments.assign(np.linspace(-0.3, 0.5, model.elbow_count))
            f = wp.zeros(model.node_count, dtype=wp.vec3, device=device)
            solver.internal_forces(state, f, from_geometry=from_geometry)
            out.append((f.numpy(), state.tensions.numpy(), state.moments.numpy()))
        (fa, ta, ma), (fb, tb, mb) = out
        assert np.abs(fa - fb).max() <= 1e-5 * np.abs(fb).max()
        np.testing.assert_allclose(ta, tb, rtol=0, atol=TWO_PATHS * np.abs(tb).max())
        np.testing.assert_allclose(ma, mb, rtol=0, atol=TWO_PATHS * np.abs(mb).max())
    refill = warpnet.SemiImplicitSolver(model, fuse=True)
    refill._reset_forces = True  # the integrator refills F^e instead of a memset (the CUDA default)
    fused._reset_forces = False
    runs = []
    for solver in (fused, split, refill):
        sim = warpnet.Simulator(model, dt=5e-4, substeps=100, state=model.state(positions=y), solver=solver)
        sim.run(3)
        runs.append(sim.state.positions.numpy())
    assert np.abs(runs[0] - runs[1]).max() <= 1e-5 * np.abs(runs[1]).max()
    if device == "cpu":  # same summation order: the refill changes nothing
        np.testing.assert_array_equal(runs[2], runs[0])
    assert np.abs(runs[2] - runs[0]).max() <= 1e-5 * np.abs(runs[0]).max()

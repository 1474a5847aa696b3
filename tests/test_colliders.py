"""Rigid colliders: no node ends a substep inside a shape, Coulomb friction against closed forms, moving shapes."""

import math

import numpy as np
import pytest

import warpnet
from warpnet.cloth.colliders import Box, Capsule, Colliders, LinearPath, Oscillation, Plane, Sphere

G = 9.81


def cloth_grid(nx, ny, size=1.0, z=0.5, *, device="cpu", stiffness=100.0, density=0.2, bend=1e-5, **kw):
    """A square cloth of nx x ny nodes in the plane at height z [m]: structural and shear edges, straight elbows,
    uniform node masses of an areal density [kg/m^2]."""
    u, v = np.meshgrid(np.linspace(-size / 2, size / 2, nx), np.linspace(-size / 2, size / 2, ny), indexing="ij")
    x = np.stack([u.ravel(), v.ravel(), np.full(u.size, z)], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    edges = np.concatenate(
        [
            np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], 1),
            np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
            np.stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()], 1),
            np.stack([idx[1:, :-1].ravel(), idx[:-1, 1:].ravel()], 1),
        ]
    )
    mass = density * size * size / (nx * ny)
    kw.setdefault("gravity", (0.0, 0.0, -G))
    return warpnet.Model.from_arrays(x, edges, mass, stiffness, bend, "straight", device, **kw)


# -- an independent NumPy signed distance, to check the kernel's result ----------------------------------------
def signed_distance(shape, x, t):
    """Signed distance [m] of points x (n, 3) to a shape at time t (translation paths only)."""
    paths = () if shape.path is None else (shape.path,) if not isinstance(shape.path, tuple) else shape.path
    disp = np.zeros(3)
    for p in paths:
        if isinstance(p, LinearPath):
            disp += np.asarray(p.velocity) * np.clip(t - p.start, 0.0, p.stop - p.start)
        else:
            disp += np.asarray(p.amplitude) * np.sin(2 * np.pi * p.frequency * t + p.phase)
    if isinstance(shape, Plane):
        n = np.asarray(shape.normal, float) / np.linalg.norm(shape.normal)
        return (x - disp) @ n - shape.offset
    if isinstance(shape, Sphere):
        return np.linalg.norm(x - disp - np.asarray(shape.center), axis=1) - shape.radius
    if isinstance(shape, Capsule):
        a, b = np.asarray(shape.p0) + disp, np.asarray(shape.p1) + disp
        s = np.clip((x - a) @ (b - a) / np.dot(b - a, b - a), 0.0, 1.0)
        return np.linalg.norm(x - a - s[:, None] * (b - a), axis=1) - shape.radius
    rot = np.asarray(shape.rotation, float)
    if rot.shape == (4,):  # quaternion (x, y, z, w) -> matrix
        qx, qy, qz, qw = rot / np.linalg.norm(rot)
        rot = 2 * np.outer([qx, qy, qz], [qx, qy, qz]) + (qw * qw - qx * qx - qy * qy - qz * qz) * np.eye(3)
        rot += 2 * qw * np.array([[0, -qz, qy], [qz, 0, -qx], [-qy, qx, 0]])
    q = np.abs((x - disp - np.asarray(shape.center)) @ rot) - np.asarray(shape.half_extents)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def worst_penetration(shapes, x, t, h):
    """max over nodes and shapes of (h - distance) / h."""
    return max(float(np.max(h - signed_distance(s, x, t))) for s in shapes) / h


SCENE = (
    Plane((0.0, 0.0, 1.0), 0.0, friction=0.6),
    Sphere((-0.2, 0.0, 0.2), 0.2, friction=0.4),
    Box((0.25, 0.1, 0.1), (0.15, 0.12, 0.1), rotation=(0.0, 0.0, math.sin(0.3), math.cos(0.3)), friction=0.5),
)


def test_cloth_on_sphere_box_and_ground_never_penetrates(device):
    h = 0.01
    model = cloth_grid(20, 20, z=0.45, device=device, damping=0.5)
    colliders = Colliders(model, SCENE, thickness=h)
    solver = warpnet.SemiImplicitSolver(model, post_step=[colliders])
    sim = warpnet.Simulator(model, dt=1.0 / (60 * 64), substeps=64, solver=solver)
    worst = []

    def check(s):
        x = s.state.positions.numpy().astype(np.float64)
        worst.append(worst_penetration(SCENE, x, s.state.t, h))
        assert colliders.penetration(s.state).max() <= 0.01 * h

    sim.run(60, check)
    assert max(worst) <= 0.01, f"worst penetration {max(worst):.3%} of the thickness"
    x = sim.state.positions.numpy()
    assert x[:, 2].min() < 0.05 and x[:, 2].max() > 0.2  # it did fall and drape over the shapes


@pytest.mark.slow
def test_moving_shapes_substep_level(device):
    # An oscillating sphere and a capsule rising through the falling cloth: checked after every substep.
    h = 0.008
    shapes = (
        Plane(friction=0.5),
        Sphere((0.0, 0.0, 0.25), 0.2, friction=0.3, path=Oscillation((0.15, 0.0, 0.0), 1.5)),
        Capsule((-0.4, 0.3, 0.0), (0.4, 0.3, 0.0), 0.05, path=LinearPath((0.0, 0.0, 0.8), start=0.15, stop=0.5)),
    )
    model = cloth_grid(16, 16, z=0.5, device=device, damping=0.5)
    colliders = Colliders(model, shapes, thickness=h)
    solver = warpnet.SemiImplicitSolver(model, post_step=[colliders])
    a, b = model.state(), model.state()
    dt = 1.0 / (60 * 48)
    worst = 0.0
    for _ in range(int(0.7 / dt)):
        solver.step(a, b, dt)
        a, b = b, a
        worst = max(worst, worst_penetration(shapes, a.positions.numpy().astype(np.float64), a.t, h))
    assert worst <= 0.01, f"worst penetration {worst:.3%} of the thickness"
    x = a.positions.numpy().astype(np.float64)
    for shape in shapes:  # the cloth ends touching every shape, the raised capsule and moving sphere included
        assert signed_distance(shape, x, a.t).min() < 2.0 * h


def single_node(x0, v0, device, **kw):
    return warpnet.Model.from_arrays(
        [x0],
        np.zeros((0, 2), int),
        1.0,
        0.0,
        elbows="none",
        device=device,
        velocities=[v0],
        gravity=(0.0, 0.0, -G),
        **kw,
    )


def run_node(model, shapes, h, t_end, dt=1e-3, use_graph=None):
    solver = warpnet.SemiImplicitSolver(model, post_step=[Colliders(model, shapes, thickness=h)])
    sim = warpnet.Simulator(model, dt=dt, substeps=10, solver=solver, use_graph=use_graph)
    ts, xs, vs = [], [], []

    def rec(s):
        ts.append(s.time)
        xs.append(s.state.positions.numpy()[0].astype(np.float64))
        vs.append(s.state.velocities.numpy()[0].astype(np.float64))

    sim.run(int(round(t_end / sim.frame_dt)), rec)
    return np.array(ts), np.array(xs), np.array(vs)


@pytest.mark.parametrize("mu", [0.0, 0.3])
def test_sliding_on_ground_decelerates_at_mu_g(device, mu):
    h, v0 = 0.005, 3.0
    model = single_node([0.0, 0.0, h], [v0, 0.0, 0.0], device)
    t, x, v = run_node(model, [Plane(friction=mu)], h, 0.8)
    if mu == 0.0:
        np.testing.assert_allclose(v[:, 0], v0, rtol=1e-6)
    else:
        slope = np.polyfit(t, v[:, 0], 1)[0]
        assert -slope == pytest.approx(mu * G, rel=0.02)
        np.testing.assert_allclose(v[:, 0], v0 - mu * G * t, atol=0.02 * v0)
        # the position follows the same deceleration (the tangential move is corrected with the velocity)
        np.testing.assert_allclose(x[:, 0], v0 * t - 0.5 * mu * G * t * t, atol=5e-3)
    np.testing.assert_allclose(x[:, 2], h, atol=1e-6)  # kept on the offset surface
    assert np.abs(v[:, 2]).max() < 1e-6


@pytest.mark.parametrize("mu", [0.2, 0.8])
def test_inclined_plane_slides_or_sticks(device, mu):
    alpha, h = math.radians(25.0), 0.01
    n = np.array([-math.sin(alpha), 0.0, math.cos(alpha)])
    down = np.array([-math.cos(alpha), 0.0, -math.sin(alpha)])  # down the slope
    model = single_node(h * n, [0.0, 0.0, 0.0], device)
    t, x, v = run_node(model, [Plane(n, 0.0, friction=mu)], h, 0.6)
    along = v @ down
    if mu < math.tan(alpha):
        slope = np.polyfit(t, along, 1)[0]
        assert slope == pytest.approx(G * (math.sin(alpha) - mu * math.cos(alpha)), rel=0.02)
    else:
        assert np.abs(v).max() < 1e-5 and np.abs(x - h * n).max() < 1e-5  # static friction holds it
    np.testing.assert_allclose(x @ n, h, atol=1e-5)


def test_moving_ground_carries_node_by_friction(device):
    # A belt moving at 1 m/s under a resting node: friction accelerates it at mu g until it moves with the belt.
    mu, h, speed = 0.4, 0.005, 1.0
    model = single_node([0.0, 0.0, h], [0.0, 0.0, 0.0], device)
    t, _, v = run_node(model, [Plane(friction=mu, path=LinearPath((speed, 0.0, 0.0)))], h, 0.5)
    np.testing.assert_allclose(v[:, 0], np.minimum(mu * G * t, speed), atol=0.01)


def test_oscillating_sphere_carries_resting_node(device):
    # A sphere shaking vertically (peak acceleration A w^2 < g): the node on top rides it without lifting off.
    amp, freq, r, h = 0.01, 2.0, 0.3, 0.01
    sphere = Sphere((0.0, 0.0, 0.0), r, path=Oscillation((0.0, 0.0, amp), freq))
    model = single_node([0.0, 0.0, r + h], [0.0, 0.0, 0.0], device)
    t, x, v = run_node(model, [sphere], h, 1.0)
    w = 2 * math.pi * freq
    np.testing.assert_allclose(x[:, 2], r + h + amp * np.sin(w * t), atol=2e-4)
    np.testing.assert_allclose(v[:, 2], amp * w * np.cos(w * t), atol=0.01 * amp * w)
    # the path is read from state.time on the device: a replayed graph moves the shape exactly as eager launches
    _, x_eager, _ = run_node(model, [sphere], h, 1.0, use_graph=False)
    np.testing.assert_array_equal(x, x_eager)


def test_per_node_thickness(device):
    h = np.array([0.002, 0.01, 0.03])
    x = np.array([[0.0, 0.0, 0.1], [0.5, 0.0, 0.2], [1.0, 0.0, 0.0]])
    model = warpnet.Model.from_arrays(
        x, np.zeros((0, 2), int), 1.0, 0.0, elbows="none", device=device, gravity=(0.0, 0.0, -G)
    )
    solver = warpnet.SemiImplicitSolver(model, post_step=[Colliders(model, Plane(), thickness=h)])
    sim = warpnet.Simulator(model, dt=1e-3, substeps=50, solver=solver)
    sim.run(20)
    np.testing.assert_allclose(sim.state.positions.numpy()[:, 2], h, rtol=1e-5)


def test_pinned_nodes_are_left_alone(device):
    model = single_node([0.0, 0.0, -0.5], [0.0, 0.0, 0.0], device, pinned=[0])
    t, x, _ = run_node(model, [Plane()], 0.01, 0.05)
    np.testing.assert_allclose(x[-1], [0.0, 0.0, -0.5])


def test_rotation_matrix_equals_quaternion():
    c, s = math.cos(0.4), math.sin(0.4)
    x = np.random.default_rng(0).uniform(-1, 1, (200, 3))
    model = warpnet.Model.from_arrays(x, np.zeros((0, 2), int), 1.0, 0.0, elbows="none", device="cpu")
    quat = Box((0.1, 0.0, 0.0), (0.3, 0.2, 0.1), rotation=(0.0, 0.0, math.sin(0.2), math.cos(0.2)))
    mat = Box((0.1, 0.0, 0.0), (0.3, 0.2, 0.1), rotation=[[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    state = model.state()
    for box in (quat, mat):
        depth = Colliders(model, [box], thickness=0.05).penetration(state)
        np.testing.assert_allclose(depth, np.maximum(0.05 - signed_distance(box, x, 0.0), 0.0), atol=1e-6)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: Sphere((0.0, 0.0, 0.0), -0.1), r"Sphere\.radius = -0\.1"),
        (lambda: Plane((0.0, 0.0, 0.0)), r"Plane\.normal = \[0\.0, 0\.0, 0\.0\]"),
        (lambda: Sphere((0.0, float("nan"), 0.0), 1.0), r"Sphere\.center = \[0\.0, nan, 0\.0\]"),
        (lambda: Box(half_extents=(1.0, -1.0, 1.0)), r"Box\.half_extents = \[1\.0, -1\.0, 1\.0\]"),
        (lambda: Box(rotation=np.diag([1.0, 1.0, -1.0])), r"Box\.rotation"),
        (lambda: Capsule(radius=-1.0), r"Capsule\.radius = -1\.0"),
        (lambda: Sphere(friction=-0.2), r"Sphere\.friction = -0\.2"),
        (lambda: Sphere(path=(LinearPath(), LinearPath())), r"Sphere\.path"),
        (lambda: LinearPath((0.0, 0.0, 1.0), start=1.0, stop=0.5), r"LinearPath\.start, stop = 1\.0, 0\.5"),
    ],
)
def test_bad_shapes_are_named(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize(
    "h,match",
    [(0.0, r"thickness = 0\.0"), (-1e-3, r"thickness = -0\.001"), (np.array([0.01, 0.0]), r"thickness\[1\] = 0\.0")],
)
def test_bad_thickness_is_named(h, match):
    model = warpnet.Model.from_arrays([[0.0, 0, 0], [1.0, 0, 0]], [[0, 1]], 1.0, 1.0, device="cpu")
    with pytest.raises(ValueError, match=match):
        Colliders(model, [Plane()], thickness=h)

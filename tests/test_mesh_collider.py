"""Mesh colliders (warp.Mesh queries): the same drop as the analytic sphere, an animated mesh pushing a cloth
(closed form, and the analytic box on the same path), and the input checks."""

from __future__ import annotations

import numpy as np
import pytest

from warpnet.cloth import Box, ClothMaterial, Colliders, LinearPath, Sphere, grid
from warpnet.cloth.mesh import box_mesh, sphere_mesh
from warpnet.cloth.mesh_collider import MeshCollider, MeshColliders
from warpnet.core.sim import Simulator
from warpnet.core.solver import SemiImplicitSolver
from warpnet.core.stability import critical_time_step

H = 0.005  # [m], the cloth's contact thickness


def _run(net, material, term_of, seconds: float, *, gravity=(0.0, 0.0, -9.81), damping=0.0, safety=0.5):
    model = net.model(material, "cpu", gravity=gravity, damping=damping)
    term = term_of(model)
    substeps = int(np.ceil(1 / 30 / (safety * critical_time_step(model))))
    sim = Simulator(model, dt=1 / 30 / substeps, substeps=substeps, solver=SemiImplicitSolver(model, post_step=[term]))
    sim.run(round(seconds * 30))
    return sim, term


@pytest.mark.slow
def test_mesh_sphere_matches_the_analytic_sphere():
    """A 64 x 64 cloth (0.4 m, heavy and soft so that the test stays short) dropped 2 cm onto a ball of radius
    0.3 m: after 1 s on a 96 x 48 UV sphere (its facets lie at most r (1 - cos(pi/96)) = 0.16 mm inside the
    sphere) the nodes are within 1 mm of the run on the analytic sphere, and no deeper than 1 % of the
    thickness."""
    net = grid(64, 64, (0.4, 0.4), origin=(-0.2, -0.2, 0.62))
    # the edge/elbow mapping: a sheet that resists shear (the default membrane) wrinkles over a ball, and two runs
    # on slightly different spheres may pick different wrinkles; this test is about the collider
    mat = ClothMaterial(1.0, 50.0, 1e-5, bending="straight")
    center, radius = (0.0, 0.0, 0.3), 0.3
    pts, tris = sphere_mesh(center, radius, 96, 48)
    kw = dict(damping=2.0, safety=0.8)
    ref, ana = _run(net, mat, lambda m: Colliders(m, [Sphere(center, radius, friction=1.0)], H), 1.0, **kw)
    sim, mesh = _run(net, mat, lambda m: MeshColliders(m, [MeshCollider(pts, tris, friction=1.0)], H), 1.0, **kw)
    x_ref, x = ref.state.positions.numpy(), sim.state.positions.numpy()
    d = np.linalg.norm(x - x_ref, axis=1)
    assert d.max() < 1e-3, d.max()
    assert np.linalg.norm(x_ref - center, axis=1).min() > radius  # it did land on the ball
    assert x_ref[:, 2].min() < 0.5  # ... and drape over it
    assert mesh.penetration(sim.state).max() <= 0.01 * H
    assert ana.penetration(ref.state).max() <= 0.01 * H


@pytest.mark.parametrize("kind", ["mesh", "analytic"])
def test_animated_mesh_pushes_a_cloth(kind):
    """A box rising at u = (0.2, 0, 0.5) m/s meets a weightless cloth at z = 0 at t_c = (0.05 - h) / 0.5 = 0.09 s;
    contact is inelastic and friction (mu = 1 > |u_t| / |u_n|) makes it stick, so afterwards every node rides on
    the box: z = z_top(t) + h, V = u, x = x0 + 0.2 (t - t_c) (to within a substep's travel)."""
    net = grid(10, 10, (0.2, 0.2), origin=(-0.1, -0.1, 0.0))
    mat = ClothMaterial(0.2, 100.0, 0.0)
    u = np.array([0.2, 0.0, 0.5])
    lo = np.array([0.0, 0.0, -0.15])  # box centre at t = 0: top face at z = -0.05
    half = (0.3, 0.3, 0.1)
    if kind == "mesh":
        pts, tris = box_mesh(lo, half)
        keys = np.stack([pts, pts + u])  # keyframes at 0 and 1 s

        def term(m):
            return MeshColliders(m, MeshCollider(keys, tris, times=[0.0, 1.0], friction=1.0), H)
    else:

        def term(m):
            return Colliders(m, Box(tuple(lo), half, friction=1.0, path=LinearPath(tuple(u))), H)

    sim, coll = _run(net, mat, term, 0.3, gravity=(0.0, 0.0, 0.0))
    x, v = sim.state.positions.numpy(), sim.state.velocities.numpy()
    t, t_contact = sim.time, (0.05 - H) / 0.5
    np.testing.assert_allclose(x[:, 2], -0.05 + 0.5 * t + H, atol=1e-6)
    # Without gravity nothing presses the cloth on the box after the impact, so friction no longer acts and the
    # cloth keeps a faint in-plane elastic ringing (|dV| ~ 1e-4 m/s) on top of the box's velocity.
    np.testing.assert_allclose(v, np.broadcast_to(u, v.shape), atol=1e-3)
    np.testing.assert_allclose(x[:, 0] - net.positions[:, 0], 0.2 * (t - t_contact), atol=0.2 * sim.dt + 1e-6)
    if kind == "mesh":
        assert not coll.graph_capturable  # the BVH refit is a host call


def test_static_mesh_is_graph_capturable_and_checks_its_input():
    pts, tris = box_mesh()
    net = grid(3, 3)
    model = net.model(ClothMaterial(0.2, 100.0, 0.0), "cpu")
    assert MeshColliders(model, MeshCollider(pts, tris)).graph_capturable
    with pytest.raises(ValueError, match=r"triangles\[0\] = \[0, 1, 99\]: vertex index out of range \[0, 8\)"):
        MeshCollider(pts, np.array([[0, 1, 99]]))
    with pytest.raises(ValueError, match=r"times\[1\] = 0.0: keyframe times must be finite and increasing"):
        MeshCollider(np.stack([pts, pts]), tris, times=[0.0, 0.0])
    with pytest.raises(ValueError, match=r"2 times for 1 keyframes"):
        MeshCollider(pts, tris, times=[0.0, 1.0])
    with pytest.raises(ValueError, match=r"friction = -1: must be finite and >= 0"):
        MeshCollider(pts, tris, friction=-1)
    with pytest.raises(ValueError, match=r"colliders\[0\] = .*: expected a MeshCollider"):
        MeshColliders(model, [Sphere()])


def test_from_usd_reads_animation_in_world_meters_and_seconds(tmp_path):
    """Keys from an animated parent transform and from time-sampled points, at tc / timeCodesPerSecond after the
    stage's start, in meters (metersPerUnit = 0.01) and in world space."""
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom, Vt

    path = tmp_path / "set.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(24.0)
    stage.SetStartTimeCode(1.0)
    rig = UsdGeom.Xform.Define(stage, "/Rig")
    op = rig.AddTranslateOp()
    op.Set((0.0, 0.0, 0.0), 1.0)
    op.Set((0.0, 0.0, 50.0), 25.0)  # 50 cm up over one second
    pts = np.float32([[0, 0, 0], [100, 0, 0], [0, 100, 0], [100, 100, 0]])
    board = UsdGeom.Mesh.Define(stage, "/Rig/Board")
    board.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    board.CreateFaceVertexCountsAttr([4])
    board.CreateFaceVertexIndicesAttr([0, 1, 3, 2])
    flap = UsdGeom.Mesh.Define(stage, "/Flap")
    for tc, dz in ((1.0, 0.0), (13.0, 10.0)):
        flap.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(pts + np.float32([0, 0, dz])), tc)
    flap.CreateFaceVertexCountsAttr([3, 3])
    flap.CreateFaceVertexIndicesAttr([0, 1, 3, 0, 3, 2])
    stage.Save()
    rigid = MeshCollider.from_file(path, "/Rig/Board", friction=0.3)
    np.testing.assert_allclose(rigid.times, [0.0, 1.0])
    np.testing.assert_allclose(rigid.points[1] - rigid.points[0], [[0.0, 0.0, 0.5]] * 4, atol=1e-12)
    assert rigid.triangles.tolist() == [[0, 1, 3], [0, 3, 2]] and rigid.friction == 0.3
    deforming = MeshCollider.from_file(path, "/Flap")
    np.testing.assert_allclose(deforming.times, [0.0, 0.5])
    np.testing.assert_allclose(deforming.points[1][:, 2], 0.1)
    with pytest.raises(FileNotFoundError, match="collider mesh file not found"):
        MeshCollider.from_file(tmp_path / "nope.usda")
    # a point that is not finite at one time sample: named with its sample and the file's value
    flap.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.where(pts == 100, np.float32("nan"), pts)), 13.0)
    stage.Save()
    with pytest.raises(ValueError, match=r"mesh /Flap at time code 13: points\[1\] is not finite: \[nan, 0.0, 0.0\]"):
        MeshCollider.from_file(path, "/Flap")

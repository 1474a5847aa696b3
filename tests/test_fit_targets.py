"""The silhouette targets of fit_material (warpnet.diff.silhouette, warpnet.diff.targets): the soft radius on closed
forms, its gradient against float64 central differences, the soft drape coefficient against the rasterised one of
warpnet.cloth.measure on a real drape, the bending recovered from a drape coefficient and from a silhouette of a
drape made with it, and the one-line errors of bad targets."""

import dataclasses
import json
import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import warpnet
from warpnet.cloth.measure import projected_area
from warpnet.diff import fit_material
from warpnet.diff.silhouette import Silhouette
from warpnet.diff.targets import DrapeCoefficient, SilhouetteTarget, as_target, read_target

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
GRAVITY = (0.0, 0.0, -9.81)


def _cusick(spacing_mm=25.0, duration=1.5, bending=4e-5):
    """The small explicit Cusick drape of benchmarks/fit_drape.py (157 nodes at 25 mm)."""
    import fit_drape

    mat = dict(areal_density=0.2, stretch_stiffness=200.0, shear_stiffness=20.0, bending_stiffness=bending)
    return fit_drape.scene(spacing_mm, duration, 10.0, mat)


def _model(sc):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "cusick.toml: the mesh is coarser", UserWarning)
        return sc.build("cpu")


def _folded(x0, folds=6, depth=0.3, rim=0.15, disk=0.09):
    """A synthetic drape of the flat disk ``x0``: the ring beyond the disk hangs down and in, by an amount that
    varies as cos(folds theta) (lobes and valleys)."""
    d = x0[:, :2]
    rho, th = np.hypot(*d.T), np.arctan2(d[:, 1], d[:, 0])
    s = np.clip((rho - disk) / (rim - disk), 0.0, 1.0)
    shrink = 1.0 - depth * s * (1.2 + np.cos(folds * th)) / 2.2
    out = x0.copy()
    out[:, :2] = d * shrink[:, None]
    out[:, 2] -= 0.05 * s**2
    return out


def test_soft_radius_closed_forms():
    """A ring of points at radius R has r_k = R in every bin whatever the temperature (area pi R^2 to round-off);
    two points in one bin: r -> the outer one as T -> 0, the softmax mean sum(rho e^(rho/T)) / sum(e^(rho/T)) for
    points on a bin's centre line."""
    th = np.linspace(0.0, 2.0 * np.pi, 400, endpoint=False)
    ring = 0.15 * np.column_stack([np.cos(th), np.sin(th)]) + [0.3, -0.2]
    for t in (1e-4, 1e-3, 1e-2):
        s = Silhouette((0.3, -0.2), 60, t, "cpu")
        r = s.radii(ring)
        np.testing.assert_allclose(r, 0.15, rtol=1e-12)
        assert abs(s.area(r) / (math.pi * 0.15**2) - 1.0) < 1e-12
    # bin 0 of 8 (theta_0 = 0): two points at angle 0 (weight cos^2(0) = 1), the other bins filled near the axis
    fill = 1e-3 * np.column_stack([np.cos(th[::50] + 0.1), np.sin(th[::50] + 0.1)])
    pts = np.vstack([[(0.10, 0.0), (0.12, 0.0)], fill])
    for t in (2e-3, 5e-3):
        r0 = Silhouette((0.0, 0.0), 8, t, "cpu").radii(pts)[0]
        e = np.exp(np.array([0.10, 0.12]) / t)
        assert abs(r0 - (0.10 * e[0] + 0.12 * e[1]) / e.sum()) < 1e-10
    assert abs(Silhouette((0.0, 0.0), 8, 1e-4, "cpu").radii(pts)[0] - 0.12) < 1e-12


def test_gradients_match_float64_central_differences():
    """dL/dX of the drape-coefficient and silhouette losses (the taped Warp kernels) against float64 central
    differences of the losses, along random directions, on a synthetic folded drape of the Cusick disk mesh."""
    model, _, _ = _model(_cusick())
    x0 = model.initial_positions.astype(np.float64)
    x = _folded(x0)
    rng = np.random.default_rng(3)
    dc = DrapeCoefficient(0.6)
    dc.bind(model)
    outline = _folded(x0, folds=5, depth=0.25)
    a, b, t = dc.samples  # the nodes and 3 points along every edge: a dense outline
    sil = SilhouetteTarget((outline[a] + t[:, None] * (outline[b] - outline[a]))[:, :2])
    sil.bind(model)
    assert 0.3 < dc.drape_coefficient(x) < 0.9
    for target in (dc, sil):
        loss, seed, _ = target.evaluate(x)
        assert loss > 0.0
        for _ in range(3):
            d = rng.normal(size=x.shape) * 1e-3
            eps = 1e-4  # moves of 0.1 um: the central difference's truncation and round-off near 1e-9
            fd = (target.evaluate(x + eps * d)[0] - target.evaluate(x - eps * d)[0]) / (2.0 * eps)
            assert abs(np.sum(seed * d) - fd) < 1e-7 * abs(fd), (target.kind, np.sum(seed * d), fd)


@pytest.fixture(scope="module")
def cusick_drape():
    """(model, last frame) of the small explicit Cusick drape with D = 4e-5 N m, by the default Simulator."""
    model, _, sim = _model(sc := _cusick())
    sim.run(sc.frames)
    return model, sim.state.positions.numpy().astype(np.float64)


def test_soft_drape_coefficient_near_the_rasterised_one(cusick_drape):
    """The flat specimen gives DC = 1 exactly; the drape (5 folds) gives a soft DC within 3 % of the rasterised
    shadow's (warpnet.cloth.measure.projected_area, A_specimen and A_disk the same measure of the flat mesh and of
    its held triangles), and the nodes alone (no edge points) would give a far larger one."""
    model, x = cusick_drape
    tris = warpnet.cloth.mesh.triangles(model.faces, model.node_count)
    x0 = model.initial_positions
    held = model.fixed[tris].all(axis=1)
    a_spec, a_disk = projected_area(x0, tris, 5e-4)[0], projected_area(x0, tris[held], 5e-4)[0]
    raster = (projected_area(x, tris, 5e-4)[0] - a_disk) / (a_spec - a_disk)
    t = DrapeCoefficient(0.5)
    t.bind(model)
    assert t.drape_coefficient(x0) == pytest.approx(1.0, abs=1e-12)
    soft = t.drape_coefficient(x)
    assert 0.4 < raster < 0.7 and abs(soft / raster - 1.0) < 0.03, (soft, raster)
    nodes_only = DrapeCoefficient(0.5, per_edge=1, bins=t.outline.bins // 4)
    nodes_only.bind(model)
    assert nodes_only.drape_coefficient(x) > 1.1 * raster  # each window's maximum spans a wider arc


def _cantilever(bending, n=5, size=0.2):
    """A sheet clamped along one side drooping under its weight, damped to rest (as in tests/test_diff.py)."""
    net = warpnet.cloth_grid(n, n, (size, size))
    mat = warpnet.ClothMaterial(0.2, 50.0, bending, membrane_smoothing=0.0)
    clamp = np.flatnonzero(net.positions[:, 0] < 1.5 * size / (n - 1))
    return net, mat, dict(pinned=clamp, gravity=GRAVITY, damping=30.0)


@pytest.fixture(scope="module")
def droop():
    net, true, kw = _cantilever(4e-3)
    sim = warpnet.Simulator(net.model(true, "cpu", **kw), dt=1.6e-3, substeps=20)
    sim.run(16)
    return net, true, kw, sim.model, sim.state.positions.numpy().astype(np.float64)


@pytest.mark.parametrize("kind", ["drape_coefficient", "silhouette"])
def test_fit_recovers_the_bending_from_a_drape_coefficient_or_a_silhouette(droop, kind):
    """The settled droop of a clamped sheet made by the default Simulator with D = 4e-3 N m: its soft drape
    coefficient (one number, one field) or its outline (the drape's node and edge points seen from above), 16 bins
    about the clamp; the fit starts 40 % low and recovers D within 2 % (in practice to 1e-5)."""
    net, true, kw, model, x = droop
    probe = DrapeCoefficient(0.5, bins=16)
    probe.bind(model)
    if kind == "drape_coefficient":
        target = {"drape_coefficient": probe.drape_coefficient(x), "bins": 16}
    else:
        a, b, t = probe.samples
        target = {"silhouette": (x[a] + t[:, None] * (x[b] - x[a]))[:, :2], "bins": 16}
    start = dataclasses.replace(true, bending_stiffness=2.4e-3)
    res = fit_material(
        net.model(start, "cpu", **kw), target, ["bending"], material=start, network=net, dt=1.6e-3,
        substeps=20, frames=16, progress=False, checkpoint=4,
    )  # fmt: skip
    assert abs(res.material.bending_stiffness / 4e-3 - 1.0) < 0.02, res
    assert res.success and res.target == kind and res.evaluations <= 20
    assert abs(res.best["drape_coefficient"] - probe.drape_coefficient(x)) < 1e-4


@pytest.mark.slow
def test_fit_recovers_the_bending_of_a_folded_cusick_drape_from_its_drape_coefficient(cusick_drape):
    """The small explicit Cusick drape (157 nodes, 5 folds, 5895 substeps), D = 4e-5 N m: from its soft drape
    coefficient alone the fit started at 1.4 D recovers D within 2 % (docs/differentiable.md: to 1e-5, 8
    rollouts)."""
    model, x = cusick_drape
    probe = DrapeCoefficient(0.5)
    probe.bind(model)
    sc = _cusick()
    start = dataclasses.replace(sc.material, bending_stiffness=5.6e-5)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "cusick.toml: the mesh is coarser", UserWarning)
        res = fit_material(
            sc, {"drape_coefficient": probe.drape_coefficient(x)}, ["bending"], material=start, progress=False
        )
    assert abs(res.material.bending_stiffness / 4e-5 - 1.0) < 0.02, res
    assert res.success


def test_targets_are_read_and_checked(tmp_path, droop):
    net, _, _, model, x = droop
    (tmp_path / "dc.json").write_text(json.dumps({"drape_coefficient": 0.647, "bins": 16}))
    t = read_target(tmp_path / "dc.json", net)
    assert t.kind == "drape_coefficient" and t.value == 0.647 and t.bins == 16
    (tmp_path / "outline.csv").write_text("x,y\n0.1,0.0\n0.0,0.1\n-0.1,0.0\n0.0,-0.1 # last\n")
    t = read_target(tmp_path / "outline.csv")
    assert t.kind == "silhouette" and t.points.shape == (4, 2) and t.points[3, 1] == -0.1
    np.save(tmp_path / "outline.npy", x[:, :2])
    assert read_target(tmp_path / "outline.npy").kind == "silhouette"
    np.save(tmp_path / "drape.npy", x)
    assert read_target(tmp_path / "drape.npy", net).kind == "positions"
    bad = {
        "two.json": ({"drape_coefficient": 0.5, "silhouette": [[0, 0]]}, r"two.json: expected exactly one of the"),
        "key.json": ({"drape_coefficient": 0.5, "bin": 3}, r"key.json: 'bin' is not a key of a drape_coefficient"),
        "range.json": ({"drape_coefficient": 1.5}, r"range.json: drape_coefficient = 1.5: expected a number in"),
        "text.json": ({"drape_coefficient": "a"}, r"text.json: drape_coefficient = 'a': expected a real number"),
        "bins.json": ({"drape_coefficient": 0.5, "bins": 2}, r"bins.json: bins = 2"),
        "list.json": ([0.5], r"list.json: expected a JSON object"),
    }
    for name, (data, pattern) in bad.items():
        (tmp_path / name).write_text(json.dumps(data))
        with pytest.raises(ValueError, match=pattern):
            read_target(tmp_path / name, net)
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ValueError, match=r"broken.json: not valid JSON"):
        read_target(tmp_path / "broken.json")
    (tmp_path / "three.csv").write_text("0.1,0.0\n0.0,0.1,0.2\n")
    with pytest.raises(ValueError, match=r"three.csv: line 2: '0.0,0.1,0.2': expected two columns x, y"):
        read_target(tmp_path / "three.csv")
    (tmp_path / "word.csv").write_text("0.1,0.0\n0.0,zero\n")
    with pytest.raises(ValueError, match=r"word.csv: line 2: '0.0,zero' is not two numbers"):
        read_target(tmp_path / "word.csv")
    with pytest.raises(ValueError, match=r"nodes: only for a positions target, not a drape_coefficient one"):
        as_target({"drape_coefficient": 0.5}, nodes=[1, 2])


def test_fit_refuses_bad_silhouette_targets(droop, monkeypatch):
    """Refused before any rollout: two fields for one number, a bin without points, bending_scale with a bending
    field."""
    from warpnet.diff import rollout

    monkeypatch.setattr(rollout.DifferentiableSimulator, "run", lambda *a: pytest.fail("a rollout ran"))
    net, mat, kw, _, x = droop
    model = net.model(mat, "cpu", **kw)
    common = dict(material=mat, network=net, dt=1.6e-3, frames=2, progress=False)
    with pytest.raises(ValueError, match=r"a drape coefficient is one number and determines one field, not 2"):
        fit_material(model, {"drape_coefficient": 0.9, "bins": 16}, ["bending", "stretch"], **common)
    with pytest.raises(ValueError, match=r"target: the flat mesh: the angular bin \d+ of 51 .* holds no point"):
        fit_material(model, {"drape_coefficient": 0.9}, ["bending"], **common)
    with pytest.raises(ValueError, match=r"target: silhouette: the angular bin"):
        fit_material(model, {"silhouette": [(0.3, 0.1), (0.3, 0.12), (0.29, 0.1)], "bins": 16}, ["bending"], **common)
    with pytest.raises(ValueError, match=r"bending_scale multiplies every bending field; fit it without bending_warp"):
        fit_material(model, {"drape_coefficient": 0.9}, ["bending_scale", "bending_warp"], **common)

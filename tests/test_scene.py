"""Scene files: the built-in scenes parse, build and run (checked against closed forms), bad files name file and key."""

import importlib.util
import math

import numpy as np
import pytest

import warpnet
from warpnet.core.stability import critical_time_step
from warpnet.scenes import SceneBuild, SceneError, builtin_scene, list_scenes, load_scene, run_scene

SMALL = {"network.nx": 12, "network.ny": 12}
G = 9.81
needs_usd = pytest.mark.skipif(importlib.util.find_spec("pxr") is None, reason="usd-core is not installed")


def free_fall(z0: float, t: float, alpha: float) -> float:
    """Height [m] at t of a body dropped at rest from z0 under gravity with linear damping alpha [1/s]."""
    return z0 - G / alpha * (t - (1 - math.exp(-alpha * t)) / alpha)


def tiny_run(sc, folder, frames: int):
    """run_scene on the CPU for ``frames`` frames: its summary and the node positions after every frame."""
    positions = []
    summary = run_scene(
        sc,
        folder,
        device="cpu",
        progress=False,
        frames=frames,
        frames_callback=lambda s: positions.append(s.state.positions.numpy().copy()),
    )
    return summary, positions


def test_builtin_scenes_are_listed():
    assert list_scenes() == ["curtain", "cusick", "drape", "hanging-cloth", "tablecloth"]
    with pytest.raises(SceneError, match="no such built-in scene"):
        builtin_scene("nope")


@pytest.mark.parametrize("name", ["drape", "curtain", "hanging-cloth"])
def test_builtin_scene_builds_at_full_resolution(name):
    sc = load_scene(name)
    model, solver, sim = sc.build("cpu")
    n = {"drape": 192, "curtain": 64, "hanging-cloth": 64}[name]  # the resolutions docs/cloth_validation.md measures
    assert model.node_count == n * n
    assert sim.dt * sim.substeps == pytest.approx(1 / sc.run["fps"], rel=1e-12)
    # dt about half the explicit stability limit (the scene files show the arithmetic)
    assert 0.4 < sim.dt / critical_time_step(model) < 0.6
    assert model.total_mass == pytest.approx(sc.material.areal_density * np.prod(sc.network["size"]), rel=1e-6)
    pinned = {"drape": 0, "curtain": 64, "hanging-cloth": 2}[name]
    assert model.pinned.sum() == pinned
    assert len(solver.post_step) == {"drape": 2, "curtain": 1, "hanging-cloth": 0}[name]  # colliders, contact
    assert len(solver.force_terms) == {"drape": 1, "curtain": 1, "hanging-cloth": 0}[name]  # self-contact, wind


@needs_usd
@pytest.mark.slow
def test_drape_tiny_run_falls_freely_and_writes_usd(tmp_path):
    from warpnet.io.usd import read_points

    sc = load_scene("drape", SMALL)
    summary, states = tiny_run(sc, tmp_path, 5)
    assert summary["frames"] == 5 and summary["nodes"] == 144
    # Before it reaches the sphere (t < 0.24 s) every node falls freely, with the scene's damping of 0.1/s.
    z = states[-1][:, 2]
    assert np.ptp(z) < 1e-6
    assert z[0] == pytest.approx(free_fall(0.9, 5 / 30, 0.1), abs=1e-4)  # symplectic Euler: ~g dt t/2 = 7e-5 m
    pts = read_points(summary["usd"])
    assert pts.shape == (6, 144, 3)  # frame 0 and 5 frames
    np.testing.assert_allclose(pts[-1], states[-1], atol=1e-6)
    np.testing.assert_allclose(pts[0], sc.cloth().positions, atol=1e-6)


@pytest.mark.slow
def test_drape_cloth_comes_to_rest_on_the_sphere():
    sc = load_scene("drape", {**SMALL, "self_contact.enabled": False})
    model, solver, sim = sc.build("cpu")
    sim.run(30)  # 1 s: it reaches the sphere at ~0.24 s (at 0.5 s the smoothed membrane still bounces by ~1 mm)
    x = sim.state.positions.numpy()
    dist = np.linalg.norm(x - [0.0, 0.0, 0.3], axis=1)
    on_top = np.linalg.norm(x[:, :2], axis=1) < 0.15
    assert on_top.sum() >= 4
    # radius + contact thickness: the nodes over the pole rest on the sphere; a sheet that resists shear and
    # stretch cannot wrap a sphere, so the outer ones of the cap may stand off it (by 14 mm at this 9 cm spacing)
    touching = np.abs(dist[on_top] - 0.305) < 1e-3
    assert touching.sum() >= 4
    assert dist[on_top].max() < 0.305 + 0.03
    assert dist.min() >= 0.305 - 1e-6


@needs_usd
def test_curtain_tiny_run_follows_the_wind_drag_law(tmp_path):
    sc = load_scene("curtain", SMALL)
    summary, states = tiny_run(sc, tmp_path, 6)
    ys = [x[5, 1] for x in states]
    assert (tmp_path / "curtain.usd").is_file() and summary["pinned"] == 12
    # Far from the pinned top (its influence travels at ~sqrt(g z)), the bottom of the curtain moves as a free
    # sheet pushed by the pressure drag: y'' = (rho C_d / (2 rho_A)) |w - y'| (w - y') - alpha y'.
    k, alpha, dt = 0.5 * 1.225 * 1.2 / 0.15, 0.05, 1e-5
    v = y = 0.0
    expected = []
    per_frame = round(1 / 30 / dt)
    for n in range(6 * per_frame):
        w = 1.5 + 1.0 * math.sin(2 * math.pi * 0.4 * n * dt)
        v += dt * (k * abs(w - v) * (w - v) - alpha * v)
        y += dt * v
        if (n + 1) % per_frame == 0:
            expected.append(y)
    np.testing.assert_allclose(ys, expected, rtol=5e-3)  # measured: within 0.3 %


@needs_usd
def test_hanging_cloth_tiny_run(tmp_path):
    sc = load_scene("hanging-cloth", SMALL)
    summary, sim_x = tiny_run(sc, tmp_path, 5)
    x, x0 = sim_x[-1], sc.cloth().positions
    pins = [sc.cloth().corner("top-left"), sc.cloth().corner("top-right")]
    np.testing.assert_allclose(x[pins], x0[pins])
    # The far edge has not felt the pins yet (an unstressed flat sheet carries no transverse load): free fall.
    np.testing.assert_allclose(x[:12, 2], free_fall(1.2, 5 / 30, sc.integrator["damping"]), atol=1e-4)
    assert summary["usd"].endswith("hanging-cloth.usd")


def test_overrides_and_resolution_scaling():
    sc = load_scene("curtain", {"network": {"nx": 20}, "run.duration": 0.5, "colliders.0.friction": 0.1})
    assert sc.network["nx"] == 20 and sc.network["ny"] == 64 and sc.frames == 15
    assert sc.colliders[0]["friction"] == 0.1
    # run_scene(resolution=n) multiplies the substeps by (n - 1)/63 for finer grids (the limit scales with h)
    over = {"network.nx": 96, "network.ny": 96, "integrator.substeps": math.ceil(500 * 95 / 63)}
    model, _, sim = sc.with_overrides(over).build("cpu")
    assert sim.dt < critical_time_step(model)


def test_mesh_scene_with_box_pins(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0]], dtype=float)
    f = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "sheet.obj")
    (tmp_path / "sheet.toml").write_text(
        '[network]\nmesh = "sheet.obj"\nscale = 0.5\ntranslate = [0, 0, 1]\n'
        '[material]\nareal_density = 0.2\nstretch_stiffness = 100.0\nbending = "all"\n'
        "[pins]\nbox = { min = [-1, 0.4, 0], max = [1, 1, 2] }\n"
    )
    sc = load_scene(tmp_path / "sheet.toml")
    model, _, sim = sc.build("cpu")
    assert model.node_count == 5 and model.total_mass == pytest.approx(0.2 * 0.25)
    np.testing.assert_allclose(model.initial_positions[:, 2], 1.0)
    pinned = np.flatnonzero(model.pinned)  # node numbers follow the locality order, not the file's (warpnet.ordering)
    assert len(pinned) == 2
    np.testing.assert_allclose(model.initial_positions[pinned, 1], 0.5)  # the y = 0.5 m edge after scaling


# -- bad scene files -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "override,match",
    [
        ({"material.areal_density": -1.0}, r"^drape\.toml: \[material\]\.areal_density = -1\.0: must be > 0$"),
        (
            {"material.areal_densty": 0.2},
            r"^drape\.toml: \[material\]: unknown key 'areal_densty' \(allowed: "
            r"areal_density, stretch_stiffness, bending_stiffness, young_modulus",
        ),
        ({"materials": {}}, r"^drape\.toml: unknown table \[materials\] \(allowed: scene, network, material"),
        ({"network.nx": 1}, r"drape\.toml: \[network\]\.nx = 1: expected an integer >= 2"),
        ({"network.size": [1.0]}, r"\[network\]\.size = \[1\.0\]: expected a list of 2 finite numbers"),
        ({"network.orientation": "xx"}, r"\[network\]\.orientation = 'xx'"),
        ({"network.mesh": "a.obj"}, r"\[network\]\.mesh = 'a\.obj': does not apply to builder = 'grid'"),
        (
            {"network": {"builder": "mesh", "mesh": "a.obj"}},
            r"\[network\]\.nx = 192: does not apply to builder = 'mesh'",
        ),
        ({"material.bending": "some"}, r"\[material\]\.bending = 'some': expected one of 'plate', 'straight', 'all'"),
        ({"material.young_modulus": 1e8}, r"\[material\]\.stretch_stiffness = 2000\.0: give either young_modulus"),
        ({"colliders.0.radius": 0}, r"^drape\.toml: \[\[colliders\]\]\[0\]\.radius = 0: must be > 0$"),
        ({"colliders.0.type": "cone"}, r"\[\[colliders\]\]\[0\]\.type = 'cone': expected one of 'plane'"),
        (
            {"colliders.1.size": 3},
            r"\[\[colliders\]\]\[1\]: unknown key 'size' \(allowed: type, friction, path, "
            r"normal, offset\)",
        ),
        (
            {"colliders.0.path": {"type": "linear", "velocity": [1, 0]}},
            r"\[\[colliders\]\]\[0\]\.path\[0\]\.velocity = \[1, 0\]: expected a list of 3",
        ),
        ({"pins.edge": "middle"}, r"\[pins\]\.edge = 'middle': expected one or a list of 'bottom', 'top'"),
        ({"self_contact.thickness": -0.1}, r"\[self_contact\]\.thickness = -0\.1: expected a contact distance"),
        ({"integrator.dt": 1e-5}, r"\[integrator\]\.dt = 1e-05: dt x substeps must equal the frame time"),
        ({"integrator.substeps": 0}, r"\[integrator\]\.substeps = 0: expected an integer >= 1"),
        ({"run.fps": "fast"}, r"\[run\]\.fps = 'fast': expected a finite number"),
        ({"output.usd": "drape.obj"}, r"\[output\]\.usd = 'drape\.obj': expected a file name ending in \.usd"),
        ({"wind": {"velocity": [1, 0, 0], "gust": {"amplitude": [1, 2]}}}, r"\[wind\]\.gust\.amplitude = \[1, 2\]"),
    ],
)
def test_bad_values_name_file_and_key(override, match):
    with pytest.raises(SceneError, match=match):
        load_scene("drape", override)


def test_unstable_time_step_is_refused_at_build():
    sc = load_scene("hanging-cloth", {"integrator.substeps": 50})
    with pytest.raises(
        SceneError,
        match=r"hanging-cloth\.toml: \[integrator\]: dt = 0\.0006667 s .* exceeds the "
        r"explicit stability limit .*; use substeps >= 201",
    ):
        sc.build("cpu")


@pytest.mark.slow
def test_time_step_between_the_bound_and_the_exact_limit_is_accepted():
    """A 12 x 12 hanging cloth: the bound asks for 35 substeps per frame, the exact limit (1.30 x the bound) for
    27; 30 runs at dt below the exact limit and is accepted, 26 is refused with the exact count."""
    model, _, sim = load_scene("hanging-cloth", {**SMALL, "integrator.substeps": 30}).build("cpu")
    frame = 1 / load_scene("hanging-cloth").run["fps"]
    bound, exact = critical_time_step(model), critical_time_step(model, exact=True)
    assert math.ceil(frame / bound) == 35 and math.ceil(frame / exact) == 27
    assert bound < sim.dt < exact
    with pytest.raises(SceneError, match=r"explicit stability limit ~0\.001238 s .*; use substeps >= 27"):
        load_scene("hanging-cloth", {**SMALL, "integrator.substeps": 26}).build("cpu")


def test_bad_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[network]\nnx = \n")
    with pytest.raises(SceneError, match=rf"^{bad}: invalid TOML"):
        load_scene(bad)
    bad.write_text("[network]\nnx = 4\n[material]\nstretch_stiffness = 1.0\n")
    with pytest.raises(SceneError, match=rf"^{bad}: \[material\]\.areal_density: required key is missing"):
        load_scene(bad)
    bad.write_text("[network]\nnx = 4\n")
    with pytest.raises(SceneError, match=r"\[network\] and \[material\] are required"):
        load_scene(bad)
    with pytest.raises(SceneError, match="scene file not found"):
        load_scene(tmp_path / "missing.toml")
    assert isinstance(SceneError("x"), ValueError)


def test_scene_build_uses_the_model_api():
    sc = load_scene("hanging-cloth", SMALL)
    built = sc.build("cpu")
    assert isinstance(built, SceneBuild) and built.cloth.node_count == built.model.node_count
    model, solver, sim = built
    assert isinstance(model, warpnet.Model) and isinstance(sim, warpnet.Simulator) and sim.solver is solver
    assert model.damping == 0.8 and tuple(model.gravity) == pytest.approx((0.0, 0.0, -G))


def test_builtin_drape_ships_fine_enough_for_its_fabric():
    """The drape ships where its coefficient has converged (docs/cloth_validation.md, section 7: 192^2, h = 0.24 c),
    below the c / 4 longest-edge rule; its 64^2 preview is above it and says so."""
    import warnings

    for over, warns in (({}, False), ({"network.nx": 64, "network.ny": 64}, True)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            load_scene("drape", over).cloth()
        said = [str(w.message) for w in caught if "coarser than the fabric needs" in str(w.message)]
        assert bool(said) == warns, (over, said)

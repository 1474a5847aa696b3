"""``warpnet fit``: a scene's bending stiffness recovered from a target drape made with it, the fitted scene file
and the report it writes, the targets it reads (.npy, USD of a grid and of a welded mesh), and its one-line errors
(exit status 2, before any rollout)."""

import dataclasses
import json
import re

import numpy as np
import pytest
from hostile_core import cli

import warpnet
from warpnet.diff import rollout
from warpnet.diff.cli_fit import load_target

TRUE_D = 4e-3
"""The bending stiffness [N m] the target is made with; the fit starts at half of it."""

SCENE = """# A 0.2 m sheet clamped along one side (two columns of nodes held), drooping under its weight, damped.

[scene]
name = "droop"

[network]
{network}

[material]
areal_density = 0.2          # [kg/m^2]
stretch_stiffness = 50.0     # [N/m]
bending_stiffness = {bending}
membrane_smoothing = 0.0

# the clamp
[pins]
box = {{min = [-1.0, -1.0, -1.0], max = [0.05, 1.0, 1.0]}}

[integrator]
substeps = 20                # dt = 1.6 ms
damping = 30.0
{extra}
[run]
duration = 0.384             # 12 frames
fps = 31.25
"""
GRID = 'builder = "grid"\nnx = 6\nny = 6\nsize = [0.2, 0.2]            # [m]'


def _scene(tmp, name, bending, network=GRID, extra=""):
    p = tmp / name
    p.write_text(SCENE.format(network=network, bending=bending, extra=extra))
    return p


def _last_frame(path):
    """The last frame of the scene file ``path`` run by the default Simulator (float32 positions, float64 out)."""
    sc = warpnet.scenes.load_scene(path)
    _, _, sim = sc.build("cpu")
    sim.run(sc.frames)
    return sim.state.positions.numpy().astype(np.float64), np.abs(sim.state.velocities.numpy()).max()


@pytest.fixture(scope="module")
def target(tmp_path_factory):
    """(folder, the target's positions): the droop made with TRUE_D, saved as target.npy; the start, half.toml."""
    tmp = tmp_path_factory.mktemp("fit")
    x, speed = _last_frame(_scene(tmp, "true.toml", TRUE_D))
    assert speed < 1e-2 and 0.02 < -x[:, 2].min() < 0.1  # near rest, a droop that the bending decides
    np.save(tmp / "target.npy", x)
    _scene(tmp, "half.toml", TRUE_D / 2)
    return tmp, x


@pytest.fixture
def no_rollout(monkeypatch):
    """Any rollout fails the test: bad input must be refused before the first one."""

    def run(self, frames):
        raise AssertionError("a rollout ran before the input was refused")

    monkeypatch.setattr(rollout.DifferentiableSimulator, "run", run)


def test_fit_recovers_the_bending_and_writes_the_fitted_scene(target, capsys):
    tmp, x = target
    argv = ["fit", "half.toml", "--target", "target.npy", "--params", "bending", "--out", "o", "--no-progress"]
    rc, err = cli([*argv, "--device", "cpu"], tmp)
    assert rc == 0, err
    fitted = warpnet.scenes.load_scene(tmp / "o" / "half.fitted.toml")
    assert abs(fitted.material.bending_stiffness / TRUE_D - 1.0) < 0.02
    start = warpnet.scenes.load_scene(tmp / "half.toml")
    assert {k: v for k, v in fitted.data.items() if k != "material"} == {
        k: v for k, v in start.data.items() if k != "material"
    }
    assert fitted.material == dataclasses.replace(start.material, bending_stiffness=fitted.material.bending_stiffness)
    text = (tmp / "o" / "half.fitted.toml").read_text()
    assert "# the clamp\n[pins]" in text and text.startswith("# A 0.2 m sheet")  # the rest as written
    assert "start 0.002" in text
    # the fitted scene, run by the default Simulator, makes the target drape again
    again, _ = _last_frame(tmp / "o" / "half.fitted.toml")
    assert np.abs(again - x).max() < 1e-3 * np.ptp(x[:, 2])
    report = json.loads((tmp / "o" / "half.fit.json").read_text())
    assert report["params"] == ["bending_stiffness"] and report["start"]["bending_stiffness"] == TRUE_D / 2
    assert report["fitted"]["bending_stiffness"] == fitted.material.bending_stiffness
    assert report["success"] and report["evaluations"] == len(report["history"]) <= 20
    assert report["loss_m2"] < 1e-6 * report["initial_loss_m2"]
    # a second run into the same folder keeps the outputs unless --overwrite
    rc, err = cli([*argv, "--device", "cpu"], tmp)
    assert rc == 2 and "half.fitted.toml exists: pass --overwrite" in err


def test_a_fit_stopped_short_writes_its_best_and_says_so(target):
    """--max-evaluations is a hard cap on rollouts (L-BFGS-B's own count misses its line searches' extra calls)."""
    tmp, _ = target
    argv = ["fit", "half.toml", "--target", "target.npy", "--params", "bending", "--max-evaluations", "2"]
    rc, err = cli([*argv, "--out", "short", "--no-progress", "--device", "cpu"], tmp)
    assert rc == 0, err
    report = json.loads((tmp / "short" / "half.fit.json").read_text())
    assert report["evaluations"] == 2 and not report["success"]
    assert report["message"] == "STOPPED: max_evaluations = 2 rollouts reached"
    best = min(report["history"], key=lambda h: h["loss_m2"])
    assert report["fitted"] == best["values"] and report["loss_m2"] == best["loss_m2"]
    fitted = warpnet.scenes.load_scene(tmp / "short" / "half.fitted.toml")
    assert fitted.material.bending_stiffness == report["fitted"]["bending_stiffness"]


def test_usd_targets_are_the_node_positions(tmp_path):
    """The last time code of a run's USD output, for a grid and for a mesh with duplicate seam vertices (42 file
    points welded into 36 nodes, renumbered), is the default Simulator's last frame, node for node."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(tmp_path / "cloth.usda"))
    UsdGeom.SetStageUpAxis(stage, "Z")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Asset").GetPrim())
    pts, quads = [], []
    for c0, c1 in ((0, 3), (3, 5)):  # two patches of a 6 x 6 grid sharing the column 3, unwelded in the file
        base, cols = len(pts), c1 - c0 + 1
        pts += [(j * 0.04, i * 0.04, 0.0) for i in range(6) for j in range(c0, c1 + 1)]
        first = [base + i * cols + j for i in range(5) for j in range(cols - 1)]  # each quad's first corner
        quads += [[a, a + 1, a + cols + 1, a + cols] for a in first]
    mesh = UsdGeom.Mesh.Define(stage, "/Asset/Cloth")
    mesh.CreatePointsAttr(pts)
    mesh.CreateFaceVertexCountsAttr([4] * len(quads))
    mesh.CreateFaceVertexIndicesAttr(np.ravel(quads).tolist())
    stage.Save()
    for name, network in (("grid.toml", GRID), ("mesh.toml", 'mesh = "cloth.usda"')):
        path = _scene(tmp_path, name, TRUE_D, network)
        sc = warpnet.scenes.load_scene(path)
        summary = warpnet.scenes.run_scene(sc, tmp_path / name[:4], device="cpu", progress=False)
        x, _ = _last_frame(path)
        cloth = sc.cloth()
        assert cloth.node_count == 36
        got = load_target(summary["usd"], cloth)
        assert got.kind == "positions"
        np.testing.assert_array_equal(got.target, x)
    assert len(pts) == 42


B = ["--params", "bending"]
BAD = [
    (["--params", "poisson"], r"argument --params: 'poisson' is not a fittable field"),
    ([*B, "bending_stiffness"], r"--params: 'bending_stiffness' given twice"),
    ([*B, "--bounds", "bending=2e-3,1e-3"], r"argument --bounds: 'bending=2e-3,1e-3': LOW = 0.002 must be < HIGH"),
    ([*B, "--bounds", "bending=nan,1"], r"argument --bounds: 'nan': expected a finite number > 0"),
    ([*B, "--bounds", "bending=1e-3"], r"argument --bounds: 'bending=1e-3': expected FIELD=LOW,HIGH"),
    ([*B, "--bounds", "shear=1,2"], r"--bounds shear=1.0,2.0: shear is not one of the fitted --params"),
    ([*B, "--bounds", "bending=1e-3,1e-2", "bending=1e-3,2e-2"], r"bounds for bending_stiffness given twice"),
    ([*B, "--max-evaluations", "0"], r"argument --max-evaluations: '0': expected an integer >= 1"),
    ([*B, "--bounds", "bending=1e-3,40"], r"exceeds the explicit stability limit .*bending_stiffness = 40"),
    ([*B, "--device", "banana"], r"--device = 'banana': not available here"),
]  # fmt: skip


@pytest.mark.parametrize("extra, pattern", BAD, ids=[" ".join(b[0]) for b in BAD])
def test_bad_options_are_one_line_errors(target, no_rollout, extra, pattern):
    tmp, _ = target
    rc, err = cli(["fit", "half.toml", "--target", "target.npy", "--out", "bad", *extra], tmp)
    _one_line(rc, err, pattern)
    assert not [p for p in (tmp / "bad").glob("*") if p.suffix in (".toml", ".json")]  # nothing written


def _one_line(rc, err, pattern):
    assert rc == 2, err
    # the 6 x 6 test sheet is coarser than its fabric's bending length: that one-line warning is not the error
    lines = [line for line in err.strip().splitlines() if not line.startswith("warpnet: warning: ")]
    assert len(lines) == 1 and lines[0].startswith("warpnet: error: "), err
    assert re.search(pattern, lines[0]), lines[0]


def test_bad_targets_are_one_line_errors(target, no_rollout):
    tmp, x = target
    np.save(tmp / "short.npy", x[:35])
    bad = x.copy()
    bad[4, 1] = np.nan
    np.save(tmp / "nan.npy", bad)
    np.save(tmp / "text.npy", np.array(["a"] * 3))
    (tmp / "target.txt").write_text("0 0 0\n")
    cases = [
        ("short.npy", r"--target short.npy: expected shape \(36, 3\), got \(35, 3\) \(node positions \[m\] of the "),
        ("nan.npy", r"--target nan.npy\[4\] is not finite: \[.*nan"),
        ("text.npy", r"--target text.npy: expected a real numeric array, got dtype <U1"),
        ("target.txt", r"--target target.txt: expected a .json target, a .npy array \(n, 3\) or \(m, 2\), a .csv"),
        ("missing.npy", r"--target missing.npy: no such file"),
    ]
    for name, pattern in cases:
        rc, err = cli(["fit", "half.toml", "--target", name, "--params", "bending", "--out", "bad"], tmp)
        _one_line(rc, err, pattern)
    rc, err = cli(["fit", "half.toml", "--target", "target.npy", "--target-prim", "/M", "--params", "bending"], tmp)
    _one_line(rc, err, r"--target-prim /M: only for a USD target")


@pytest.mark.parametrize(
    "extra, pattern",
    [
        ("[self_contact]\nthickness = 0.01\n", r"bad.toml: \[self_contact\]: self-contact is not differentiable"),
        ('kind = "implicit"\n', r"bad.toml: \[integrator\] kind = 'implicit' is not differentiable yet"),
    ],
    ids=["self-contact", "implicit"],
)
def test_scenes_the_diff_path_refuses(target, no_rollout, extra, pattern):
    tmp, _ = target
    if extra.startswith("kind"):
        text = SCENE.format(network=GRID, bending=2e-3, extra="").replace("[integrator]\n", "[integrator]\n" + extra)
        text = text.replace("substeps = 20                # dt = 1.6 ms\n", "")
        (tmp / "bad.toml").write_text(text)
    else:
        _scene(tmp, "bad.toml", 2e-3, extra="\n" + extra)
    rc, err = cli(["fit", "bad.toml", "--target", "target.npy", "--params", "bending", "--out", "bad"], tmp)
    _one_line(rc, err, pattern)


def test_fit_to_a_drape_coefficient_file(target):
    """A .json drape-coefficient target (the soft DC of the target droop, 16 bins about the clamp) and the one
    field it can determine, bending_scale: the fitted scene's bending is the target's, the report says the DC."""
    from warpnet.diff.targets import DrapeCoefficient

    tmp, x = target
    sc = warpnet.scenes.load_scene(tmp / "half.toml")
    model, _, _ = sc.build("cpu")
    probe = DrapeCoefficient(0.5, bins=16)
    probe.bind(model)
    dc = probe.drape_coefficient(x)
    (tmp / "dc.json").write_text(json.dumps({"drape_coefficient": dc, "bins": 16}))
    argv = ["fit", "half.toml", "--target", "dc.json", "--params", "bending_scale", "--out", "dc", "--no-progress"]
    rc, err = cli([*argv, "--device", "cpu"], tmp)
    assert rc == 0, err
    fitted = warpnet.scenes.load_scene(tmp / "dc" / "half.fitted.toml")
    assert abs(fitted.material.bending_stiffness / TRUE_D - 1.0) < 0.02
    assert "fitted: bending_scale = " in (tmp / "dc" / "half.fitted.toml").read_text()
    report = json.loads((tmp / "dc" / "half.fit.json").read_text())
    assert report["target_kind"] == "drape_coefficient" and report["params"] == ["bending_scale"]
    assert report["target_value"] == dc
    assert abs(report["fitted"]["bending_scale"] - 2.0) < 0.04 and report["success"]
    assert abs(report["measured"]["drape_coefficient"] - dc) < 1e-4 and "loss" in report and "loss_m2" not in report
    (tmp / "bad.json").write_text(json.dumps({"drape_coefficient": 2}))
    for extra, pattern in (
        (["--target", "bad.json", *B], r"--target bad.json: drape_coefficient = 2: expected a number in \[0, 1\]"),
        (["--target", "dc.json", *B, "stretch"], r"--params: a drape coefficient \(dc.json\) is one number"),
    ):
        rc, err = cli(["fit", "half.toml", *extra, "--out", "bad"], tmp)
        _one_line(rc, err, pattern)

"""Batched cloth sweeps (warpnet.sweep_batch): the variants that differ only in their material run as one batched
model, and every variant's outputs are those of running it alone (bit for bit on the CPU: each world gets its own
adds in its own order, docs/batching.md); what a batch cannot hold runs alone, and the summary says which way each
variant ran and why."""

import csv
import json
import warnings

import numpy as np
import pytest

from warpnet.cli import main
from warpnet.io.usd_read import read_points
from warpnet.scenes import load_scene, run_scene
from warpnet.sweep import run_sweep
from warpnet.sweep_batch import plan, run_group

SCENE = """
[scene]
name = "small"

[network]
builder = "grid"
nx = 8
ny = 8
size = [1.0, 1.0]
origin = [-0.5, -0.5, 0.585]   # low: the sphere is in the cloth's middle from the first substep
orientation = "xy"

[material]
areal_density = 0.2
stretch_stiffness = 2000.0
bending_stiffness = 2e-5
shear_stiffness = 20.0
{smoothing}

[[colliders]]
type = "sphere"
center = [0.0, 0.0, 0.3]
radius = 0.3
friction = 0.4

[[colliders]]
type = "plane"
normal = [0.0, 0.0, 1.0]
offset = 0.0
friction = 0.5

[collision]
thickness = 0.005

[self_contact]
thickness = 0.15               # 1.05 edge lengths: active from the start
exclude_factor = 0.5

[wind]
velocity = [2.0, 0.0, -1.0]

[integrator]
substeps = 100
damping = 0.1

[run]
duration = 0.1                 # 3 frames
fps = 30.0

[output]
format = ["usd", "npz"]
"""


def _scene_file(tmp_path, smoothing="membrane_smoothing = 0.5"):
    """The drape at 8 x 8, 3 frames of 100 substeps, wind and self-contact; a fixed smoothing weight lets the
    stretch stiffness differ between the worlds of a batch (the "auto" weight follows shear / stretch)."""
    path = tmp_path / "small.toml"
    path.write_text(SCENE.format(smoothing=smoothing))
    return path


def _rows(out):
    with open(out / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


def _alone(scene, params, out):
    """The variant run by itself, in this process."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the coarse grid's bending-length warning
        over = {k: v for k, v in params.items() if k not in ("frames", "resolution")}
        opts = {k: v for k, v in params.items() if k in ("frames", "resolution")}
        run_scene(load_scene(scene, over), out, device="cpu", progress=False, **opts)
    return np.load(out / "small.npz")["positions"], read_points(out / "small.usd")


def test_batched_sweep_gives_each_variant_its_own_run(tmp_path):
    scene = _scene_file(tmp_path)
    out = tmp_path / "sweep"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = run_sweep(str(scene), ["material.stretch_stiffness=1000,2000,4000"], out, workers=1, progress=False)
    assert r.counts() == {"ok": 3}
    assert [(v.path, v.note) for v in r.variants] == [("batch 0", "3 worlds")] * 3
    finals = []
    for v in r.variants:
        npz, usd = np.load(out / v.name / "small.npz")["positions"], read_points(out / v.name / "small.usd")
        own_npz, own_usd = _alone(scene, v.params, tmp_path / f"alone-{v.index}")
        assert npz.shape == (4, 64, 3)  # frame 0 and the 3 simulated frames
        assert np.array_equal(npz, own_npz), f"{v.name}: the batched positions differ from its own run"
        assert np.array_equal(usd, own_usd), f"{v.name}: the batched USD points differ from its own run"
        assert v.figures["max_speed"] > 0.1 and v.figures["nodes"] == 64
        finals.append(npz[-1])
        rec = json.loads((out / v.name / "result.json").read_text())
        assert (rec["path"], rec["note"], rec["status"]) == ("batch 0", "3 worlds", "ok")
        assert not [p.name for p in (out / v.name).iterdir() if ".tmp-" in p.name]
    assert np.abs(finals[0] - finals[2]).max() > 1e-4  # the materials made the worlds differ
    rows = _rows(out)
    assert list(rows[0])[:5] == ["variant", "status", "path", "note", "wall_s"]
    assert [(x["status"], x["path"], x["note"]) for x in rows] == [("ok", "batch 0", "3 worlds")] * 3
    assert "3 variants ran in 1 batches, 0 alone" in r.table()
    # a rerun skips the three, and still says how they ran
    again = run_sweep(str(scene), ["material.stretch_stiffness=1000,2000,4000"], out, workers=1, progress=False)
    assert again.counts() == {"skipped": 3} and {v.path for v in again.variants} == {"batch 0"}


def test_a_resolution_change_runs_alone_and_says_so(tmp_path, capsys):
    scene = _scene_file(tmp_path)
    out = tmp_path / "sweep"
    argv = ["sweep", str(scene), "--set", "resolution=6,8", "--set", "material.areal_density=0.3", "--out", str(out)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main([*argv, "--no-progress"]) == 0
    said = capsys.readouterr().out
    assert "0 variants ran in 0 batches, 2 alone" in said
    assert "alone (2): no other variant of its resolution" in said
    rows = _rows(out)
    assert [(x["resolution"], x["path"], x["note"]) for x in rows] == [
        ("6", "single", "no other variant of its resolution"),
        ("8", "single", "no other variant of its resolution"),
    ]
    assert [x["nodes"] for x in rows] == ["36", "64"]


def test_a_refused_batch_splits_into_the_worlds_that_can_share_one(tmp_path):
    # the "auto" smoothing weight 1 - G / (2 sqrt(C11 C22)) follows the stretch stiffness: worlds of another
    # stretch (same shear) cannot share a membrane term; the bending stiffness can differ
    scene = _scene_file(tmp_path, smoothing="")
    params = [
        {"material.stretch_stiffness": 1000.0},
        {"material.stretch_stiffness": 2000.0},
        {"material.stretch_stiffness": 1000.0, "material.bending_stiffness": 4e-5},
    ]
    items = [(p, str(tmp_path / f"v{k}")) for k, p in enumerate(params)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = run_group(str(scene), items, device="cpu")
    assert got["fallback"].startswith("refused: batch: the worlds' membrane terms have different smoothing values")
    assert got["groups"] == [[0, 2], [1]]
    for _, folder in items:  # nothing published, no result recorded
        assert sorted(p.name for p in (tmp_path / folder).iterdir() if not p.name.startswith(".")) == []


def test_a_failing_batch_hands_its_variants_back_one_by_one(tmp_path):
    # a stretch stiffness 500 x the scene's: its substep exceeds the explicit stability limit (a SceneError when
    # the scene is built); the batch fails, its variants run alone and only that one fails
    scene = _scene_file(tmp_path)
    out = tmp_path / "sweep"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = run_sweep(str(scene), ["material.stretch_stiffness=1000,1e6"], out, workers=1, progress=False)
    ok, bad = r.variants
    assert (ok.status, bad.status) == ("ok", "failed")
    assert "exceeds the explicit stability limit" in bad.error
    assert ok.path == bad.path == "single"
    assert ok.note.startswith("batch 0 failed: SceneError: ") and "stability limit" in ok.note


def test_plan_groups_by_what_a_batch_cannot_hold():
    class V:
        def __init__(self, **params):
            self.params = params

    variants = [V(resolution=r, **{"material.areal_density": d}) for r in (8, 16) for d in (0.1, 0.2, 0.3)]
    variants = [V(frames=3, **x.params) for x in variants]  # a key of one value sets no group apart
    variants.append(V(frames=3, resolution=32, **{"material.areal_density": 0.1}))
    batches, singles = plan(variants, batch_size=64)
    assert [[v.params["material.areal_density"] for v in b] for b in batches] == [[0.1, 0.2, 0.3]] * 2
    assert [v.params["resolution"] for b in batches for v in b] == [8, 8, 8, 16, 16, 16]
    assert [(v.params["resolution"], why) for v, why in singles] == [(32, "no other variant of its resolution")]
    variants = [V(**{"material.areal_density": 0.1 * k}) for k in range(1, 8)]  # 7 worlds, at most 3 a batch
    batches, singles = plan(variants, batch_size=3)
    assert [len(b) for b in batches] == [3, 2, 2] and singles == []
    batches, singles = plan(variants[:3], batch_size=2)
    assert [len(b) for b in batches] == [2] and [why for _, why in singles] == ["left over by batch_size = 2"]


@pytest.mark.parametrize(
    "value, said",
    [
        ("material.stretch_stiffness=100,abc", "[material].stretch_stiffness = 'abc': expected a finite number"),
        ("material.areal_density=0.2,-1", "[material].areal_density = -1: must be > 0"),
        ("resolution=8,1", "resolution = 1: must be >= 2"),
    ],
)
def test_bad_set_values_are_named_before_anything_runs(tmp_path, capsys, value, said):
    scene = _scene_file(tmp_path)
    out = tmp_path / "sweep"
    assert main(["sweep", str(scene), "--set", value, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("warpnet: error: sweep variant 0001_") and said in err
    assert not out.exists()  # nothing made, nothing run

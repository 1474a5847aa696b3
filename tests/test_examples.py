"""Every script in examples/ runs from its command line at a tiny size (a few frames, a coarse grid) and writes what
its docstring says, with a state that moved the way the scene makes it move."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # each starts an interpreter and Warp: 1-3 s

EXAMPLES = Path(__file__).parent.parent / "examples"
FRAMES = 2


def _run(script: str, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, f"{script} {' '.join(args)}: exit {done.returncode}\n{done.stderr[-2000:]}"
    return done.stdout


def _points(path: Path, nodes: int) -> np.ndarray:
    from warpnet.io.usd import read_points

    pts = read_points(path)
    assert pts.shape == (FRAMES + 1, nodes, 3)  # frame 0 and every simulated frame
    assert np.isfinite(pts).all()
    return pts


def test_drape(tmp_path):
    out = _run("drape.py", "--frames", str(FRAMES), "--resolution", "8", "--device", "cpu", "--out", str(tmp_path))
    assert "nodes: 64" in out
    pts = _points(tmp_path / "drape.usd", 64)
    assert (pts[-1, :, 2] < pts[0, :, 2]).all()  # nothing touches the ball yet: every node falls


def test_curtain(tmp_path):
    out = _run("curtain.py", "--frames", str(FRAMES), "--resolution", "6", "--device", "cpu", "--out", str(tmp_path))
    assert "substeps per frame" in out
    pts = _points(tmp_path / "curtain.usd", 36)
    top = np.isclose(pts[0, :, 2], pts[0, :, 2].max())
    np.testing.assert_array_equal(pts[-1, top], pts[0, top])  # the pinned top edge stays put
    assert pts[-1, ~top, 1].mean() > pts[0, ~top, 1].mean()  # the rest is blown along the wind (+y)


def test_hanging_cloth(tmp_path):
    out = _run(
        "hanging_cloth.py", "--frames", str(FRAMES), "--resolution", "6", "--device", "cpu", "--out", str(tmp_path)
    )
    assert "top-edge sag" in out
    pts = _points(tmp_path / "hanging_cloth.usd", 36)
    assert pts[-1, :, 2].min() < pts[0, :, 2].min()  # let go: it swings down from its two pins


def test_spin_up_sweep(tmp_path):
    args = ("--worlds", "2", "--duration", "0.05", "--device", "cpu", "--out", str(tmp_path))
    out = _run("spin_up_sweep.py", *args)
    assert "2 worlds" in out
    with open(tmp_path / "spin-up-batch.csv", newline="") as f:
        rows = list(csv.DictReader(row for row in f if not row.startswith("#")))
    assert [float(r["stiffness_scale"]) for r in rows] == [0.8, 1.2]
    y = np.array([float(r["y_min"]) for r in rows])
    assert np.isfinite(y).all() and (y < 0).all()  # the tip lags behind the spin
    assert abs(y[0]) > abs(y[1])  # the softer beam lags more
    assert np.load(tmp_path / "spin-up-batch.npz") is not None
    assert (tmp_path / "spin-up-batch.png").stat().st_size > 0


def test_layer_override(tmp_path):
    from pxr import Usd, UsdGeom

    out = _run("layer_override.py", str(tmp_path / "shot"), "--frames", str(FRAMES))
    shot = Path(out.strip().splitlines()[-1])
    assert shot == tmp_path / "shot" / "shot.usda"
    stage = Usd.Stage.Open(str(shot))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Tablecloth/Cloth"))
    first, last = (np.asarray(mesh.GetPointsAttr().Get(t)) for t in (0.0, float(FRAMES)))
    assert stage.GetEndTimeCode() == FRAMES and np.isfinite(last).all() and not np.allclose(first, last)


def test_every_example_is_run():
    tested = {
        name[len("test_") :] for name in globals() if name.startswith("test_") and name != "test_every_example_is_run"
    }
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested

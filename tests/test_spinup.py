"""The paper's example (sec. 5): builders, calibration, a short spin-up against stored values, the CLI."""

import numpy as np
import pytest

from warpnet.beams import PAPER_A, PAPER_E, PAPER_I, box_beam, chain_beam
from warpnet.beams.calibrate import calibrate_beam, euler_bernoulli_omega1, measure
from warpnet.beams.spinup import load_reference, run_spin_up
from warpnet.cli import main

TARGET = dict(EA=PAPER_E * PAPER_A, EI=PAPER_E * PAPER_I, rhoA=1.2)


def test_box_beam_counts():
    net = box_beam(18)
    n, m, k = len(net.positions), len(net.edges), len(net.elbows)
    assert (n, m, k) == (77, 296, 2010)
    assert n + m + k == 2383  # the paper's "2383 differential relations"
    assert net.masses.sum() == pytest.approx(12.0)
    assert net.positions[net.tip].tolist() == pytest.approx([10.0, 0.0, 0.0])
    # section-5 law reproduces the printed K range's ends (docs/paper-notes.md, note 9)
    assert net.edge_stiffness.min() == pytest.approx(4.1e6, rel=0.02)
    assert net.edge_stiffness.max() == pytest.approx(2.33e7, rel=0.01)


@pytest.mark.parametrize(
    "net", [chain_beam(20), pytest.param(box_beam(18), marks=pytest.mark.slow)], ids=["chain", "box"]
)
def test_calibration_reaches_static_targets(net):
    cal = calibrate_beam(net, **TARGET)
    after = measure(cal.network)  # measured again, independently of the calibration's own bookkeeping
    assert after.EI == pytest.approx(TARGET["EI"], rel=0.01)
    assert after.rhoA == pytest.approx(TARGET["rhoA"], rel=0.01)
    if cal.mode == "bending+axial":
        assert after.EA == pytest.approx(TARGET["EA"], rel=0.01)
    else:
        assert net.kind == "box"  # the box's corner edges make EI/EA ~ (b/2)^2: EA cannot match as well
    # predicted (not fitted): the first bending frequency of the Euler-Bernoulli beam
    assert after.omega1 == pytest.approx(euler_bernoulli_omega1(TARGET["EI"], 1.2, net.length), rel=0.01)


def test_chain_calibration_is_identity_for_exact_law():
    # K = EA/h, J = EI/h with the clamp correction already is the target beam: factors ~1
    cal = calibrate_beam(chain_beam(40), **TARGET)
    assert cal.mode == "bending+axial"
    assert cal.edge_factor == pytest.approx(1.0, rel=1e-6)
    assert cal.elbow_factor == pytest.approx(1.0, rel=1e-3)


@pytest.mark.parametrize("network,column", [pytest.param("box", 1, marks=pytest.mark.slow), ("chain", 2)])
def test_short_spin_up_matches_stored_long_run(network, column):
    stored = np.loadtxt("tests/data/spinup_first_second.csv", delimiter=",", comments="#")
    r = run_spin_up(network, duration=1.0, out_dir=None)
    assert r.t == pytest.approx(stored[:, 0])
    assert np.abs(r.Y - stored[:, column]).max() <= 1e-5 + 1e-3 * np.abs(stored[:, column]).max()


def test_reference_curve_shape():
    t, y = load_reference()
    assert len(t) == 2001 and t[-1] == pytest.approx(20.0)
    assert y.min() == pytest.approx(-0.5738, abs=5e-4)  # the float64 Euler-Bernoulli solution of benchmarks/


@pytest.mark.slow
def test_cli_end_to_end(tmp_path, capsys):
    args = [
        "run",
        "--network",
        "chain",
        "--segments",
        "8",
        "--duration",
        "0.3",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "Y_min" in out and "substeps/s" in out
    csv = np.loadtxt(tmp_path / "spin-up-beam.csv", delimiter=",", skiprows=2)
    assert csv.shape == (31, 2)
    assert (tmp_path / "spin-up-beam.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from pxr import Usd

    stage = Usd.Stage.Open(str(tmp_path / "spin-up-beam.usdc"))
    pts = stage.GetPrimAtPath("/World/Edges").GetAttribute("points")
    assert len(pts.GetTimeSamples()) == 31
    # refuses to overwrite without --overwrite
    assert main(args) == 2
    assert main(args + ["--overwrite"]) == 0

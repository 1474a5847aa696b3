"""A quick CPU run of benchmarks/bench_implicit.py and of bench_vs_newton.py's implicit rows: a broken benchmark
fails here."""

import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks"))

import bench_implicit  # noqa: E402
import bench_vs_newton  # noqa: E402


def test_bench_implicit_runs_and_compares(tmp_path):
    out = tmp_path / "implicit.json"
    argv = ["--sizes", "8", "--frames", "3", "--scenes", "curtain", "--configs", "5:euler:1e-2", "--json", str(out)]
    assert bench_implicit.main(argv) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["integrator"] for r in rows] == ["explicit"] * 3 + ["implicit"]
    assert rows[0]["rms_vs_reference_mm"] == 0.0  # the reference against itself
    assert all(r["finite"] for r in rows)
    assert 0.0 < rows[-1]["rms_vs_reference_mm"] < 20.0  # 0.1 s of a curtain in the wind: a few mm apart
    assert rows[-1]["cg"]["solves"] == 15 and rows[-1]["cg"]["unconverged"] == 0


def test_bench_vs_newton_implicit_rows(tmp_path):
    out = tmp_path / "vs.json"
    argv = ["--device", "cpu", "--drape-sizes", "8", "--full-drape", "--cloth-sizes", "--variant-sizes"]
    argv += ["--extra-sizes", "--frames", "3", "--no-newton", "--implicit-steps", "5", "--json", str(out)]
    assert bench_vs_newton.main(argv) == 0
    rows = json.loads(out.read_text())["drape"]
    implicit = [r for r in rows if r["integrator"] == "implicit"]
    assert len(implicit) == 2 and all(r["finite"] and r["substeps_per_frame"] == 5 for r in implicit)

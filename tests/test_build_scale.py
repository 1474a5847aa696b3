"""benchmarks/bench_build.py at a tiny size: every stage timed, the table printed, the JSON written whole; bad
arguments refused."""

import importlib.util
import json
import math
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_build.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_build", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bench_build_times_every_stage(tmp_path, capsys):
    bench = _bench()
    assert bench.main(["4", "5", "--repeats", "1", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "bench_build.json").read_text())
    assert doc["stages"] == list(bench.STAGES)
    assert doc["command"] == "python benchmarks/bench_build.py 4 5 --repeats 1 --out DIR"
    assert sorted(doc["results"]) == ["4", "5"]
    for n, stages in doc["results"].items():
        assert sorted(stages) == sorted(bench.STAGES), n
        for stage, (wall, cpu, kernels) in stages.items():
            assert math.isfinite(wall) and wall >= 0.0 and math.isfinite(cpu) and cpu >= 0.0, (n, stage)
            assert 0.0 <= kernels <= cpu + 1e-3, (n, stage)  # the CPU time in kernel launches is part of it
        assert stages["plate_operator"][2] > 0.0  # the plate's build kernels are counted
    rows = [line for line in out.splitlines() if line.startswith("| ")]
    assert rows[0] == "| stage | 4^2 wall (cpu, kernels) [s] | 5^2 wall (cpu, kernels) [s] |"
    assert [r.split(" | ")[0][2:] for r in rows[1:]] == list(bench.STAGES)


@pytest.mark.parametrize("argv", [["1"], ["8", "--repeats", "0"]])
def test_bench_build_refuses_bad_arguments(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        _bench().main(argv)
    assert exc.value.code == 2
    assert "must be >= " in capsys.readouterr().err

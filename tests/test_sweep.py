"""Parameter sweeps (warpnet.sweep): parsing, a real local Ray instance running four variants of which one fails,
reruns that skip finished variants, the process-pool default and the command line; a batch of cloth variants on Ray
(the batches themselves: tests/test_sweep_batch.py)."""

import csv
import json
import os

import numpy as np
import pytest

from warpnet.beams.spinup import run_spin_up
from warpnet.cli import main
from warpnet.sweep import check_variants, expand, parse_assignment, run_sweep

TINY = ["network=chain", "segments=6", "duration=0.3", "usd=false", "plot=false"]
"""A spin-up of 0.3 s of a 6-segment chain: ~1 s per variant. Its stability limit is ~3.4e-4 s, so dt = 0.01 s
makes the state non-finite within a few frames: the variant made to fail (a genuine failure, not a mock)."""
DTS = "dt=1e-4,1.25e-4,0.01,2e-4"


def test_parse_and_expand():
    assert parse_assignment("segments=8,16") == ("segments", [8, 16])
    assert parse_assignment("wind.velocity=[1, 0, 0],[2.5, 0, 0]") == ("wind.velocity", [[1, 0, 0], [2.5, 0, 0]])
    assert parse_assignment("network=chain,box") == ("network", ["chain", "box"])
    assert parse_assignment('name="a,b",c') == ("name", ["a,b", "c"])
    for bad in ("segments", "=1,2", "segments=1,,2"):
        with pytest.raises(ValueError, match="--set"):
            parse_assignment(bad)
    v = expand(["a=1,2", "b=x,y,z"])
    assert [x.params for x in v[:4]] == [{"a": 1, "b": "x"}, {"a": 1, "b": "y"}, {"a": 1, "b": "z"}, {"a": 2, "b": "x"}]
    assert len(v) == 6 and v[4].name == "0004_a=2_b=y"
    with pytest.raises(ValueError, match="given twice"):
        expand(["a=1", "a=2"])
    with pytest.raises(ValueError, match="the value 2 is given twice"):
        expand(["a=1,2,2"])


def test_variants_are_checked_before_any_runs():
    with pytest.raises(ValueError, match="unknown key 'stiffnes'"):
        check_variants("spin-up-beam", expand(["stiffnes=1,2"]))
    with pytest.raises(ValueError, match=r"material\]?\.?stretch_stiffness|stretch_stiffness"):
        check_variants("drape", expand(["material.stretch_stiffness=100,-1"]))
    with pytest.raises(ValueError, match="frames = 0"):
        check_variants("drape", expand(["frames=0"]))


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    import warpnet

    # Ray's workers inherit this process's environment: let them find this checkout even when it is not installed
    root = os.path.dirname(os.path.dirname(os.path.abspath(warpnet.__file__)))
    saved = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (root, saved) if p)
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    finally:
        if saved is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = saved
    yield ray
    ray.shutdown()


def _summary(out):
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return rows, json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_sweep_on_local_ray_reports_a_failure_and_reruns_only_it(local_ray, tmp_path):
    seen = []
    r = run_sweep(
        "spin-up-beam",
        TINY + [DTS],
        tmp_path,
        address="local",
        progress=False,
        on_variant=lambda v: seen.append(v.name),
    )
    assert r.backend == "Ray (local)"
    assert sorted(seen) == sorted(v.name for v in r.variants)  # reported as each finished
    status = {v.params["dt"]: v for v in r.variants}
    assert [status[dt].status for dt in (1e-4, 1.25e-4, 0.01, 2e-4)] == ["ok", "ok", "failed", "ok"]
    assert "NonFiniteStateError" in status[0.01].error
    rows, doc = _summary(tmp_path)
    assert doc["counts"] == {"ok": 3, "failed": 1, "skipped": 0, "pending": 0}
    assert [row["status"] for row in rows] == ["ok", "ok", "failed", "ok"]
    assert rows[2]["error"].startswith("NonFiniteStateError")
    # each variant's own outputs and key figures: the same run done here in-process gives the same Y_min
    ok = status[1e-4]
    csv_y = np.loadtxt(tmp_path / ok.name / "spin-up-beam.csv", delimiter=",", skiprows=2)
    here = run_spin_up("chain", segments=6, duration=0.3, dt=1e-4, out_dir=None, device="cpu")
    assert ok.figures["y_min"] == pytest.approx(here.y_min, rel=1e-6)
    assert csv_y[:, 1].min() == pytest.approx(here.y_min, rel=1e-6)
    assert float(rows[0]["y_min"]) == pytest.approx(here.y_min, rel=1e-6) and float(rows[0]["wall_s"]) > 0
    assert json.loads((tmp_path / ok.name / "result.json").read_text())["status"] == "ok"
    # the rerun (from the command line, on the same Ray instance) skips the three finished variants
    before = (tmp_path / ok.name / "result.json").stat().st_mtime_ns
    argv = [
        "sweep",
        "spin-up-beam",
        *sum((["--set", s] for s in TINY + [DTS]), []),
        "--out",
        str(tmp_path),
        "--address",
        "local",
        "--no-progress",
    ]
    assert main(argv) == 1  # a variant failed
    rows, doc = _summary(tmp_path)
    assert doc["counts"] == {"ok": 0, "failed": 1, "skipped": 3, "pending": 0}
    assert (tmp_path / ok.name / "result.json").stat().st_mtime_ns == before


@pytest.mark.slow
def test_sweep_process_pool_default(tmp_path, capsys):
    # no address: a local process pool, no Ray
    sets = [*TINY, "dt=2e-4"]
    argv = ["sweep", "spin-up-beam", *sum((["--set", s] for s in sets), []), "--out", str(tmp_path)]
    argv += ["--workers", "1", "--no-progress"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "1 variants on process pool: 1 ok" in out
    rows, doc = _summary(tmp_path)
    assert rows[0]["status"] == "ok" and float(rows[0]["y_min"]) < 0
    # a value added to the sweep renumbers the variants: the finished one is still found by its parameters
    argv[argv.index("dt=2e-4")] = "dt=1e-4,2e-4"
    assert main(argv) == 0
    rows, doc = _summary(tmp_path)
    assert [(r["dt"], r["status"]) for r in rows] == [("0.0001", "ok"), ("0.0002", "skipped")]
    assert {p.name for p in tmp_path.iterdir() if p.is_dir()} == {rows[0]["variant"], rows[1]["variant"]}
    assert main(argv[:2] + ["--set", "segmentz=1", "--out", str(tmp_path)]) == 2  # checked before any runs
    assert "unknown key 'segmentz'" in capsys.readouterr().err


def test_resume_trusts_only_sealed_results_of_the_same_scene(tmp_path):
    sets = [*TINY, "dt=1e-4,2e-4"]
    first = run_sweep("spin-up-beam", sets, tmp_path, workers=1, progress=False)
    assert first.counts() == {"ok": 2}
    a, b = (tmp_path / v.name / "result.json" for v in first.variants)
    a.write_text(a.read_text()[:40])  # truncated
    rec = json.loads(b.read_text())
    rec["figures"]["y_min"] = 0.0  # edited by hand: its digest no longer matches
    b.write_text(json.dumps(rec))
    (tmp_path / "9999_stray").mkdir()
    (tmp_path / "9999_stray" / "result.json").write_text('{"params": 5}')  # another format, of no variant
    with pytest.warns(UserWarning) as caught:
        again = run_sweep("spin-up-beam", sets, tmp_path, workers=1, progress=False)
    said = " | ".join(str(w.message) for w in caught)
    assert f"{a}: not trusted (not JSON" in said and f"{b}: not trusted (its sha256 does not match" in said
    assert "9999_stray/result.json: not trusted (schema None" in said and "ignored" in said
    assert again.counts() == {"ok": 2}  # both ran again, in their own folders
    assert [v.name for v in again.variants] == [v.name for v in first.variants]
    assert again.variants[1].figures["y_min"] == pytest.approx(first.variants[1].figures["y_min"], rel=1e-9)
    with pytest.warns(UserWarning, match="9999_stray"):  # still not trusted, still not removed
        assert run_sweep("spin-up-beam", sets, tmp_path, workers=1, progress=False).counts() == {"skipped": 2}


def test_result_files_name_what_is_wrong_with_them(tmp_path):
    from warpnet.sweep_summary import read_result, seal

    good = dict(scene_sha256="ab", params={"dt": 1e-4}, status="ok", figures={"y": 1.0}, error=None, wall_s=0.5)
    path = tmp_path / "result.json"
    path.write_text(seal(good))
    rec, why = read_result(path, "ab")
    assert why is None and rec["params"] == {"dt": 1e-4} and rec["figures"] == {"y": 1.0}
    assert read_result(path, "cd") == (None, "made from another scene file (or the scene file changed since)")
    for field, value, said in [
        ("status", "done", "status = 'done': not 'ok' or 'failed'"),
        ("figures", [1], "figures = [1]: not a dict"),
        ("wall_s", -1.0, "wall_s = -1.0: not a time"),
        ("params", None, "params = None: not a dict"),
    ]:
        path.write_text(seal({**good, field: value}))
        assert read_result(path, "ab") == (None, said)


@pytest.mark.slow
def test_pool_workers_end_with_a_killed_sweep(tmp_path):
    """kill -9 of a sweep: its pool worker ends within a second or two, cleanly (its variant folder unlocked, no
    temporaries), so that a rerun can take the folder at once."""
    import signal
    import subprocess
    import sys
    import time

    from warpnet.io.files import LOCK_NAME, OutputFolder

    code = (
        "import sys\nfrom warpnet.sweep import run_sweep\nif __name__ == '__main__':\n"
        "    run_sweep('spin-up-beam', ['network=chain', 'constants=printed', 'segments=4', 'duration=200',"
        " 'usd=false', 'plot=true', 'dt=1e-4'], sys.argv[1], workers=1, progress=False)\n"
    )
    script = tmp_path / "sweep.py"
    script.write_text(code)
    out = tmp_path / "out"
    sweep = subprocess.Popen([sys.executable, str(script), str(out)])
    try:
        t0, lock = time.perf_counter(), None
        while time.perf_counter() - t0 < 60 and lock is None:
            lock = next(iter(out.glob(f"*/{LOCK_NAME}")), None) if out.is_dir() else None
            time.sleep(0.05)
        assert lock is not None, "the worker never took its variant folder"
        time.sleep(0.5)
        worker = int(lock.read_text())
        sweep.send_signal(signal.SIGKILL)
        sweep.wait()
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 10 and lock.exists():
            time.sleep(0.05)
        gone = time.perf_counter() - t0
    finally:
        sweep.kill()
        sweep.wait()
    assert not lock.exists(), f"worker {worker} still holds {lock.parent} 10 s after the sweep was killed"
    assert gone < 5.0
    assert not [p.name for p in lock.parent.iterdir() if ".tmp-" in p.name]
    with OutputFolder(lock.parent, signals=False):  # a rerun takes the folder at once
        pass


@pytest.mark.slow
def test_cloth_material_variants_run_as_one_batch_on_ray(local_ray, tmp_path):
    """A cloth sweep on Ray: one task runs the batch (its frames through a Ray queue to the progress bars), and each
    variant's positions are those of its own run, bit for bit on the CPU."""
    import warnings

    from test_sweep_batch import _alone, _scene_file

    scene = _scene_file(tmp_path)
    out = tmp_path / "sweep"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = run_sweep(str(scene), ["material.areal_density=0.1,0.3"], out, address="local", device="cpu")
    assert r.counts() == {"ok": 2} and [(v.path, v.note) for v in r.variants] == [("batch 0", "2 worlds")] * 2
    for v in r.variants:
        own, _ = _alone(scene, v.params, tmp_path / f"alone-{v.index}")
        assert np.array_equal(np.load(out / v.name / "small.npz")["positions"], own), v.name

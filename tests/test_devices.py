"""A device this machine lacks ("gpu", "cuda:7", a number) is refused by every public entry that takes a device, before
anything runs, with ``checks.device_of``'s one line listing the devices there are (not Warp's "Invalid device
identifier")."""

import numpy as np
import pytest
import warp as wp

import warpnet
from warpnet.cli import main

AVAILABLE = "available: " + ", ".join(str(d) for d in wp.get_devices())
BAD = ["gpu", "cuda:7", 5, "cpu:1"]
X = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]])


def _model(**kw):
    return warpnet.Model(X, [[0, 1], [1, 2]], 1.0, 1.0, **kw)


def _pattern(value, name="device"):
    return rf"^{name} = {value!r}: not available here; {AVAILABLE}"


@pytest.mark.parametrize("value", BAD)
def test_model(value):
    with pytest.raises(ValueError, match=_pattern(value)):
        _model(device=value)


@pytest.mark.parametrize(
    "entry",
    [
        lambda d: warpnet.batch([_model(device="cpu")] * 2, device=d),
        lambda d: warpnet.replicate(_model(device="cpu"), 2, device=d),
        lambda d: warpnet.builtin_scene("drape").build(device=d),
        lambda d: warpnet.run_spin_up(device=d, out_dir=None, usd=False, plot=False),
    ],
    ids=["batch", "replicate", "Scene.build", "run_spin_up"],
)
def test_builders_and_runs(entry):
    with pytest.raises(ValueError, match=_pattern("gpu")):
        entry("gpu")


def test_scene_file_device_names_the_file_and_key(tmp_path):
    from warpnet.scenes import load_scene, run_scene

    p = tmp_path / "s.toml"
    p.write_text(
        '[network]\nbuilder = "grid"\nnx = 3\nny = 3\nsize = [0.1, 0.1]\n\n[material]\nareal_density = 0.2\n'
        'stretch_stiffness = 100.0\n\n[integrator]\ndevice = "gpu"\n'
    )
    with pytest.raises(ValueError, match=_pattern("gpu", r".*s\.toml: \[integrator\]\.device")):
        run_scene(load_scene(p), tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_sweep_refuses_before_any_variant_runs(tmp_path):
    from warpnet.sweep import run_sweep

    with pytest.raises(ValueError, match=_pattern("gpu")):
        run_sweep("spin-up-beam", {"omega": [5.0, 6.0]}, tmp_path / "sw", device="gpu", progress=False)
    assert not (tmp_path / "sw").exists()


@pytest.mark.parametrize(
    "argv",
    [["run", "--device", "gpu"], ["run", "drape", "--device", "gpu"], ["sweep", "spin-up-beam", "--set", "omega=5,6"]],
)
def test_cli_one_line(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    argv = [*argv, "--out", "o"] + (["--device", "gpu"] if argv[0] == "sweep" else [])
    assert main(argv) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and "CUDA" not in ln]
    assert len(err) == 1 and err[0].startswith("warpnet: error: device = 'gpu': not available here; available: ")
    assert not (tmp_path / "o").exists()

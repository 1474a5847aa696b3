"""Hostile scene files and command lines."""

from __future__ import annotations

from pathlib import Path

from hostile_core import Cli, Err, Ok, V, add, cli, load, run_scene_in, scene_file, write

# -- scene files --------------------------------------------------------------------------------------------------
G = "scene files"
SE = ValueError  # SceneError is a ValueError


def _scene_err(extra="", pattern="", **kw):
    return lambda tmp: run_scene_in(tmp, extra=extra, **kw), Err((SE,), pattern)


for name, extra, pat in [
    ("usd = '../../x.usd'", '[output]\nusd = "../../x.usd"', r"\[output\].usd = '../../x.usd': must be a path inside"),
    ("usd absolute", '[output]\nusd = "/tmp/warpnet-x.usd"', r"\[output\].usd = '/tmp/warpnet-x.usd': must be a path"),
    ("usd 'a/../../x.usd'", '[output]\nusd = "a/../../x.usd"', r"\[output\].usd = 'a/../../x.usd'"),
    ("usd not .usd", '[output]\nusd = "x.obj"', r"\[output\].usd = 'x.obj': expected a file name ending"),
    ("dt = -1", "[integrator]\ndt = -1.0", r"\[integrator\].dt = -1.0"),
    ("dt = 'fast'", '[integrator]\ndt = "fast"', r"\[integrator\].dt = 'fast'"),
    (
        "dt = 1e-30 (too many substeps)",
        "[integrator]\ndt = 1e-30",
        r"\[integrator\].dt: dt = 1e-30 s needs .* substeps per frame",
    ),
    ("substeps = 0", "[integrator]\nsubsteps = 0", r"\[integrator\].substeps = 0"),
    ("substeps too few for stability", "[integrator]\nsubsteps = 1", r"\[integrator\]: dt = .* exceeds the explicit"),
    ("unknown table", "[outptu]\nusd = 'x.usd'", r"unknown table \[outptu\]"),
    ("unknown key", "[output]\nusb = 'x.usd'", r"\[output\]: unknown key 'usb'"),
    ("collider type 'cone'", '[[colliders]]\ntype = "cone"', r"\[\[colliders\]\]\[0\].type = 'cone'"),
    ("pin node out of range", "[pins]\nnodes = [99]", r"\[pins\].nodes = \[99\]"),
    ("gravity of 2 numbers", "[scene]\ngravity = [0.0, -9.81]", r"\[scene\].gravity"),
]:
    add(G, name, *_scene_err(extra, pat))


def _fps0(tmp):
    from warpnet.scenes import load_scene

    p = scene_file(tmp)
    p.write_text(p.read_text().replace("fps = 20.0", "fps = 0.0"))
    return load_scene(p)


add(G, "fps = 0", _fps0, Err((SE,), r"\[run\].fps = 0.0: must be > 0"))


for name, mat, pat in [
    ("areal_density = 1e39", "areal_density = 1e39\nstretch_stiffness = 100.0", r"areal_density = 1e\+39: outside"),
    ("stretch_stiffness = 1e-46", "areal_density = 0.2\nstretch_stiffness = 1e-46", r"stiffness = 1e-46: under"),
    (
        "stretch_stiffness = 1e38 (dt auto hangs)",
        "areal_density = 0.2\nstretch_stiffness = 1e38",
        r'\[integrator\].dt = "auto": dt = .* substeps per frame',
    ),
    ("areal_density = -1", "areal_density = -1.0\nstretch_stiffness = 100.0", r"\[material\].areal_density = -1.0"),
    ("stiffness a string", 'areal_density = 0.2\nstretch_stiffness = "stiff"', r"stretch_stiffness = 'stiff'"),
]:
    add(G, name, lambda tmp, mat=mat: run_scene_in(tmp, material=mat), Err((SE,), pat))
add(
    G,
    "nx = 100000 (memory)",
    lambda tmp: run_scene_in(tmp, network="nx = 100000\nny = 100000"),
    Err((SE,), r"scene.toml: \[network\]: grid\(100000, 100000\): the grid needs .* GiB"),
)


def _toml(tmp, text):
    from warpnet.scenes import load_scene

    return load_scene(write(tmp, "s.toml", text))


add(G, "invalid TOML", lambda tmp: _toml(tmp, "[network\nnx = 3"), Err((SE,), r"s.toml: invalid TOML"))
add(G, "binary garbage", lambda tmp: _toml(tmp, "\x00\xff\xfe garbage"), Err((SE,), r"s.toml: invalid TOML"))
add(G, "no [material]", lambda tmp: _toml(tmp, "[network]\nnx = 3"), Err((SE,), r"\[material\] are required"))
add(G, "empty file", lambda tmp: _toml(tmp, ""), Err((SE,), r"s.toml: the tables \[network\] and \[material\]"))


def _load(tmp, path):
    from warpnet.scenes import load_scene

    return load_scene(path)


add(G, "scene file missing", lambda tmp: _load(tmp, tmp / "none.toml"), Err((SE,), r"none.toml: scene file not found"))
add(
    G,
    "scene path is a folder",
    lambda tmp: _load(tmp, tmp),
    Err((SE,), r"tmp\w*: a folder, not a scene file"),
)
add(
    G,
    "resolution override 1",
    lambda tmp: __import__("warpnet").scenes.run_scene(load(tmp), tmp, resolution=1),
    Err((V,), r"resolution = 1: must be >= 2"),
)
add(
    G,
    "frames override -1",
    lambda tmp: __import__("warpnet").scenes.run_scene(load(tmp), tmp, frames=-1),
    Err((V,), r"frames = -1: must be >= 1"),
)
add(
    G,
    "[integrator] device = 'gpu'",
    lambda tmp: __import__("warpnet").scenes.run_scene(load(tmp, extra='[integrator]\ndevice = "gpu"'), tmp / "o"),
    Err((V,), r"scene.toml: \[integrator\].device = 'gpu': not available here; available: "),
)
add(
    G,
    "usd in a subfolder of --out",
    lambda tmp: run_scene_in(tmp, extra='[output]\nusd = "sub/x.usda"'),
    Ok(lambda s: Path(s["usd"]).is_file() and Path(s["usd"]).parent.name == "sub"),
)

# -- command line -------------------------------------------------------------------------------------------------
G = "command line"
CLI = [
    ("--dt -1", ["run", "--dt", "-1"], r"argument --dt: '-1': expected a finite number > 0"),
    ("--dt inf", ["run", "--dt", "inf"], r"argument --dt: 'inf'"),
    ("--dt 0", ["run", "--dt", "0"], r"argument --dt: '0'"),
    ("--dt nan", ["run", "--dt", "nan"], r"argument --dt: 'nan'"),
    ("--dt abc", ["run", "--dt", "abc"], r"argument --dt: 'abc' is not a number"),
    ("--duration inf", ["run", "--duration", "inf"], r"argument --duration: 'inf'"),
    ("--duration 0", ["run", "--duration", "0"], r"argument --duration: '0'"),
    (
        "--duration 1e300 (too many samples)",
        ["run", "--duration", "1e300"],
        r"duration = 1e\+300 s: 1e\+302 samples of sample_dt = 0.01 s; a run takes 1 to 100,000,000",
    ),
    ("--segments 0", ["run", "--segments", "0"], r"argument --segments: '0': expected an integer >= 1"),
    ("--segments -3", ["run", "--segments", "-3"], r"argument --segments: '-3'"),
    ("--segments 2.5", ["run", "--segments", "2.5"], r"argument --segments: '2.5' is not an integer"),
    ("--segments 10**8", ["run", "--segments", "100000000"], r"segments = 100000000: must be <= 100,000"),
    ("--segments 500 (calibration of hours)", ["run", "--segments", "500"], r"segments = 500: the calibration"),
    ("--frames -1", ["run", "drape", "--frames", "-1"], r"argument --frames: '-1'"),
    ("--resolution 1", ["run", "drape", "--resolution", "1"], r"argument --resolution: '1'"),
    ("--resolution 100000 (memory)", ["run", "drape", "--resolution", "100000"], r"resolution = 100000: must be <="),
    ("--network tube", ["run", "--network", "tube"], r"argument --network: invalid choice: 'tube'"),
    ("--integrator rk3", ["run", "--integrator", "rk3"], r"argument --integrator: invalid choice: 'rk3'"),
    ("drape with --integrator", ["run", "drape", "--integrator", "rk4"], r"--integrator.*for spin-up-beam"),
    ("--device cuda:7", ["run", "--device", "cuda:7"], r"device = 'cuda:7': not available here"),
    ("--device banana", ["run", "--device", "banana"], r"device = 'banana': not available here; available: "),
    ("drape --device gpu", ["run", "drape", "--device", "gpu"], r"device = 'gpu': not available here; available: "),
    (
        "sweep --device gpu",
        ["sweep", "spin-up-beam", "--set", "omega=5,6", "--device", "gpu", "--out", "o"],
        r"device = 'gpu': not available here; available: ",
    ),
    ("spin-up with --resolution", ["run", "--resolution", "8"], r"--resolution: only for cloth scenes"),
    ("spin-up with --frames", ["run", "spin-up-beam", "--frames", "8"], r"--frames: only for cloth scenes"),
    ("drape with --dt", ["run", "drape", "--dt", "0.1"], r"--dt: only for spin-up-beam, not for a cloth scene"),
    ("drape with --no-plot", ["run", "drape", "--no-plot"], r"--no-plot: only for spin-up-beam"),
    ("unknown scene", ["run", "nosuch"], r"nosuch: no such built-in scene \(available: "),
    ("scene file missing", ["run", "missing.toml"], r"missing.toml: scene file not found"),
    ("no command", [], r"the following arguments are required: command"),
    ("--out without a value", ["run", "--out"], r"argument --out: expected one argument"),
    ("unknown option", ["run", "--fast"], r"unrecognized arguments: --fast"),
]
for name, argv, pat in CLI:
    full = [*argv, "--out", "o"] if argv[:1] == ["run"] and "--out" not in argv else argv
    add(G, name, lambda tmp, argv=full: cli(argv, tmp), Cli(pat))


def _cli_scene_folder(tmp):
    (tmp / "folder").mkdir()
    return cli(["run", "folder", "--out", "o"], tmp)


def _cli_out_is_file(tmp):
    write(tmp, "afile", "x")
    return cli(["run", "--network", "chain", "--segments", "2", "--duration", "0.02", "--out", "afile"], tmp)


def _cli_blowup(tmp):
    return cli(
        [
            "run",
            "--network",
            "chain",
            "--segments",
            "4",
            "--constants",
            "printed",
            "--dt",
            "0.01",
            "--duration",
            "3",
            "--no-progress",
            "--no-usd",
            "--no-plot",
            "--out",
            "o",
        ],
        tmp,
    )


def _cli_bad_scene(tmp):
    scene_file(tmp, material="areal_density = 1e39\nstretch_stiffness = 1.0")
    return cli(["run", "scene.toml", "--out", "o"], tmp)


def _cli_exists(tmp):
    (tmp / "o").mkdir()
    write(tmp / "o", "spin-up-beam.csv", "precious")
    return cli(["run", "--network", "chain", "--segments", "2", "--duration", "0.02", "--out", "o"], tmp)


def _cli_debug(tmp):
    try:
        cli(["run", "nosuch", "--debug", "--out", "o"], tmp)
    except ValueError as exc:
        return str(exc)
    return None


add(G, "scene is a folder", _cli_scene_folder, Cli(r"scene 'folder' is a folder"))
add(G, "--out is a file", _cli_out_is_file, Cli(r"output folder afile is a file"))
add(
    G,
    "blow-up (--dt above the limit)",
    _cli_blowup,
    Cli(
        r"^warpnet: error: (substep \d+, node \d+: |t = [\d.]+ s: the tip's deflection .* beyond the beam's reach)"
        r".*smaller --dt"
    ),
)
add(G, "scene with a mass beyond float32", _cli_bad_scene, Cli(r"areal_density = 1e\+39: outside the float32 range"))
add(
    G,
    "outputs exist, no --overwrite",
    _cli_exists,
    Cli(r"spin-up-beam.csv exists: pass overwrite=True"),
)
add(G, "--debug re-raises", _cli_debug, Ok(lambda m: m is not None and "no such built-in scene" in m))

# -- sweeps -------------------------------------------------------------------------------------------------------
G = "sweeps"


def _sweep(tmp, scene, *sets):
    from warpnet.sweep import run_sweep

    return run_sweep(scene, list(sets), tmp / "s", progress=False, workers=1)


SPIN = ("network=chain", "duration=0.1", "usd=false", "plot=false")
for name, scene, sets, pat in [
    ("--set segments=abc", "spin-up-beam", ("segments=8,abc",), r"variant 0001_segments=abc_.*: segments = 'abc'"),
    ("--set dt=-1", "spin-up-beam", ("dt=1e-4,-1",), r"sweep variant 0001_dt=-1_.*: dt = -1: must be finite and > 0"),
    ("--set usd=maybe", "spin-up-beam", ("usd=maybe",), r"usd = 'maybe': expected true or false"),
    ("--set network=tube", "spin-up-beam", ("network=tube",), r"network = 'tube': expected 'box' or 'chain'"),
    ("--set duration=0", "spin-up-beam", ("duration=0",), r"duration = 0: must be finite and > 0"),
    (
        "--set colliders.x.radius=1",
        "drape",
        ("colliders.x.radius=1",),
        r"override colliders.x.radius = 1: 'x' is not an index of colliders",
    ),
    (
        "--set colliders.9.radius=1",
        "drape",
        ("colliders.9.radius=1",),
        r"override colliders.9.radius = 1: '9' is not an index of colliders \(a list of \d\)",
    ),
    (
        "--set material.areal_density.x=1",
        "drape",
        ("material.areal_density.x=1",),
        r"override material.areal_density.x = 1: material.areal_density = 0.\d+ is not a table",
    ),
]:
    given = {x.split("=")[0] for x in sets}
    sets = (*sets, *(x for x in SPIN if x.split("=")[0] not in given)) if scene == "spin-up-beam" else sets
    add(G, name, lambda tmp, scene=scene, sets=sets: _sweep(tmp, scene, *sets), Err((V,), pat))
add(
    G,
    "device 'cuda:7'",
    lambda tmp: __import__("warpnet").sweep.run_sweep("spin-up-beam", ["omega=5,6", *SPIN], tmp / "s", device="cuda:7"),
    Err((V,), r"device = 'cuda:7': not available here; available: "),
)

"""``warpnet fit``: a scene file's cloth material fitted to a target drape (:func:`fit_scene_file`), the command
line's logic; its errors name the command's options (``--target``, ``--bounds``, ...).

The target (:func:`warpnet.diff.targets.read_target`) is what the scene's last frame should reach: node positions
[m] (a ``.npy`` array (n, 3) in node order, or a USD stage whose mesh points at its last time code are taken, in
world meters, :mod:`warpnet.io.usd_read`; a cloth read from a mesh file is matched through its source vertices,
``net.meta["vertex_index"]``), a drape coefficient (a ``.json`` object ``{"drape_coefficient": 0.647}``) or a
silhouette seen from above (a ``.npy`` array (m, 2) or a ``.csv`` of points x, y [m]). The outputs,
written through :mod:`warpnet.io.files` into the output folder: ``<scene>.fitted.toml``, the scene file with its
``[material]`` table replaced by the fitted material (everything else as written, comments included), and
``<scene>.fit.json``, the report (start and fitted values, loss, rollouts, every evaluation).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..core.checks import count, device_of
from .fit import SCALE, FitResult, check_scene, field_names, fit_material, start_value
from .targets import read_target

UNITS = {"areal_density": "kg/m^2", SCALE: "1"}
UNITS.update(dict.fromkeys(("stretch_stiffness", "stretch_warp", "stretch_weft", "shear_stiffness"), "N/m"))
UNITS.update(dict.fromkeys(("bending_stiffness", "bending_warp", "bending_weft"), "N m"))
"""The SI unit of each fittable field."""
BENDING = ("bending_stiffness", "bending_warp", "bending_weft")
_HEADER = re.compile(r"^\s*\[\s*material\s*\]\s*(#.*)?$")
_ANY_HEADER = re.compile(r"^\s*\[")


@dataclass
class SceneFit:
    """What :func:`fit_scene_file` did."""

    result: FitResult
    start: dict
    """The fitted fields' values at the first rollout [SI] (the scene's, moved into the bounds)."""
    scene_file: Path
    """The fitted scene file written."""
    report_file: Path
    """The JSON report written."""
    goal: object = None
    """The target (:mod:`warpnet.diff.targets`)."""

    def table(self) -> str:
        """The start and fitted values, the loss, the outcome and the files, as printed by ``warpnet fit``."""
        r = self.result
        lines = [f"{'field':20s} {'start':>12s} {'fitted':>12s}  unit"]
        for k, v in r.values.items():
            lines.append(f"{k:20s} {self.start[k]:12.6g} {v:12.6g}  {UNITS[k]}")
        rollouts = f"{r.evaluations} rollout{'s' * (r.evaluations != 1)}: {r.message}"
        if r.target == "drape_coefficient":
            dc0, dc = r.measured[0]["drape_coefficient"], r.best["drape_coefficient"]
            want = f" (target {self.goal.value:.4g})" if self.goal is not None else ""
            lines.append(f"drape coefficient {dc:.4f}{want}, at the start {dc0:.4f} (loss {r.loss:.3g}); {rollouts}")
        else:
            what = "radii" if r.target == "silhouette" else "node distance"
            lines.append(
                f"loss {r.loss:.4g} m^2 (rms {what} {r.rms:.4g} m), at the start {r.initial_loss:.4g} m^2 "
                f"(rms {math.sqrt(r.initial_loss):.4g} m); {rollouts}"
            )
        lines += [f"fitted scene: {self.scene_file}", f"report: {self.report_file}"]
        return "\n".join(lines)


def fit_scene_file(
    scene: str,
    target: str,
    params,
    *,
    bounds=(),
    max_evaluations: int = 40,
    out: str = ".",
    target_prim: str | None = None,
    device=None,
    progress: bool = True,
    overwrite: bool = False,
) -> SceneFit:
    """Fit the fields ``params`` of the material of ``scene`` (a .toml file or a built-in scene name) so that its
    last frame matches ``target`` (module docstring), and write the fitted scene file and the report into ``out``.

    ``bounds``: (field, low, high) triples [SI] (default: a factor 10 either side of the start). Every input is
    checked before the first rollout; a ``ValueError`` names the option and the value.
    """
    from ..io.files import OutputFolder, write_json, write_text
    from ..scenes import load_scene

    try:
        names = field_names(params)
    except ValueError as exc:  # "params: ..."
        raise ValueError(f"--{exc}") from None
    limits = _bounds(bounds, names)
    max_evaluations = count("--max-evaluations", max_evaluations, minimum=1)
    sc = load_scene(scene)
    path = sc.base_dir / Path(sc.source).name
    text = path.read_text(encoding="utf-8")
    span = _material_span(text, sc.source)
    check_scene(sc)
    start = {}
    for k in names:
        low, high = limits.get(k, (0.0, math.inf))
        start[k] = min(max(start_value(sc.material, k), low), high)  # as fit_material moves it into the bounds
    dev = device_of(device if device is not None else sc.integrator["device"], "--device")
    folder = Path(out)
    scene_out, report_out = folder / f"{path.stem}.fitted.toml", folder / f"{path.stem}.fit.json"
    for p in (scene_out, report_out):
        if not overwrite and p.exists():
            raise FileExistsError(f"{p} exists: pass --overwrite or choose another --out")
    _warn_relative_paths(sc, folder, scene_out)
    goal = load_target(target, sc.cloth(), target_prim)
    if goal.kind == "drape_coefficient" and len(names) > 1:
        raise ValueError(
            f"--params: a drape coefficient ({target}) is one number and determines one field, not {len(names)}"
        )
    with OutputFolder(folder):
        t0 = time.perf_counter()
        res = fit_material(
            sc, goal, names, bounds=limits, max_evaluations=max_evaluations, progress=progress, device=dev
        )
        wall = time.perf_counter() - t0
        lines = text.splitlines(keepends=True)
        table = material_table(res.material, start, res.values)
        fitted = "".join(lines[: span[0]]) + table + "".join(lines[span[1] :])
        _check_round_trip(sc, fitted, res.material)
        write_text(scene_out, fitted, overwrite=overwrite)
        unit = "" if res.target == "drape_coefficient" else "_m2"  # the loss [1] or [m^2]
        report = dict(
            scene=str(path),
            target=str(target),
            target_prim=target_prim,
            device=str(dev),
            target_kind=res.target,
            target_value=getattr(goal, "value", None),
            params=names,
            bounds={k: list(v) for k, v in limits.items()},
            start=start,
            fitted=res.values,
            **{f"loss{unit}": res.loss, f"initial_loss{unit}": res.initial_loss},
            evaluations=res.evaluations,
            success=res.success,
            message=res.message,
            seconds=round(wall, 3),
            measured_start=res.measured[0],
            measured=res.best,
            history=[
                {"values": v, f"loss{unit}": loss, **m} for (v, loss), m in zip(res.history, res.measured, strict=True)
            ],
            fitted_scene=str(scene_out),
        )
        write_json(report_out, report, overwrite=overwrite)
    return SceneFit(res, start, scene_out, report_out, goal)


def _bounds(bounds, names: list[str]) -> dict:
    """{field: (low, high)} of (field, low, high) triples, each field one of ``names`` (after aliases)."""
    from .fit import ALIASES

    out = {}
    for field, low, high in bounds:
        what = f"--bounds {field}={low!r},{high!r}"
        name = ALIASES.get(field, field)
        if name not in names:
            raise ValueError(f"{what}: {field} is not one of the fitted --params ({', '.join(names)})")
        if name in out:
            raise ValueError(f"{what}: bounds for {name} given twice")
        if not (0.0 < low < high < math.inf):
            raise ValueError(f"{what}: expected finite 0 < LOW < HIGH")
        out[name] = (float(low), float(high))
    return out


def load_target(file, cloth, prim: str | None = None):
    """The target in ``file`` for the scene's ``cloth`` (:func:`warpnet.diff.targets.read_target`), its errors
    naming ``--target``."""
    return read_target(file, cloth, prim, label=f"--target {file}")


def _material_span(text: str, where: str) -> tuple[int, int]:
    """(first, end) line indices of the [material] table in a scene file's text: its header to the line before
    the next table, less the blank and comment lines that lead into that table."""
    lines = text.splitlines()
    heads = [i for i, line in enumerate(lines) if _HEADER.match(line)]
    if len(heads) != 1:
        raise ValueError(f"{where}: cannot find one [material] table header to replace (found {len(heads)})")
    end = next((i for i in range(heads[0] + 1, len(lines)) if _ANY_HEADER.match(lines[i])), len(lines))
    while end > heads[0] + 1 and (not lines[end - 1].strip() or lines[end - 1].lstrip().startswith("#")):
        end -= 1
    return heads[0], end


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v))


def material_table(material, start: dict, fitted: dict) -> str:
    """The TOML ``[material]`` table of ``material`` (a :class:`~warpnet.ClothMaterial`): every field a scene
    can set and that differs from its default, with its unit; the fitted ones marked with their start values."""
    if material.thickness:
        raise ValueError(f"material.thickness = {material.thickness!r}: a scene's [material] cannot set it")
    defaults = {f.name: f.default for f in dataclasses.fields(material)}
    always = ("areal_density", "stretch_stiffness", "bending_stiffness")
    lines = ["[material]  # fitted by warpnet fit\n"]
    for f in dataclasses.fields(material):
        v = getattr(material, f.name)
        if f.name == "thickness" or v is None or (f.name not in always and v == defaults[f.name]):
            continue
        line = f"{f.name} = {_toml_value(v)}"
        if f.name in UNITS:
            note = f", fitted; start {start[f.name]:.6g}" if f.name in fitted else ""
            if SCALE in fitted and f.name in BENDING:
                note = f", fitted: {SCALE} = {fitted[SCALE]:.6g} times the start"
            line = f"{line:40s} # [{UNITS[f.name]}]{note}"
        lines.append(line + "\n")
    return "".join(lines)


def _check_round_trip(scene, text: str, material) -> None:
    """The fitted scene file reads back as ``scene`` with ``material``, else ``RuntimeError`` (nothing written)."""
    from ..scenes.schema import parse_tables, tomllib

    data = tomllib.loads(text)
    parsed = parse_tables(data, scene.source, scene.name)["material"]
    same = {k: v for k, v in data.items() if k != "material"} == {
        k: v for k, v in scene.data.items() if k != "material"
    }
    if parsed != material or not same:
        raise RuntimeError(f"{scene.source}: the fitted scene file does not read back as the fitted scene")


def _warn_relative_paths(scene, folder: Path, scene_out: Path) -> None:
    """A warning for each relative file path of the scene that the fitted file, in another folder, cannot find."""
    if folder.resolve() == scene.base_dir.resolve():
        return
    keys = [("[network].mesh", scene.network.get("mesh")), ("[pins].follow_file", scene.pins.get("follow_file"))]
    for key, value in keys:
        if value and not Path(value).is_absolute():
            warnings.warn(
                f"{scene_out}: {key} = {value!r} is relative to {scene.base_dir.resolve()}; move the fitted scene "
                "there or give the path from its folder",
                stacklevel=3,
            )

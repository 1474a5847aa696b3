"""Drape the tablecloth asset with warpnet and put the result back in a shot by layering, not by replacing.

    PYTHONPATH=. python examples/layer_override.py OUT_DIR [--frames N]

Runs the built-in ``tablecloth`` scene into OUT_DIR, which writes ``tablecloth.usd`` (a standalone animation in the
asset's own topology and UVs, with the table) and ``tablecloth.over.usda`` (only ``over``s of /Tablecloth/Cloth:
time-sampled points, extent, velocities, normals, in the asset's centimeters and local space). It then copies the
two assets into ``OUT_DIR/assets/`` and writes ``shot.usda``, a layer that sublayers the override above the
untouched asset and references the table, every path relative to the shot:

    #usda 1.0
    ( defaultPrim = "Tablecloth"  metersPerUnit = 0.01  upAxis = "Z"
      subLayers = [@./tablecloth.over.usda@, @./assets/tablecloth.usda@]
      timeCodesPerSecond = 30  startTimeCode = 0  endTimeCode = 60 ... )

so OUT_DIR can be moved or copied anywhere as a whole (with ``tablecloth.over.usda.clips/`` beside the override).
Opening shot.usda shows the asset's own mesh, UVs, Catmull-Clark subdivision and linen material, now moving. The
shot's timeCodesPerSecond and start/end codes are the override's (the run's frame rate and time codes), so frame k
of the run is the override's time code; with another rate USD would rescale the override's codes to keep the same
seconds.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from pxr import Sdf, Usd, UsdGeom

from warpnet.scenes import load_scene, run_scene
from warpnet.scenes.make_assets import ASSETS


def write_shot(out: Path, frames: int | None = None) -> Path:
    """Run the tablecloth scene into ``out`` and write ``out/shot.usda`` (module docstring); returns its path."""
    out = Path(out)
    summary = run_scene(load_scene("tablecloth"), out, frames=frames, overwrite=True, progress=False)
    assets = out / "assets"
    assets.mkdir(exist_ok=True)
    for name in ("tablecloth.usda", "table.usda"):
        shutil.copyfile(ASSETS / name, assets / name)
    over = Usd.Stage.Open(summary["override"])  # the override carries the asset's units and the run's times
    path = out / "shot.usda"
    path.unlink(missing_ok=True)
    shot = Sdf.Layer.CreateNew(str(path))
    shot.timeCodesPerSecond = shot.framesPerSecond = over.GetTimeCodesPerSecond()
    shot.startTimeCode, shot.endTimeCode = over.GetStartTimeCode(), over.GetEndTimeCode()
    shot.subLayerPaths.append("./" + Path(summary["override"]).name)
    shot.subLayerPaths.append("./assets/tablecloth.usda")
    stage = Usd.Stage.Open(shot)
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(over))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(over))
    table = UsdGeom.Xform.Define(stage, "/Table")
    table.GetPrim().GetReferences().AddReference("./assets/table.usda")
    table.AddScaleOp().Set((100.0, 100.0, 100.0))  # the table asset is in meters, the shot in centimeters
    stage.SetDefaultPrim(stage.GetPrimAtPath("/Tablecloth"))
    shot.Save()
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--frames", type=int, default=None, help="frames to simulate (default: the scene's 2 s)")
    a = ap.parse_args()
    print(write_shot(a.out, a.frames))


if __name__ == "__main__":
    main()

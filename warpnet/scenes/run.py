"""Running a scene: simulate it and stream its frames into its outputs (a USD animation, an npz point cache:
:mod:`warpnet.scenes.outputs`)."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from ..core.checks import count, device_of
from ..io.files import OutputFolder, inside
from .outputs import FORMATS, RunOutput
from .scene import Scene, SceneError, load_scene

MAX_FRAMES = 10_000_000
"""Most frames a scene run accepts."""
MAX_RESOLUTION = 8192
"""Largest n of an n x n grid override (67 M nodes)."""


def run_scene(
    scene: Scene | str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    device=None,
    progress: bool = True,
    frames_callback=None,
    overwrite: bool = False,
    resolution: int | None = None,
    frames: int | None = None,
    start_frame: float | None = None,
) -> dict:
    """Simulate ``scene`` and write its outputs into ``out_dir`` (``[output].format``: a USD animation, an npz point
    cache or both); returns a summary dict.

    ``frames_callback(sim)`` is called after every frame. ``resolution`` (n: an n x n grid; an explicit scene's
    substeps scale with n, up or down, so that dt stays as close below the stability limit, which grows at least
    as fast as the spacing) and ``frames`` override the
    scene. The outputs hold frame 0 (the initial state) and every simulated frame, at time code ``start + t fps``:
    ``start`` is ``start_frame``, else [output].start_frame, else the startTimeCode of a USD mesh network's stage,
    else 0; ``fps`` is [run].fps, else that stage's timeCodesPerSecond (when authored), else 30. It is written
    under temporary names and renamed, inside a locked :class:`~warpnet.io.files.OutputFolder`, and its path must
    stay inside ``out_dir``.
    """
    sc, n_frames, start = prepare_run(scene, resolution=resolution, frames=frames, start_frame=start_frame)
    where = "device" if device is not None else f"{sc.source}: [integrator].device"
    device = device_of(device if device is not None else sc.integrator["device"], where)
    with OutputFolder(out_dir) as folder:
        return _run(sc, n_frames, device, output_paths(sc, folder.path), progress, frames_callback, overwrite, start)


def prepare_run(
    scene: Scene | str | os.PathLike,
    *,
    resolution: int | None = None,
    frames: int | None = None,
    start_frame: float | None = None,
) -> tuple[Scene, int, float]:
    """(scene, frames, start time code) of a run of ``scene`` with :func:`run_scene`'s overrides applied and
    checked (the source stage's fps, the grid resolution and its substeps, the frame count, frame 0's time code)."""
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    source_start, source_fps = source_timing(sc)
    if source_fps is not None and "fps" not in sc.data.get("run", {}):
        sc = sc.with_overrides({"run.fps": source_fps})
    if start_frame is not None and not (isinstance(start_frame, (int, float)) and math.isfinite(start_frame)):
        raise SceneError(f"{sc.source}: start_frame = {start_frame!r}: expected a finite time code")
    start = next((float(s) for s in (start_frame, sc.output["start_frame"], source_start) if s is not None), 0.0)
    if resolution is not None:
        if sc.network["builder"] != "grid":
            raise SceneError(f"{sc.source}: resolution override: only for a grid network")
        resolution = count("resolution", resolution, minimum=2, maximum=MAX_RESOLUTION)
        over = {"network.nx": resolution, "network.ny": resolution}
        old = max(sc.network["nx"], sc.network["ny"]) - 1
        if sc.integrator["substeps"] is not None and sc.integrator["kind"] == "explicit" and resolution - 1 != old:
            # the explicit limit grows at least as fast as the spacing: scaled down for a coarser preview too
            over["integrator.substeps"] = math.ceil(sc.integrator["substeps"] * (resolution - 1) / old)
        sc = sc.with_overrides(over)
    n_frames = sc.frames if frames is None else count("frames", frames, minimum=1, maximum=MAX_FRAMES)
    return sc, n_frames, start


def output_paths(sc: Scene, folder: Path) -> dict:
    """The output files of ``sc`` by [output] key (its formats, "override") inside the locked ``folder``, their
    parent folders made."""
    paths = {}
    for key in (*sc.output["format"], "override"):
        if sc.output.get(key):
            try:
                paths[key] = inside(folder, sc.output[key], f"{sc.source}: [output].{key}")
            except ValueError as exc:
                raise SceneError(str(exc)) from None
            paths[key].parent.mkdir(parents=True, exist_ok=True)
    return paths


def source_timing(sc: Scene) -> tuple[float | None, float | None]:
    """(startTimeCode, timeCodesPerSecond) of a USD mesh network's stage, each None where the stage does not author
    it (or the network is not a USD mesh)."""
    from ..cloth.mesh_io import USD_SUFFIXES

    net = sc.network
    if net["builder"] != "mesh" or Path(net["mesh"]).suffix.lower() not in USD_SUFFIXES:
        return None, None
    from ..io.usd_read import open_stage

    try:
        stage = open_stage(sc._path(net["mesh"]))
    except (OSError, ValueError) as exc:
        raise SceneError(f"{sc.source}: [network].mesh = {net['mesh']!r}: {exc}") from exc
    authored = stage.HasAuthoredMetadata
    start = float(stage.GetStartTimeCode()) if authored("startTimeCode") else None
    fps = float(stage.GetTimeCodesPerSecond()) if authored("timeCodesPerSecond") else None
    return start, fps


def make_exporters(sc: Scene, built, n_frames: int, start: float, paths: dict, overwrite: bool):
    """The :class:`~warpnet.io.export.Exporters` of ``sc``'s [output].format for the built scene ``built``."""
    from ..io.export import Exporters

    run = RunOutput(sc, built, n_frames, start, paths, overwrite)
    made = []
    try:
        for name in sc.output["format"]:  # in the order given: a later one is not published if an earlier fails
            made += FORMATS[name].make(run, paths[name])
        return Exporters(made)
    except BaseException:
        for ex in made:
            ex.abort()
        raise


def _run(sc: Scene, n_frames: int, device, paths: dict, progress, frames_callback, overwrite, start: float) -> dict:
    built = sc.build(device)
    model, sim = built.model, built.sim
    exporters = make_exporters(sc, built, n_frames, start, paths, overwrite)
    t0 = time.perf_counter()
    with exporters:  # closed in order after the last frame; aborted (temporaries removed) if anything raises

        def on_frame(s) -> None:
            exporters.write_state(model, s.state, time=s.time)
            if frames_callback is not None:
                frames_callback(s)

        exporters.write_state(model, sim.state, time=sim.time)
        sim.run(n_frames, on_frame, progress=progress)
    wall = time.perf_counter() - t0
    x, v = sim.state.positions.numpy(), sim.state.velocities.numpy()
    return run_summary(sc, model, sim, x, v, n_frames, start, paths, wall)


def run_summary(sc: Scene, model, sim, x: np.ndarray, v: np.ndarray, n_frames: int, start, paths, wall) -> dict:
    """The summary dict of a run of ``sc`` on ``model`` advanced by ``sim`` (its clock, dt and substeps), ending at
    positions ``x`` and velocities ``v``, its outputs at ``paths``, in ``wall`` seconds."""
    written = {name: str(paths[name].absolute()) if name in paths else None for name in FORMATS}
    return dict(
        scene=sc.name,
        **written,
        override=str(paths["override"].absolute()) if "override" in paths else None,
        frames=n_frames,
        start_time_code=start,
        fps=sc.run["fps"],
        simulated_s=sim.time,
        dt=sim.dt,
        substeps=sim.substeps,
        **model.sizes(),
        pinned=int(model.pinned.sum()),
        wall_s=round(wall, 3),
        ms_per_frame=round(1e3 * wall / max(n_frames, 1), 3),
        bbox_min=x.min(axis=0).round(4).tolist(),
        bbox_max=x.max(axis=0).round(4).tolist(),
        max_speed=float(np.linalg.norm(v, axis=1).max()),
        device=str(model.device),
    )

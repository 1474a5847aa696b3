"""Running a scene: simulate it and stream its frames into a USD animation."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

from ..cloth.mesh import box_mesh, sphere_mesh
from ..cloth.mesh_io import sources_of, written_sources
from ..core.checks import count, device_of
from ..io.files import OutputFolder, inside
from .scene import Scene, SceneError, load_scene

MAX_FRAMES = 10_000_000
"""Most frames a scene run accepts."""
MAX_RESOLUTION = 8192
"""Largest n of an n x n grid override (67 M nodes)."""


def collider_geometry(sc: Scene, frames: int) -> list:
    """The colliders of the last :meth:`Scene.build` as :class:`~warpnet.io.usd_layers.ColliderGeometry` for the
    output: mesh colliders as they are (keyframes included), analytic shapes tessellated (a plane as a 4 m square
    around the origin's foot), their paths sampled at every frame."""
    from ..cloth.colliders import _paths
    from ..io.usd_layers import ColliderGeometry

    out = []
    meshes, shapes = iter(sc.last_build.get("mesh_colliders", [])), iter(sc.last_build.get("shapes", []))
    times = np.arange(frames + 1) / sc.run["fps"]
    for k, spec in enumerate(sc.colliders):  # named after their place in [[colliders]]
        if spec["type"] == "mesh":
            c = next(meshes)
            out.append(ColliderGeometry(f"{c.name}_{k}", c.points, c.triangles, c.times if c.animated else None))
            continue
        shape = next(shapes)
        kind, origin, rot, size = shape._pack()
        if kind == 0:  # plane: origin on the plane, normal along rot[:, 2]
            pts = origin + 2.0 * np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float) @ rot.T
            faces = np.array([[0, 1, 2, 3]])
        elif kind == 1:
            pts, faces = sphere_mesh(origin, size[0], 48, 24)
        elif kind == 2:
            pts, faces = box_mesh((0.0, 0.0, 0.0), size)
            pts = origin + pts @ rot.T
        else:  # capsule along the local x axis: a sphere split at its equator and pulled apart
            pts, faces = sphere_mesh((0.0, 0.0, 0.0), size[0], 48, 25)
            pts[:, 2] += np.sign(pts[:, 2]) * size[1]
            pts = origin + pts[:, [2, 0, 1]] @ rot.T
        lin, osc = _paths(type(shape).__name__, shape.path)
        moves = [p for p in (lin, osc) if p is not None]
        shift = np.array([sum((p.offset(t) for p in moves), np.zeros(3)) for t in times]) if moves else None
        out.append(
            ColliderGeometry(f"{type(shape).__name__}_{k}", pts[None], faces, None, shift, times if moves else None)
        )
    return out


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
    """Simulate ``scene`` and write its USD animation into ``out_dir``; returns a summary dict.

    ``frames_callback(sim)`` is called after every frame. ``resolution`` (n: an n x n grid; the substeps grow
    with n so that dt stays below the stability limit, which scales with the spacing) and ``frames`` override the
    scene. The USD holds frame 0 (the initial state) and every simulated frame, at time code ``start + t fps``:
    ``start`` is ``start_frame``, else [output].start_frame, else the startTimeCode of a USD mesh network's stage,
    else 0; ``fps`` is [run].fps, else that stage's timeCodesPerSecond (when authored), else 30. It is written
    under temporary names and renamed, inside a locked :class:`~warpnet.io.files.OutputFolder`, and its path must
    stay inside ``out_dir``.
    """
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
        if sc.integrator["substeps"] is not None and resolution - 1 > old:
            over["integrator.substeps"] = math.ceil(sc.integrator["substeps"] * (resolution - 1) / old)
        sc = sc.with_overrides(over)
    n_frames = sc.frames if frames is None else count("frames", frames, minimum=1, maximum=MAX_FRAMES)
    where = "device" if device is not None else f"{sc.source}: [integrator].device"
    device = device_of(device if device is not None else sc.integrator["device"], where)
    with OutputFolder(out_dir) as folder:
        paths = {}
        for key in ("usd", "override"):
            if sc.output.get(key):
                try:
                    paths[key] = inside(folder.path, sc.output[key], f"{sc.source}: [output].{key}")
                except ValueError as exc:
                    raise SceneError(str(exc)) from None
                paths[key].parent.mkdir(parents=True, exist_ok=True)
        return _run(sc, n_frames, device, paths, progress, frames_callback, overwrite, start)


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


def _run(sc: Scene, n_frames: int, device, paths: dict, progress, frames_callback, overwrite, start: float) -> dict:
    from ..io.usd import UsdExporter  # lazy: usd-core is only needed to write

    model, solver, sim = sc.build(device)
    o = sc.output
    g = np.abs(np.asarray(sc.gravity_for(sc.last_build["cloth"])))
    color = None if o["color_by"] == "none" else o["color_by"]
    cloth = sc.last_build["cloth"]
    sources, vertex_index = written_sources(cloth) if o["mesh"] else (None, None)
    shown = collider_geometry(sc, n_frames) if o["colliders"] else []
    exporter = UsdExporter(
        paths["usd"],
        topology_points=model.initial_positions,
        faces=model.faces,
        edges=model.edges,
        write_mesh=o["mesh"],
        write_curves=o["edges"],
        write_points=o["points"],
        fps=sc.run["fps"],
        up_axis="Y" if g[1] > g[2] else "Z",
        color_by=color,
        color_range=o["color_range"],
        overwrite=overwrite,
        source=sources,
        vertex_index=vertex_index,
        material=o["material"],
        colliders=shown,
        velocities=o["velocities"],
        start_time_code=start,
    )
    exporters = [exporter]
    if o["override"]:
        exporters.append(
            UsdExporter(
                paths["override"],
                topology_points=model.initial_positions,
                source=sources_of(cloth),
                vertex_index=cloth.meta["vertex_index"],
                mode="override",
                fps=sc.run["fps"],
                overwrite=overwrite,
                velocities=o["velocities"],
                start_time_code=start,
            )
        )

    def write(s) -> None:
        for ex in exporters:
            ex.write_state(model, s.state, time=s.time)

    t0 = time.perf_counter()
    try:
        write(sim)

        def on_frame(s) -> None:
            write(s)
            if frames_callback is not None:
                frames_callback(s)

        sim.run(n_frames, on_frame, progress=progress)
        for ex in exporters:  # the standalone first: if it fails, the override is not published either
            ex.close()
    except BaseException:
        for ex in exporters:
            ex.abort()
        raise
    wall = time.perf_counter() - t0
    x = sim.state.positions.numpy()
    v = sim.state.velocities.numpy()
    return dict(
        scene=sc.name,
        usd=str(exporter.path),
        override=str(exporters[1].path) if o["override"] else None,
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

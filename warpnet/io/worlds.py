"""One USD animation per world of a batched model (:class:`~warpnet.Batch`): ``<stem>_0000.usd``, ...

Each world's file holds its own nodes, edges and faces in its own numbering, as if it had been run alone, so a
renderer or a shot pipeline sees an ordinary warpnet stage per variant. The state is read from the device once per
frame and cut per world; every file is written by a :class:`~warpnet.io.usd.UsdExporter` (atomic: nothing appears
under the final names until :meth:`close`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from .usd import UsdExporter
from .usd_fields import node_fields


class WorldExporters:
    """A :class:`~warpnet.io.usd.UsdExporter` per world (or per chosen world) of ``batch``.

    Args:
        batch: the :class:`~warpnet.Batch` being simulated.
        out_dir: folder of the files ``<stem>_<world:04d><suffix>``.
        worlds: the worlds to write (default: all).
        stem, suffix: file names (suffix ".usd", ".usda" or ".usdc").
        exporter_options: passed to every :class:`~warpnet.io.usd.UsdExporter` (fps, color_by, overwrite, ...).
    """

    def __init__(
        self,
        batch,
        out_dir: str | os.PathLike,
        *,
        worlds: Sequence[int] | None = None,
        stem: str = "world",
        suffix: str = ".usd",
        **exporter_options,
    ):
        self.batch = batch
        self.worlds = list(range(batch.world_count)) if worlds is None else [int(w) for w in worlds]
        for w in self.worlds:
            batch.world_slice(w)  # IndexError naming a world out of range
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        model = batch.model
        self._color_by = exporter_options.get("color_by", "auto")
        self._state_velocities = exporter_options.get("velocities") == "state"
        self.exporters: dict[int, UsdExporter] = {}
        """The exporter of each written world."""
        try:
            for w in self.worlds:
                faces, edges = batch.world_faces[w], batch.world_edges[w]
                self.exporters[w] = UsdExporter(
                    out / f"{stem}_{w:04d}{suffix}",
                    topology_points=model.initial_positions[batch.world_slice(w)],
                    faces=faces,
                    edges=edges if len(edges) else None,
                    write_mesh=faces is not None,
                    **exporter_options,
                )
        except BaseException:
            self.abort()
            raise

    def write_state(self, state, time: float | None = None) -> None:
        """Add ``state`` (a State of ``batch.model``) as one frame of every world's file."""
        b = self.batch
        x, t = state.positions.numpy(), state.tensions.numpy()
        v = state.velocities.numpy() if self._state_velocities else None
        fields = node_fields(b.model, state, elbow_moments=self._color_by == "moment")  # as UsdExporter.write_state
        when = state.t if time is None else time
        for w, exporter in self.exporters.items():
            nodes, edges = b.world_slice(w, "node"), b.world_slice(w, "edge")
            exporter.write_frame(
                x[nodes],
                None if v is None else v[nodes],
                t[edges] if len(b.world_edges[w]) else None,
                fields["moment"][nodes] if "moment" in fields else None,
                time=when,
                node_stress=fields["stress"][nodes] if "stress" in fields else None,
            )

    def close(self) -> list[Path]:
        """Publish every file; returns their paths."""
        try:
            return [e.close() for e in self.exporters.values()]
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        """Discard every file (those already published are left)."""
        for e in self.exporters.values():
            e.abort()

    def __enter__(self) -> WorldExporters:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        (self.close if exc_type is None else self.abort)()  # publish on success, discard on an error
        return False

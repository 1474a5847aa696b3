"""Batched sweeps of a cloth scene: the variants that differ only in what a batch holds per world (their
``[material]``) run as the worlds of one batched model (:func:`~warpnet.batching.cloth_terms.batch_simulations`),
each world's outputs written as a single run writes them (docs/batching.md, "Sweeps").

:func:`plan` groups the variants by everything but their ``material`` keys (the same network, resolution, frames,
terms and time step), and cuts a group into batches of at most ``batch_size`` worlds; a variant alone in its group
runs on its own. :func:`run_group` runs one batch in a worker: it builds every variant's scene, joins them (a batch
that the worlds cannot share, e.g. different substeps, smoothing weights or sheet terms, is refused and its variants
run one by one instead), advances the batch (on the CPU cut into one part per core given, a thread each:
:class:`~warpnet.batching.groups.SimulatorGroup`) and streams each world's frames into that variant's own exporters,
made by :func:`~warpnet.scenes.run.make_exporters` from the variant's own built scene: the same files, names and
time codes as a single run, published by a rename when the run ends. On the CPU each world is bit for bit its own
run (tests/test_sweep_batch.py).
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections.abc import Sequence

import numpy as np

from .sweep_summary import jsonable, scene_digest, write_result

BATCHED_TABLES = ("material",)
"""The scene tables whose swept keys a batch holds per world (the masses, membrane law, plate rigidity, ...)."""

PROGRESS_EVERY = 0.2
"""Seconds between two progress messages of a batch."""

_progress_queue = None
"""The queue a pool worker sends its batches' progress to (set by :func:`set_progress_queue`)."""


def set_progress_queue(queue) -> None:
    """In a pool worker: where :func:`run_group` sends ``(tag, frames done, frames)`` when given a tag alone."""
    global _progress_queue
    _progress_queue = queue


def batchable(key: str) -> bool:
    """Whether a swept key may differ between the worlds of one batch."""
    return key.split(".", 1)[0] in BATCHED_TABLES


def plan(variants: Sequence, batch_size: int) -> tuple[list[list], list[tuple[object, str]]]:
    """(batches, singles) of ``variants`` (objects with ``params``): batches of 2 to ``batch_size`` variants that
    differ only in batchable keys, as equal in size as a group allows; singles as (variant, why it runs alone)."""
    groups: dict[str, list] = {}
    for v in variants:
        fixed = {k: x for k, x in v.params.items() if not batchable(k)}
        groups.setdefault(json.dumps(fixed, sort_keys=True, default=jsonable), []).append(v)
    keys = {k for v in variants for k in v.params if not batchable(k)}
    values = {k: {json.dumps(v.params.get(k), sort_keys=True, default=jsonable) for v in variants} for k in keys}
    others = sorted(k for k in keys if len(values[k]) > 1)  # the keys that set the groups apart
    batches, singles = [], []
    for members in groups.values():
        if len(members) == 1:
            why = f"no other variant of its {', '.join(others)}" if others else "the only variant"
            singles.append((members[0], why))
            continue
        k = math.ceil(len(members) / batch_size)
        sizes = [len(members) // k + (i < len(members) % k) for i in range(k)]
        starts = np.concatenate([[0], np.cumsum(sizes)])
        for a, b in zip(starts[:-1], starts[1:], strict=True):
            if b - a > 1:
                batches.append(members[a:b])
            else:
                singles.append((members[a], f"left over by batch_size = {batch_size}"))
    return batches, singles


def _parts(n: int, k: int) -> list[tuple[int, int]]:
    """``n`` worlds cut into ``k`` contiguous parts of nearly equal size: (start, stop) each."""
    edges = np.linspace(0, n, k + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


class _Progress:
    """Throttled ``(tag, done, total)`` messages to a queue."""

    def __init__(self, progress, total: int):
        queue, self.tag = progress if isinstance(progress, tuple) else (None, progress)
        self.queue = queue if queue is not None else _progress_queue
        self.total, self.last = total, 0.0

    def __call__(self, done: int) -> None:
        now = time.monotonic()
        if self.queue is None or self.tag is None or (done < self.total and now - self.last < PROGRESS_EVERY):
            return
        self.last = now
        with contextlib.suppress(Exception):  # progress is never worth failing a run for
            self.queue.put((self.tag, done, self.total))


def _world_states(b, state):
    """Each world's part of a batched ``state`` as a :class:`~warpnet.State` of host arrays in the world's own
    numbering: what the world's exporters read (positions, velocities, T, M, the sheet terms' states)."""
    import warp as wp

    from .core.state import State

    kinds = {"positions": "node", "velocities": "node", "tensions": "edge", "tension_offset": "edge"}
    kinds.update(moments="elbow", moment_offset="elbow")
    pieces = {name: b.split(getattr(state, name), kind) for name, kind in kinds.items()}
    terms = {name: b.split(arr, name) for name, arr in state.terms.items()}
    t = state.time.numpy()
    out = []
    for w in range(b.world_count):
        fields = {name: wp.array(pieces[name][w], dtype=getattr(state, name).dtype, device="cpu") for name in pieces}
        fields["terms"] = {name: wp.array(p[w], dtype=wp.vec3, device="cpu") for name, p in terms.items()}
        out.append(State(time=wp.array(t, dtype=wp.float64, device="cpu"), **fields))
    return out


def run_group(
    scene: str,
    items: Sequence[tuple[dict, str]],
    device=None,
    threads: int = 1,
    progress=None,
    path: str = "batch",
    note: str = "",
) -> dict:
    """Run the variants ``items`` ((params, output folder) each) of ``scene`` as one batch; write each variant's
    outputs and ``result.json``. Returns ``{"records": [...]}`` (one per variant, as
    :func:`~warpnet.sweep.run_variant` returns) or ``{"fallback": why}`` when the batch was refused or failed:
    nothing of it is published, and the caller runs the variants one by one; a refused batch also says which of
    its variants could share a batch (``"groups"``: lists of indices into ``items``). ``threads``: most parts (one
    thread each) on the CPU; ``progress``: a tag (or (queue, tag)) for frame counts; ``path``, ``note``: the
    records' (how the variants ran)."""
    import warp as wp

    from .batching.cloth_terms import batch_simulations
    from .batching.groups import default_parts
    from .core.checks import device_of
    from .io.files import OutputFolder
    from .scenes.run import output_paths, prepare_run, run_summary
    from .sweep import SPIN_UP, scene_and_options, scene_figures

    wp.config.quiet = True
    t0 = time.perf_counter()
    try:
        runs = [prepare_run(sc, **opts) for sc, opts in (scene_and_options(scene, p) for p, _ in items)]
        if len({(n, s) for _, n, s in runs}) > 1:
            return {"fallback": "refused: the variants' frame counts or start times differ"}
        _, n_frames, start = runs[0]
        where = "device" if device is not None else f"{runs[0][0].source}: [integrator].device"
        dev = device_of(device if device is not None else runs[0][0].integrator["device"], where)
        with contextlib.ExitStack() as folders:
            outs = [folders.enter_context(OutputFolder(out)).path for _, out in items]
            paths = [output_paths(sc, out) for (sc, _, _), out in zip(runs, outs, strict=True)]
            built = [sc.build(dev) for sc, _, _ in runs]
            cuts = _parts(len(built), max(1, min(threads, default_parts(dev, len(built)))))
            try:
                batches = [batch_simulations(built[a:b]) for a, b in cuts]
            except (ValueError, TypeError) as exc:
                return {"fallback": f"refused: {_one_line(exc)}", "groups": _classes(built, batch_simulations)}
            worlds = _simulate(runs, built, batches, cuts, paths, n_frames, start, progress)
            wall = time.perf_counter() - t0
            records = []
            for k, ((sc, _, _), (params, out)) in enumerate(zip(runs, items, strict=True)):
                sim, x, v = worlds[k]
                s = run_summary(sc, built[k].model, sim, x, v, n_frames, start, paths[k], wall)
                rec = dict(scene_sha256=scene_digest(scene, SPIN_UP), params=params, status="ok", error=None)
                rec.update(figures=scene_figures(s), wall_s=round(wall, 4), path=path, note=note)
                records.append(write_result(out, rec))
    except Exception as exc:  # e.g. a world became non-finite: the variants run alone, each with its own outcome
        return {"fallback": f"failed: {type(exc).__name__}: {_one_line(exc)}"}
    return {"records": records}


def _classes(built: list, join) -> list[list[int]]:
    """The worlds that can share a batch, as lists of indices: what the batch asks of its worlds (the substep,
    the solver, the sheet terms' kinds and scalars, the wind) are equalities, so a world joins the first class
    whose first world it batches with."""
    classes: list[list[int]] = []
    for k in range(len(built)):
        for members in classes:
            try:
                join([built[members[0]], built[k]])
            except (ValueError, TypeError):
                continue
            members.append(k)
            break
        else:
            classes.append([k])
    return classes


def _simulate(runs, built, batches, cuts, paths, n_frames, start, progress) -> list:
    """Advance the batches together, every world's frames into its own exporters; (sim, x, v) per world."""
    from .batching.groups import SimulatorGroup
    from .scenes.run import make_exporters

    exporters = []
    with contextlib.ExitStack() as publish:  # the worlds' files published when the run ends; none if it fails
        for (sc, _, _), bw, p in zip(runs, built, paths, strict=True):
            exporters.append(publish.enter_context(make_exporters(sc, bw, n_frames, start, p, overwrite=True)))
        sims = [sim for _, _, sim in batches]
        report = _Progress(progress, n_frames)

        def write(_=None) -> None:
            for (b, _, sim), (a, _) in zip(batches, cuts, strict=True):
                for w, state in enumerate(_world_states(b, sim.state)):
                    exporters[a + w].write_state(built[a + w].model, state, time=sim.time)
            report(sims[0].frame)

        write()
        runner = sims[0] if len(sims) == 1 else SimulatorGroup(sims)
        try:
            runner.run(n_frames, write)
        finally:
            if runner is not sims[0]:
                runner.close()
        out = []
        for (b, _, sim), _ in zip(batches, cuts, strict=True):
            xs, vs = b.split(sim.state.positions), b.split(sim.state.velocities)
            out += [(sim, x, v) for x, v in zip(xs, vs, strict=True)]
    return out


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__

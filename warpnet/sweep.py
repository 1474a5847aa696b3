"""Parameter sweeps: every combination of ``--set key=v1,v2,...`` values is a variant; variants of a cloth scene
that differ only in their material run together as the worlds of one batch, the others each as its own task.

``warpnet sweep SCENE --set key=v1,v2 [--set ...] [--address ...]`` (or :func:`run_sweep`). SCENE is the spin-up
beam (keys: the arguments of :func:`~warpnet.run_spin_up`, e.g. ``segments``, ``dt``, ``omega``) or a cloth scene
(keys: dotted scene keys such as ``material.stretch_stiffness`` or ``wind.velocity``, plus ``frames`` and
``resolution``). Every variant is checked before any runs; a bad key or value is an error naming it.

Batches (``batch=True``, the default; :mod:`warpnet.sweep_batch`, docs/batching.md): the variants of a cloth scene
that differ only in ``material.*`` keys are cut into batches of at most ``batch_size``, each one task advancing one
batched model on one device and writing every variant's outputs as its own run would (on the CPU bit for bit the
same). A batch the worlds cannot share (different substeps, smoothing weights or sheet terms), or one that fails,
hands its variants back to run one by one. Each variant's ``path`` (summary, result) says how it ran.

Where the variants run:

* no address: a pool of local worker processes (no cluster, nothing to set up; ``workers`` of them);
* ``address="local"``: a local Ray instance started for the sweep;
* ``address="auto"`` or ``"ray://host:port"``: an existing Ray cluster (``pip install "warpnet[distributed]"`` on
  every node; ``ray://`` also needs ``pip install "ray[client]"`` here). Each variant is a Ray task holding one GPU
  where the cluster has GPUs, one CPU otherwise.

Outputs in ``out_dir``: one folder per variant (its own CSV / PNG / USD and a ``result.json`` written when it
ends) and ``summary.csv`` / ``summary.json`` (parameters, status, key figures, wall time of every variant),
rewritten atomically as variants finish. A rerun skips the variants whose ``result.json`` says they succeeded with
the same parameters on the same scene file; a result file that is corrupt, edited, of another format or of another
scene file is not trusted (:func:`~warpnet.sweep_summary.read_result`): a warning names it and its variant runs
again. A failing variant is recorded with its error and the others go on. The workers of the process pool end
(through SIGTERM, so their outputs are cleaned up and their folders unlocked) when the sweep that started them is
gone, e.g. killed with ``kill -9``; Ray tasks end with their driver by Ray's own supervision.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import re
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .core.checks import count, device_of
from .io.files import OutputFolder
from .sweep_batch import plan
from .sweep_runners import BatchBars, Task, die_with, run_pool, run_ray  # noqa: F401 (die_with: this module's API)
from .sweep_summary import RESULT, Summary, jsonable, read_result, scene_digest, write_result
from .sweep_values import parse_assignment, parse_value  # noqa: F401 (parse_value is part of this module's API)

SPIN_UP = "spin-up-beam"
SPIN_UP_KEYS = ("network", "constants", "segments", "dt", "duration", "sample_dt", "omega", "ramp", "usd", "plot")
"""Sweepable arguments of :func:`~warpnet.run_spin_up`."""
SCENE_RUN_KEYS = ("frames", "resolution")
"""Sweepable run options of a cloth scene (besides its dotted TOML keys)."""
SCENE_FIGURES = (
    "frames",
    "simulated_s",
    "dt",
    "substeps",
    "nodes",
    "max_speed",
    "bbox_min",
    "bbox_max",
    "ms_per_frame",
    "device",
    "usd",
)
"""The key figures of a cloth variant, from :func:`~warpnet.scenes.run_scene`'s summary."""
BATCH_SIZE = 64
"""Most variants in one batch by default."""


@dataclass
class Variant:
    """One combination of the swept values."""

    index: int
    params: dict
    name: str = ""
    """Folder name: the index and the values, e.g. ``0003_segments=8_dt=0.0001``."""
    status: str = "pending"
    """"ok", "failed", "skipped" (done by an earlier run) or "pending"."""
    wall_s: float | None = None
    """Wall time of the variant's own run [s] (its worker's clock)."""
    figures: dict = field(default_factory=dict)
    """Key figures of the run (Y_min for the spin-up beam, max speed and bounding box for a cloth...)."""
    error: str | None = None
    path: str = ""
    """How it ran: "batch k" (one world of batch k) or "single"."""
    note: str = ""
    """The batch's size ("3 worlds"), or why the variant ran alone."""

    def __post_init__(self):
        if not self.name:
            self.name = variant_name(self.index, self.params)

    def record(self) -> dict:
        """Every field, as summary.json holds it."""
        return dataclasses.asdict(self)


@dataclass
class SweepResult:
    scene: str
    out_dir: Path
    variants: list[Variant]
    backend: str
    wall_s: float
    """Wall time of the whole sweep [s]."""
    backend_s: dict = field(default_factory=dict)
    """Where the sweep's own time went [s]: ``ray_start`` / ``ray_stop`` for a Ray instance the sweep started."""

    @property
    def failed(self) -> list[Variant]:
        return [v for v in self.variants if v.status == "failed"]

    def counts(self) -> dict:
        out = {}
        for v in self.variants:
            out[v.status] = out.get(v.status, 0) + 1
        return out

    def table(self) -> str:
        lines = [f"{'variant':40s} {'status':8s} {'path':20s} {'wall [s]':>9s}  figures / error"]
        for v in self.variants:
            info = v.error if v.error else ", ".join(f"{k}={_short(x)}" for k, x in v.figures.items())
            wall = f"{v.wall_s:9.2f}" if v.wall_s is not None else " " * 9
            lines.append(f"{v.name[:40]:40s} {v.status:8s} {v.path:20s} {wall}  {info}")
        c = self.counts()
        lines.append(
            f"{len(self.variants)} variants on {self.backend}: "
            + ", ".join(f"{n} {k}" for k, n in c.items())
            + f"; sweep wall {self.wall_s:.1f} s"
            + "".join(f", {k.replace('_', ' ')} {v:.1f} s" for k, v in self.backend_s.items())
            + f"; summary in {self.out_dir / 'summary.csv'}"
        )
        ran = [v for v in self.variants if v.status != "skipped"]
        batches = {v.path for v in ran if v.path.startswith("batch")}
        alone = [v.note for v in ran if v.path == "single"]
        if ran:
            lines.append(f"{len(ran) - len(alone)} variants ran in {len(batches)} batches, {len(alone)} alone")
        lines += [f"  alone ({alone.count(w)}): {w}" for w in dict.fromkeys(alone)]
        return "\n".join(lines)


# -- the variants ------------------------------------------------------------------------------------------------
def expand(sets: dict[str, Sequence] | Sequence[str]) -> list[Variant]:
    """Every combination of the swept values (the first key varies slowest), as numbered variants."""
    if not isinstance(sets, dict):
        pairs = [parse_assignment(s) for s in sets]
        keys = [k for k, _ in pairs]
        dup = next((k for k in keys if keys.count(k) > 1), None)
        if dup:
            raise ValueError(f"--set {dup}: given twice; list all its values in one --set")
        sets = dict(pairs)
    if not sets:
        raise ValueError("a sweep needs at least one --set KEY=V1,V2,...")
    keys = list(sets)
    for k in keys:
        seen = [_key(x) for x in sets[k]]
        dup = next((x for x in sets[k] if seen.count(_key(x)) > 1), None)
        if dup is not None:
            raise ValueError(f"--set {k}: the value {dup!r} is given twice")
    combos = itertools.product(*(list(sets[k]) for k in keys))
    return [Variant(k, dict(zip(keys, c, strict=True))) for k, c in enumerate(combos)]


def variant_name(index: int, params: dict) -> str:
    """``0003_key=value_...``: readable, safe as a folder name on every system, at most ~100 characters."""
    body = "_".join(f"{k}={_short(v)}" for k, v in params.items())
    body = re.sub(r"[^A-Za-z0-9._=+-]+", "-", body)[:90].strip("-_")
    return f"{index:04d}_{body}" if body else f"{index:04d}"


def check_variants(scene: str, variants: Sequence[Variant]) -> None:
    """Raise ``ValueError`` naming the key and value of the first variant that cannot run (before any runs)."""
    for v in variants:
        try:
            if scene == SPIN_UP:
                from .beams.spinup import spin_up_settings

                bad = sorted(set(v.params) - set(SPIN_UP_KEYS))
                if bad:
                    raise ValueError(f"unknown key {bad[0]!r} for {SPIN_UP} (sweepable: {', '.join(SPIN_UP_KEYS)})")
                spin_up_settings(**v.params)  # every value checked as run_spin_up will, nothing run
            else:
                from .scenes.run import prepare_run

                sc, options = scene_and_options(scene, v.params)
                if "resolution" in v.params and sc.network["builder"] != "grid":
                    raise ValueError("resolution: only for a grid network")
                prepare_run(sc, **options)  # the run's own checks of its overrides, nothing run
        except ValueError as exc:
            raise ValueError(f"sweep variant {v.name}: {exc}") from None


def scene_and_options(scene: str, params: dict):
    """(the variant's checked Scene, its run options ``frames`` / ``resolution``) for cloth scene ``scene``."""
    from . import scenes

    overrides = {k: v for k, v in params.items() if k not in SCENE_RUN_KEYS}
    path = Path(scene)
    if path.suffix == ".toml" or path.exists():
        sc = scenes.load_scene(path, overrides)
    else:
        sc = scenes.builtin_scene(scene, overrides)
    for key in SCENE_RUN_KEYS:
        v = params.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise ValueError(f"{key} = {v!r}: expected a positive integer")
    return sc, {k: params[k] for k in SCENE_RUN_KEYS if k in params}


# -- one variant (runs in a worker) ------------------------------------------------------------------------------
def run_variant(
    scene: str, params: dict, out_dir: str, device: str | None = None, path: str = "single", note: str = ""
) -> dict:
    """Run one variant into ``out_dir`` and write its ``result.json``; never raises for a failing run: the
    returned record says ``status="failed"`` and holds the error. ``path``, ``note``: how it ran, as recorded."""
    import warp as wp

    wp.config.quiet = True
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    record = dict(scene_sha256=scene_digest(scene, SPIN_UP), params=params, status="ok", figures={}, error=None)
    try:
        record["figures"] = _run(scene, params, out, device)
    except Exception as exc:  # a failing variant is reported, the sweep goes on
        record["status"] = "failed"
        record["error"] = f"{type(exc).__name__}: {exc}"
        record["traceback"] = traceback.format_exc(limit=8)
    record["wall_s"] = round(time.perf_counter() - t0, 4)
    record.update(path=path, note=note)
    return write_result(out, record)


def _run(scene: str, params: dict, out: Path, device) -> dict:
    if scene == SPIN_UP:
        from .beams.spinup import run_spin_up

        r = run_spin_up(**params, device=device, out_dir=out, overwrite=True, progress=False)
        figures = dict(
            y_min=r.y_min,
            t_min=r.t_min,
            dt=r.dt,
            substeps=r.substeps,
            substeps_per_s=round(r.substeps / r.wall),
            device=r.device,
        )
        try:
            figures["y_min_rel_err"] = r.compare()["y_min_rel_err"]
        except FileNotFoundError:
            pass
        return figures
    from .scenes import run_scene

    sc, options = scene_and_options(scene, params)
    return scene_figures(run_scene(sc, out, device=device, progress=False, overwrite=True, **options))


def scene_figures(summary: dict) -> dict:
    """The key figures (:data:`SCENE_FIGURES`) of a cloth scene run's summary."""
    return {k: summary[k] for k in SCENE_FIGURES if k in summary}


# -- the sweep ---------------------------------------------------------------------------------------------------
def run_sweep(
    scene: str,
    sets: dict[str, Sequence] | Sequence[str],
    out_dir: str | os.PathLike = "sweep",
    *,
    address: str | None = None,
    workers: int | None = None,
    device: str | None = None,
    progress: bool = True,
    on_variant: Callable[[Variant], None] | None = None,
    batch: bool = True,
    batch_size: int = BATCH_SIZE,
) -> SweepResult:
    """Run every variant of ``sets`` (``{"key": [v1, v2]}`` or ``["key=v1,v2", ...]``) of ``scene`` (module
    docstring). ``device`` pins every variant to a Warp device (default: a GPU per Ray task where the cluster has
    GPUs, Warp's default device in a process pool). ``on_variant(v)`` is called as each variant finishes.
    ``batch``: run the variants of a cloth scene that differ only in their material as batches of at most
    ``batch_size`` worlds (module docstring); False runs every variant on its own."""
    t0 = time.perf_counter()
    batch_size = count("batch_size", batch_size, minimum=1)
    variants = expand(sets)
    check_variants(scene, variants)
    if device is not None and address in (None, "local"):  # the workers run here: refuse a device it lacks now
        device_of(device)
    out = Path(out_dir)
    with OutputFolder(out):  # one sweep at a time in a folder; stale temporaries of a killed one are removed
        todo = _todo(out, scene, variants)
        tasks = _tasks(scene, todo, batch, batch_size)
        return _sweep_into(out, scene, variants, tasks, address, workers, device, progress, on_variant, t0)


def _todo(out: Path, scene: str, variants: list[Variant]) -> list[Variant]:
    """The variants still to run; those an earlier sweep finished marked skipped, with its figures."""
    # Finished variants are found by their parameters, whatever folder an earlier sweep gave them (adding a value
    # to a --set renumbers the variants).
    earlier, untrusted = {}, {}
    digest = scene_digest(scene, SPIN_UP)
    for path in sorted(out.glob(f"*/{RESULT}")):
        rec, why = read_result(path, digest)
        if rec is not None:
            earlier.setdefault(_key(rec["params"]), (path.parent.name, rec))
        else:
            untrusted[path.parent.name] = why
    todo = []
    for v in variants:
        name, done = earlier.get(_key(v.params), (None, None))
        if done is not None and done["status"] == "ok":
            v.name, v.status, v.wall_s, v.figures = name, "skipped", done["wall_s"], done["figures"]
            v.path, v.note = str(done.get("path") or "single"), str(done.get("note") or "")
            continue
        if name is not None:
            v.name = name  # a failed or interrupted variant runs again in its own folder
        elif v.name in untrusted:  # its own folder, with a result that cannot be trusted: run it again there
            warnings.warn(
                f"sweep: {out / v.name / RESULT}: not trusted ({untrusted.pop(v.name)}); variant {v.name} runs again",
                stacklevel=3,
            )
        else:
            base, k = v.name, 1
            while (out / v.name / RESULT).exists():  # another variant's results: never overwrite them
                k += 1
                v.name = f"{base}-{k}"
        todo.append(v)
    for name, why in untrusted.items():  # folders of no variant of this sweep: left as they are
        warnings.warn(f"sweep: {out / name / RESULT}: not trusted ({why}); ignored", stacklevel=3)
    return todo


def _tasks(scene: str, todo: list[Variant], batch: bool, batch_size: int) -> list[Task]:
    """The variants to run as tasks: batches where they can be (module docstring), single variants otherwise."""
    if scene == SPIN_UP or not batch:
        why = "the spin-up beam is not batched" if scene == SPIN_UP else "batching off"
        singles, batches = [(v, why) for v in todo], []
    else:
        batches, singles = plan(todo, batch_size)
    tasks = [_batch_task(members, k) for k, members in enumerate(batches)]
    return tasks + [_single_task(v, why) for v, why in singles]


def _batch_task(members: list[Variant], k: int, split: str = "") -> Task:
    t = Task(members, batch=k, note=f"{len(members)} worlds" + (f"; split from {split}" if split else ""))
    for v in members:
        v.path, v.note = t.path, t.note
    return t


def _single_task(v: Variant, why: str) -> Task:
    v.path, v.note = "single", why
    return Task([v], note=why)


def _sweep_into(out: Path, scene, variants, tasks, address, workers, device, progress, on_variant, t0) -> SweepResult:
    backend = "process pool" if address is None else f"Ray ({address})"
    summary = Summary(out, scene, variants, backend)
    summary.write()
    bar = batch_bars = None
    if progress and tasks:
        from tqdm import tqdm

        bar = tqdm(total=sum(len(t.variants) for t in tasks), desc="sweep", unit="variant", dynamic_ncols=True)
        batch_bars = BatchBars()

    def finished(v: Variant, rec: dict) -> None:
        v.status, v.wall_s = rec.get("status", "failed"), rec.get("wall_s")
        v.figures, v.error = rec.get("figures") or {}, rec.get("error")
        summary.write()
        if bar is not None:
            if v.status == "failed":
                bar.write(f"sweep: variant {v.name} failed: {v.error}")
            bar.update(1)
            bar.set_postfix(failed=sum(x.status == "failed" for x in variants))
        if on_variant is not None:
            on_variant(v)

    batches = [sum(t.batch is not None for t in tasks)]  # the next batch's number

    def done(task: Task, result: dict) -> list[Task]:
        if task.batch is None:
            finished(task.variants[0], result if "lost" not in result else dict(status="failed", error=result["lost"]))
            return []
        if batch_bars is not None:
            batch_bars.close(task.path)
        if "records" in result:
            for v, rec in zip(task.variants, result["records"], strict=True):
                finished(v, rec)
            return []
        if "lost" in result:  # the worker died: the batch's variants failed with it
            for v in task.variants:
                finished(v, dict(status="failed", error=result["lost"]))
            return []
        # refused or failed as a batch: the variants that can share one as new batches, the others alone
        groups = [g for g in result.get("groups") or [] if len(g) > 1]
        if len(groups) == 1 and len(groups[0]) == len(task.variants):
            groups = []  # the batch was refused for what every pair of its worlds shares: none batches
        why = f"{task.path} {result['fallback']}"
        again = []
        for g in groups:
            again.append(_batch_task([task.variants[k] for k in g], batches[0], why))
            batches[0] += 1
        grouped = {k for g in groups for k in g}
        again += [_single_task(v, why) for k, v in enumerate(task.variants) if k not in grouped]
        if bar is not None:
            alone = len(task.variants) - len(grouped)
            how = [f"{len(groups)} smaller batches"] * bool(groups) + [f"{alone} alone"] * bool(alone)
            bar.write(f"sweep: {why}; its variants run as {' and '.join(how)}")
        summary.write()
        return again

    spent = {}
    try:
        if tasks:
            runner = run_pool if address is None else run_ray
            kw = dict(address=address, workers=workers, device=device, spent=spent, bars=batch_bars)
            runner(scene, tasks, out, done, **kw)
    finally:
        if bar is not None:
            bar.close()
    result = SweepResult(scene, out, variants, backend, time.perf_counter() - t0, spent)
    summary.write(result.wall_s, spent)
    return result


# -- bookkeeping -------------------------------------------------------------------------------------------------
def _key(params) -> str:
    return json.dumps(params, sort_keys=True, default=jsonable)


def _short(x) -> str:
    if isinstance(x, float):
        return f"{x:.6g}"
    if isinstance(x, (list, tuple)):
        return "[" + ",".join(_short(c) for c in x) + "]"
    return str(x)

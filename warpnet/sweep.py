"""Parameter sweeps: every combination of ``--set key=v1,v2,...`` values is a variant, run as its own task.

``warpnet sweep SCENE --set key=v1,v2 [--set ...] [--address ...]`` (or :func:`run_sweep`). SCENE is the spin-up
beam (keys: the arguments of :func:`~warpnet.run_spin_up`, e.g. ``segments``, ``dt``, ``omega``) or a cloth scene
(keys: dotted scene keys such as ``material.stretch_stiffness`` or ``wind.velocity``, plus ``frames`` and
``resolution``). Every variant is checked before any runs; a bad key or value is an error naming it.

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
import signal
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .core.checks import device_of
from .io.files import OutputFolder, write_text
from .sweep_summary import RESULT, Summary, jsonable, read_result, scene_digest, seal
from .sweep_values import parse_assignment, parse_value  # noqa: F401 (parse_value is part of this module's API)

SPIN_UP = "spin-up-beam"
SPIN_UP_KEYS = ("network", "constants", "segments", "dt", "duration", "sample_dt", "omega", "ramp", "usd", "plot")
"""Sweepable arguments of :func:`~warpnet.run_spin_up`."""
SCENE_RUN_KEYS = ("frames", "resolution")
"""Sweepable run options of a cloth scene (besides its dotted TOML keys)."""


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
        lines = [f"{'variant':40s} {'status':8s} {'wall [s]':>9s}  figures / error"]
        for v in self.variants:
            info = v.error if v.error else ", ".join(f"{k}={_short(x)}" for k, x in v.figures.items())
            wall = f"{v.wall_s:9.2f}" if v.wall_s is not None else " " * 9
            lines.append(f"{v.name[:40]:40s} {v.status:8s} {wall}  {info}")
        c = self.counts()
        lines.append(
            f"{len(self.variants)} variants on {self.backend}: "
            + ", ".join(f"{n} {k}" for k, n in c.items())
            + f"; sweep wall {self.wall_s:.1f} s"
            + "".join(f", {k.replace('_', ' ')} {v:.1f} s" for k, v in self.backend_s.items())
            + f"; summary in {self.out_dir / 'summary.csv'}"
        )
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
                sc, _ = _scene_and_options(scene, v.params)
                if "resolution" in v.params and sc.network["builder"] != "grid":
                    raise ValueError("resolution: only for a grid network")
        except ValueError as exc:
            raise ValueError(f"sweep variant {v.name}: {exc}") from None


def _scene_and_options(scene: str, params: dict):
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
def run_variant(scene: str, params: dict, out_dir: str, device: str | None = None) -> dict:
    """Run one variant into ``out_dir`` and write its ``result.json``; never raises for a failing run: the
    returned record says ``status="failed"`` and holds the error."""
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
    record["host"] = os.uname().nodename if hasattr(os, "uname") else ""
    write_text(out / RESULT, seal(record), overwrite=True)
    return record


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

    sc, options = _scene_and_options(scene, params)
    s = run_scene(sc, out, device=device, progress=False, overwrite=True, **options)
    keep = (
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
    return {k: s[k] for k in keep if k in s}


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
) -> SweepResult:
    """Run every variant of ``sets`` (``{"key": [v1, v2]}`` or ``["key=v1,v2", ...]``) of ``scene`` (module
    docstring). ``device`` pins every variant to a Warp device (default: a GPU per Ray task where the cluster has
    GPUs, Warp's default device in a process pool). ``on_variant(v)`` is called as each variant finishes."""
    t0 = time.perf_counter()
    variants = expand(sets)
    check_variants(scene, variants)
    if device is not None and address in (None, "local"):  # the workers run here: refuse a device it lacks now
        device_of(device)
    out = Path(out_dir)
    with OutputFolder(out):  # one sweep at a time in a folder; stale temporaries of a killed one are removed
        return _sweep_into(out, scene, variants, address, workers, device, progress, on_variant, t0)


def _sweep_into(out: Path, scene, variants, address, workers, device, progress, on_variant, t0) -> SweepResult:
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
    backend = "process pool" if address is None else f"Ray ({address})"
    summary = Summary(out, scene, variants, backend)
    summary.write()
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="sweep", unit="variant", dynamic_ncols=True)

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

    spent = {}
    try:
        if todo:
            runner = _run_pool if address is None else _run_ray
            runner(scene, todo, out, finished, address=address, workers=workers, device=device, spent=spent)
    finally:
        if bar is not None:
            bar.close()
    result = SweepResult(scene, out, variants, backend, time.perf_counter() - t0, spent)
    summary.write(result.wall_s, spent)
    return result


def _run_pool(scene, todo, out, finished, *, address, workers, device, spent) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    n = max(1, min(len(todo), workers or os.cpu_count() or 1))
    # spawn: a fresh interpreter per worker (a forked Warp or CUDA context is not safe to use)
    pool = ProcessPoolExecutor(
        max_workers=n, mp_context=mp.get_context("spawn"), initializer=die_with, initargs=(os.getpid(),)
    )
    with pool:
        futures = {pool.submit(run_variant, scene, v.params, str(out / v.name), device): v for v in todo}
        for fut in as_completed(futures):
            v = futures[fut]
            try:
                rec = fut.result()
            except Exception as exc:  # the worker died (out of memory, a crash in native code)
                rec = dict(status="failed", error=f"worker lost: {type(exc).__name__}: {exc}")
            finished(v, rec)


def die_with(parent: int, poll: float = 0.2) -> None:
    """In a worker process: end it when its parent ``parent`` is gone (a sweep killed with ``kill -9`` cannot stop
    its pool): SIGTERM first, which a variant's :class:`~warpnet.io.files.OutputFolder` turns into a clean exit
    (temporaries removed, folder unlocked), then ``os._exit`` after 30 s if that did not end it."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30.0)
        os._exit(128 + signal.SIGTERM)

    threading.Thread(target=watch, name="warpnet-die-with-parent", daemon=True).start()


def _run_ray(scene, todo, out, finished, *, address, workers, device, spent) -> None:
    try:
        import ray
    except ModuleNotFoundError:
        raise ModuleNotFoundError(
            f'--address {address}: Ray is not installed; pip install "warpnet[distributed]"'
            " (or leave out --address for a local process pool)"
        ) from None
    started = not ray.is_initialized()
    if started:
        t0 = time.perf_counter()
        if address == "local":
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
        spent["ray_start"] = round(time.perf_counter() - t0, 3)
    try:
        gpus = ray.cluster_resources().get("GPU", 0) > 0 and device in (None, "cuda", "cuda:0")
        task = ray.remote(run_variant).options(num_cpus=1, num_gpus=1 if gpus else 0, max_retries=0)
        dev = "cuda:0" if gpus else (device or "cpu")  # Ray makes the task's own GPU the visible cuda:0
        pending = {task.remote(scene, v.params, str((out / v.name).resolve()), dev): v for v in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            v = pending.pop(ready[0])
            try:
                rec = ray.get(ready[0])
            except Exception as exc:  # the task's worker died, or the cluster lost it
                rec = dict(status="failed", error=f"Ray task lost: {type(exc).__name__}: {exc}")
            finished(v, rec)
    finally:
        if started:
            t0 = time.perf_counter()
            ray.shutdown()
            spent["ray_stop"] = round(time.perf_counter() - t0, 3)


# -- bookkeeping -------------------------------------------------------------------------------------------------
def _key(params) -> str:
    return json.dumps(params, sort_keys=True, default=jsonable)


def _short(x) -> str:
    if isinstance(x, float):
        return f"{x:.6g}"
    if isinstance(x, (list, tuple)):
        return "[" + ",".join(_short(c) for c in x) + "]"
    return str(x)

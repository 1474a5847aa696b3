"""Where a sweep's tasks run (:mod:`warpnet.sweep`): a pool of local worker processes or Ray tasks. A task is one
variant (:func:`~warpnet.sweep.run_variant`) or one batch of variants (:func:`~warpnet.sweep_batch.run_group`); a
finished task may hand back new ones (a refused batch's variants, one by one), which are submitted at once.
A batch's frame counts come back through a queue and show as a progress bar per batch (:class:`BatchBars`)."""

from __future__ import annotations

import os
import queue as queues
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass
class Task:
    """One unit of work: a single variant, or a batch of them."""

    variants: list
    """The :class:`~warpnet.sweep.Variant` objects it runs."""
    batch: int | None = None
    """The batch's number, None for a single variant."""
    note: str = ""
    """A batch's size ("3 worlds"), or why a single variant runs alone."""
    threads: int = field(default=1, compare=False)
    """Most CPU threads a batch may take (its parts, :class:`~warpnet.batching.groups.SimulatorGroup`)."""

    @property
    def path(self) -> str:
        """How its variants run, as the summary's ``path`` says: "single" or "batch k"."""
        return "single" if self.batch is None else f"batch {self.batch}"


Done = Callable[[Task, dict], list]
"""``done(task, result) -> [new tasks]``: ``result`` is a variant's record, a batch's ``{"records": ...}`` or
``{"fallback": why, "groups": [[k, ...], ...]}``, or ``{"lost": why}`` when the worker died."""


def _call(scene: str, task: Task, out, device, progress) -> tuple:
    from .sweep import run_variant
    from .sweep_batch import run_group

    if task.batch is None:
        v = task.variants[0]
        return run_variant, (scene, v.params, str(out / v.name), device, task.path, task.note)
    items = [(v.params, str(out / v.name)) for v in task.variants]
    return run_group, (scene, items, device, task.threads, progress, task.path, task.note)


def _worker_init(parent: int, progress_queue) -> None:
    from .sweep_batch import set_progress_queue

    die_with(parent)
    set_progress_queue(progress_queue)


def run_pool(scene, tasks, out, done: Done, *, address, workers, device, spent, bars) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from .batching.groups import cpu_threads

    n = max(1, min(sum(len(t.variants) for t in tasks), workers or os.cpu_count() or 1))
    for t in tasks:  # a batch takes the cores that the tasks running beside it leave
        t.threads = max(1, cpu_threads() // min(len(tasks), n))
    # spawn: a fresh interpreter per worker (a forked Warp or CUDA context is not safe to use)
    ctx = mp.get_context("spawn")
    q = ctx.Queue() if bars is not None and any(t.batch is not None for t in tasks) else None
    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(), q))
    try:
        if q is not None:
            bars.listen(q)
        with pool:
            pending = {}

            def submit(task: Task) -> None:
                fn, args = _call(scene, task, out, device, task.path)
                pending[pool.submit(fn, *args)] = task

            for t in tasks:
                submit(t)
            while pending:
                ready, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                for fut in ready:
                    task = pending.pop(fut)
                    try:
                        result = fut.result()
                    except Exception as exc:  # the worker died (out of memory, a crash in native code)
                        result = {"lost": f"worker lost: {type(exc).__name__}: {exc}"}
                    more = done(task, result)
                    for t in more:
                        t.threads = max(1, cpu_threads() // min(len(pending) + len(more), n))
                        submit(t)
    finally:
        if bars is not None:
            bars.stop()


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


def run_ray(scene, tasks, out, done: Done, *, address, workers, device, spent, bars) -> None:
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
    q = None
    try:
        gpus = ray.cluster_resources().get("GPU", 0) > 0 and device in (None, "cuda", "cuda:0")
        dev = "cuda:0" if gpus else (device or "cpu")  # Ray makes the task's own GPU the visible cuda:0
        if bars is not None and any(t.batch is not None for t in tasks):
            from ray.util.queue import Queue

            q = Queue()
            bars.listen(q)
        pending = {}

        def submit(task: Task) -> None:
            from .sweep import run_variant
            from .sweep_batch import run_group

            fn = run_variant if task.batch is None else run_group
            remote = ray.remote(fn).options(num_cpus=1, num_gpus=1 if gpus else 0, max_retries=0)
            _, args = _call(scene, task, out.resolve(), dev, None if q is None else (q, task.path))
            pending[remote.remote(*args)] = task

        for t in tasks:
            submit(t)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            task = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except Exception as exc:  # the task's worker died, or the cluster lost it
                result = {"lost": f"Ray task lost: {type(exc).__name__}: {exc}"}
            for t in done(task, result):
                submit(t)
    finally:
        if bars is not None:
            bars.stop()
        if q is not None:
            q.shutdown()
        if started:
            t0 = time.perf_counter()
            ray.shutdown()
            spent["ray_stop"] = round(time.perf_counter() - t0, 3)


class BatchBars:
    """A tqdm bar of frames per running batch, fed by ``(tag, done, total)`` messages from the workers."""

    def __init__(self):
        self._bars: dict = {}
        self._ended: set = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None

    def listen(self, q) -> None:
        """Read ``q`` on a thread until :meth:`stop`."""
        self._thread = threading.Thread(target=self._drain, args=(q,), name="warpnet-sweep-bars", daemon=True)
        self._thread.start()

    def _drain(self, q) -> None:
        while not self._stop.is_set():
            try:
                tag, n, total = q.get(timeout=0.2)
            except (queues.Empty, EOFError, OSError):
                continue
            except Exception:  # ray.util.queue.Empty, or the queue gone with its actor
                if self._stop.is_set():
                    return
                continue
            self.update(tag, n, total)

    def update(self, tag: str, n: int, total: int) -> None:
        from tqdm import tqdm

        with self._lock:
            bar = self._bars.get(tag)
            if tag in self._ended:  # a message that came after its batch's result
                return
            if bar is None:
                bar = self._bars[tag] = tqdm(total=total, desc=tag, unit="frame", leave=False, dynamic_ncols=True)
            bar.update(n - bar.n)

    def close(self, tag: str) -> None:
        """The batch ``tag`` ended: remove its bar."""
        with self._lock:
            self._ended.add(tag)
            bar = self._bars.pop(tag, None)
            if bar is not None:
                bar.close()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for tag in list(self._bars):
            self.close(tag)

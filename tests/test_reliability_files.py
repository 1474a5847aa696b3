"""Output commits under fault injection: a writer killed at every step of a commit leaves the old result or the new
one whole, and the next run into the folder keeps it (recovery removes only what nothing reads); stale locks and
what a killed commit of an older layout had moved aside.

A kill is emulated in-process: every call that changes the file system (``os.rename``, ``replace``, ``link``,
``unlink``, ``rmdir``, ``mkdir``) is a step, and from step k on each such call raises :class:`Killed` without
touching the disk, so the cleanup handlers of the writer cannot run either (as after SIGKILL). The writer's
temporaries carry the process id of a process that has exited, so that the next run sees them as a dead run's.
``tests/hostile_files.py`` has the same case with a real SIGKILL in a child process.
"""

import contextlib
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from warpnet.io import files
from warpnet.io.usd import UsdExporter, read_points

MUTATING = ("rename", "replace", "link", "unlink", "remove", "rmdir", "mkdir")
X0 = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
FACES = np.array([[0, 1, 2], [0, 2, 3]])


class Killed(BaseException):
    """The writer died at this step (not an Exception: no handler of the writer takes it)."""


def dead_pid() -> int:
    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


@contextlib.contextmanager
def dies_at(step: int | None):
    """Count the file-system changes; the ``step``-th (1-based) and every later one raise :class:`Killed`."""
    real = {n: getattr(os, n) for n in MUTATING}
    taken: list[str] = []
    dead = [False]

    def wrap(name):
        def call(*args, **kwargs):
            if dead[0] or (step is not None and len(taken) + 1 >= step):
                dead[0] = True
                raise Killed(name)
            taken.append(name)
            return real[name](*args, **kwargs)

        return call

    for n in MUTATING:
        setattr(os, n, wrap(n))
    try:
        yield taken
    finally:
        for n, f in real.items():
            setattr(os, n, f)


def frames(shift: float, n: int = 5) -> np.ndarray:
    return np.stack([X0 + shift + 0.01 * k for k in range(n)])


def export(path: Path, xs: np.ndarray, *, overwrite: bool, pid: int | None = None, step: int | None = None):
    """Write ``xs`` to ``path`` in chunks of 2 frames; with ``pid`` as that process, killed at ``step`` of close()."""
    real_getpid = os.getpid
    if pid is not None:
        os.getpid = lambda: pid
    try:
        ex = UsdExporter(path, topology_points=X0, faces=FACES, color_by=None, chunk_frames=2, overwrite=overwrite)
    finally:
        os.getpid = real_getpid
    for x in xs:
        ex.write_frame(x)
    with dies_at(step) as taken:
        try:
            ex.close()
        except Killed:
            ex._finalizer.detach()  # a killed process runs no finalizer either
            return None
    return len(taken)


def result(path: Path):
    """The frames a reader sees at ``path`` (None if there is no top file)."""
    if not path.exists():
        return None
    try:
        return read_points(path).astype(np.float64)
    except ValueError as exc:  # e.g. a top file whose clips are gone: no samples to stack
        return f"unreadable: {exc}"


def whole(got, *candidates) -> bool:
    """``got`` is exactly one of ``candidates`` (None: no result), every frame of it."""
    for c in candidates:
        if c is None and got is None:
            return True
        if c is not None and isinstance(got, np.ndarray) and got.shape == c.shape and np.allclose(got, c, atol=1e-6):
            return True
    return False


def next_run(folder: Path) -> list[str]:
    """What the next run into ``folder`` does first: take the folder and clean it. Returns its warnings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with files.OutputFolder(folder, signals=False):
            pass
    return [str(w.message) for w in caught]


@pytest.mark.parametrize("scenario", ["overwrite an existing result", "first write into an empty folder"])
def test_usd_writer_killed_at_every_commit_step_leaves_old_or_new_whole(tmp_path, scenario):
    old, new, later = frames(0.0), frames(1.0, 6), frames(2.0, 3)
    replace = scenario.startswith("overwrite")
    pid = dead_pid()
    steps = None
    k = 1
    while True:
        folder = tmp_path / f"k{k}"
        folder.mkdir()
        target = folder / "cloth.usda"
        if replace:
            export(target, old, overwrite=False)
        n = export(target, new, overwrite=replace, pid=pid, step=k)
        before = result(target)
        assert whole(before, old if replace else None, new), (scenario, k)
        if n is not None:  # the commit finished without reaching step k: every step has been tried
            steps = n
            assert whole(before, new)
        next_run(folder)  # recovery: removes the dead writer's temporaries
        assert whole(result(target), before), (scenario, k)  # ... and keeps what a reader saw
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a clip folder of a run killed before it published: removed, reported
            if before is None:  # nothing was published: a run without overwrite goes ahead
                export(target, later, overwrite=False)
            else:
                with pytest.raises(FileExistsError):
                    export(target, later, overwrite=False)
                export(target, later, overwrite=True)
        assert whole(result(target), later)
        assert sorted(p.name for p in folder.iterdir()) == ["cloth.usda", "cloth.usda.clips"], (scenario, k)
        assert len(list((folder / "cloth.usda.clips").iterdir())) == 1  # one clip generation: nothing left over
        if steps is not None:
            break
        k += 1
    assert steps >= 3 and k == steps + 1  # the generation's move, the top file's rename, the old clips' removal


@pytest.mark.parametrize("overwrite", [False, True])
def test_atomic_write_killed_at_every_step_leaves_old_or_new_whole(tmp_path, overwrite):
    old, new = "old" * 1000, "new" * 1000
    k = 1
    while True:
        target = tmp_path / f"k{k}" / "a.json"
        target.parent.mkdir()
        if overwrite:
            files.write_text(target, old)
        with dies_at(k) as taken:
            try:
                files.write_text(target, new, overwrite=overwrite)
                done = len(taken)
            except Killed:
                done = None
        assert (target.read_text() if target.exists() else None) in (old if overwrite else None, new), k
        next_run(target.parent)  # the temporary of a killed write (this process: alive) is reported, not removed
        assert (target.read_text() if target.exists() else None) in (old if overwrite else None, new), k
        if done is not None:
            assert target.read_text() == new
            break
        k += 1
    assert k >= 2  # a kill at the rename itself and after it


def test_legacy_moved_aside_clips_are_restored_when_the_commit_did_not_finish(tmp_path):
    """A commit of the older layout moved the old clip folder aside under ``.old-<tag>`` before renaming the new
    one into place: killed before its top file's rename, the old clips are put back; after it, they are dropped."""
    pid = dead_pid()
    tag = f"{pid}-0123abcd"
    unfinished, finished = tmp_path / "u", tmp_path / "f"
    for folder in (unfinished, finished):
        (folder / "x.usda.clips").mkdir(parents=True)
        (folder / "x.usda.clips" / "chunk_0000.usdc").write_text("new")
        (folder / f".x.usda.clips.old-{tag}").mkdir()
        (folder / f".x.usda.clips.old-{tag}" / "chunk_0000.usdc").write_text("old")
        (folder / "x.usda").write_text("top")
    (unfinished / f".x.tmp-{tag}.usda").write_text("new top, never renamed")
    messages = next_run(unfinished)
    assert (unfinished / "x.usda.clips" / "chunk_0000.usdc").read_text() == "old"
    assert any("restored x.usda.clips" in m for m in messages)
    next_run(finished)
    assert (finished / "x.usda.clips" / "chunk_0000.usdc").read_text() == "new"
    for folder in (unfinished, finished):
        assert sorted(p.name for p in folder.iterdir()) == ["x.usda", "x.usda.clips"]


def test_stale_lock_of_a_dead_run_is_taken_over_without_flock(tmp_path, monkeypatch):
    """Where ``flock`` is missing the lock is an exclusive create: a lock file naming a dead process is stale."""
    monkeypatch.setattr(files, "fcntl", None)
    (tmp_path / files.LOCK_NAME).write_text(f"{dead_pid()}\n")
    with pytest.warns(UserWarning, match=r"removed the lock of a run that is no longer running \(pid \d+\)"):
        with files.OutputFolder(tmp_path, signals=False):
            assert (tmp_path / files.LOCK_NAME).read_text().strip() == str(os.getpid())
    (tmp_path / files.LOCK_NAME).write_text(f"{os.getppid()}\n")  # a live holder: busy
    with pytest.raises(files.OutputFolderBusy, match=rf"in use by another warpnet run \(pid {os.getppid()}\)"):
        files.OutputFolder(tmp_path, signals=False).__enter__()


def test_lock_held_by_a_process_that_outlived_its_run_is_named_as_such(tmp_path):
    """``flock`` held through a descriptor inherited by a child, while the run that took it (the pid in the file)
    is gone: the message says so instead of naming the dead run as if it were busy."""
    lock = tmp_path / files.LOCK_NAME
    code = (
        "import fcntl, os, sys, time\nfd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
        "fcntl.flock(fd, fcntl.LOCK_EX)\nprint('held', flush=True)\ntime.sleep(30)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code, str(lock)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        lock.write_text(f"{dead_pid()}\n")
        with pytest.raises(files.OutputFolderBusy, match=r"inherited the lock of warpnet run pid \d+, which is no"):
            files.OutputFolder(tmp_path, signals=False).__enter__()
    finally:
        holder.kill()
        holder.wait()

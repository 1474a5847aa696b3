"""Hostile output folders, locks and signals, and mesh and USD files."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from hostile_core import ENV, FILE, PY, ROOT, Cli, E, Err, Ok, V, X, add, cli, from_mesh, scene_file, usda, write

FILES_PY = ROOT / "warpnet" / "io" / "files.py"

# -- files, locks and signals -------------------------------------------------------------------------------------
G = "output files, locks and signals"


def _files():
    from warpnet.io import files

    return files


def _appears_during_write(tmp):
    target = tmp / "a.csv"

    def writer(p):
        Path(p).write_text("new")
        target.write_text("someone else's")  # appears between the start and the commit

    try:
        _files().atomic_write(target, writer)
    except FileExistsError as exc:
        return str(exc), target.read_text(), sorted(x.name for x in tmp.iterdir())
    return None


def _usd_appears(tmp):
    from warpnet.io.usd import UsdExporter

    target = tmp / "c.usda"
    ex = UsdExporter(target, topology_points=X, edges=E, color_by=None)
    ex.write_frame(X)
    target.write_text("someone else's")
    try:
        ex.close()
    except FileExistsError as exc:
        return str(exc), target.read_text(), sorted(x.name for x in tmp.iterdir())
    return None


def _exists_kept(r):
    return r is not None and "exists" in r[0] and r[1] == "someone else's" and r[2] == [Path(r[0].split()[0]).name]


def _no_temporaries(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if ".tmp-" in p.name or p.name == ".warpnet.lock"]


def _concurrent(tmp):
    out = tmp / "o"
    # the holder loads warpnet/io/files.py alone (standard library only): no Warp start-up to wait for
    code = (
        f"import importlib.util as u, time\ns = u.spec_from_file_location('files', {str(FILES_PY)!r})\n"
        f"f = u.module_from_spec(s); s.loader.exec_module(f)\nwith f.OutputFolder({str(out)!r}):\n"
        "    print('held', flush=True); time.sleep(30)"
    )
    holder = subprocess.Popen([*PY, code], stdout=subprocess.PIPE, env=ENV, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        t0 = time.perf_counter()
        try:
            with _files().OutputFolder(out):
                return None
        except _files().OutputFolderBusy as exc:
            if time.perf_counter() - t0 > 1.0:
                return None  # must fail fast
            raise exc
    finally:
        holder.kill()
        holder.wait()


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _stale(tmp):
    import warnings

    stale = write(tmp, f".a.csv.tmp-{_dead_pid()}-0123abcd", "half")
    live = write(tmp, f".b.csv.tmp-{os.getppid()}-0123abcd", "in progress")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        with _files().OutputFolder(tmp) as folder:
            pass
    return stale.exists(), live.exists(), [p.name for p in folder.removed], " | ".join(str(x.message) for x in w)


def _signal_run(tmp, sig):
    """A spin-up in a child process, interrupted by ``sig`` once its temporaries exist.

    The child makes SIGINT raise KeyboardInterrupt, as in a terminal: a job started in the background by a
    non-interactive shell (a CI runner's, nohup's) inherits SIGINT ignored, and Ctrl-C cannot reach it there.
    """
    out = tmp / "o"
    code = (
        "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "from warpnet.beams.spinup import run_spin_up\n"
        f"run_spin_up('chain', 'printed', segments=4, duration=200.0, out_dir={str(out)!r}, progress=False)"
    )
    child = subprocess.Popen([*PY, code], env=ENV, stderr=subprocess.PIPE, text=True)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 60 and not (out.is_dir() and any(".tmp-" in p.name for p in out.iterdir())):
        time.sleep(0.05)
    time.sleep(0.3)
    child.send_signal(sig)
    try:
        child.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        child.kill()
        return "hang", child.communicate()[1][-300:]
    return child.returncode, sorted(p.name for p in out.iterdir())


def _cli_sigterm(tmp):
    code = (
        "import sys; from warpnet.cli import main\nsys.exit(main(['run', '--network', 'chain', '--segments', '4', "
        "'--constants', 'printed', '--duration', '200', '--no-progress', '--out', 'o']))"
    )
    child = subprocess.Popen([*PY, code], env=ENV, cwd=tmp, stderr=subprocess.PIPE, text=True)
    out = tmp / "o"
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 60 and not (out.is_dir() and any(".tmp-" in p.name for p in out.iterdir())):
        time.sleep(0.05)
    time.sleep(0.3)
    child.terminate()
    _, err = child.communicate(timeout=30)
    return child.returncode, err, sorted(p.name for p in out.iterdir())


def _killed_at_commit(tmp):
    """A child overwrites a USD result and is SIGKILLed at the commit point (the top file's rename); then the next
    run into the folder takes it (removing the dead run's temporaries) and writes it again."""
    import warnings

    from warpnet.io.usd import UsdExporter, read_points

    out, target = tmp / "o", tmp / "o" / "c.usda"
    code = (
        "import os, signal, numpy as np\nfrom warpnet.io import usd_files\nfrom warpnet.io.usd import UsdExporter\n"
        f"x, f, p = np.array({X.tolist()}), np.array([[0, 1, 2], [0, 2, 3]]), {str(target)!r}\n"
        "def write(shift, overwrite):\n"
        "    kw = dict(topology_points=x, faces=f, color_by=None, chunk_frames=2, overwrite=overwrite)\n"
        "    with UsdExporter(p, **kw) as ex:\n"
        "        for k in range(5): ex.write_frame(x + shift + 0.01 * k)\n"
        "write(0.0, False)\nreal = usd_files.commit\n"
        "def commit(tmp, path, **kw):\n"
        "    if str(path) == p: os.kill(os.getpid(), signal.SIGKILL)\n"
        "    return real(tmp, path, **kw)\n"
        "usd_files.commit = commit\nwrite(1.0, True)\n"
    )
    out.mkdir()
    rc = subprocess.run([*PY, code], env=ENV, capture_output=True).returncode
    old = np.stack([X + 0.01 * k for k in range(5)])
    seen = read_points(target)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        with _files().OutputFolder(out, signals=False):
            kept = read_points(target)
            with UsdExporter(target, topology_points=X, faces=[[0, 1, 2]], color_by=None, overwrite=True) as ex:
                ex.write_frame(X + 2.0)
    again = read_points(target)
    names = sorted(p.name for p in out.iterdir())
    return rc, np.allclose(seen, old), np.allclose(kept, old), np.allclose(again, X + 2.0), names, len(w)


add(
    G,
    "SIGKILL at the commit point of an overwrite",
    _killed_at_commit,
    Ok(lambda r: r[0] == -signal.SIGKILL and all(r[1:4]) and r[4] == ["c.usda", "c.usda.clips"] and r[5] == 1),
    slow=True,
)
add(G, "a file appears during the write", _appears_during_write, Ok(_exists_kept))
add(G, "a USD file appears during the export", _usd_appears, Ok(_exists_kept))
add(
    G,
    "existing file, no overwrite",
    lambda tmp: _files().write_text(write(tmp, "a", "x"), "y"),
    Err((FileExistsError,), r"a exists: pass --overwrite"),
)
add(
    G,
    "existing file, overwrite=True",
    lambda tmp: _files().write_text(write(tmp, "a", "x"), "y", overwrite=True),
    Ok(lambda p: p.read_text() == "y" and _no_temporaries(p.parent)),
)
add(
    G,
    "second run into a locked folder",
    _concurrent,
    Err((RuntimeError,), r"is in use by another warpnet run \(pid"),
)
add(
    G,
    "stale temporaries of a dead run",
    _stale,
    Ok(lambda r: not r[0] and r[1] and len(r[2]) == 1 and "removed 1 temporary" in r[3] and "another running" in r[3]),
)
add(
    G,
    "output folder is a file",
    lambda tmp: _files().OutputFolder(write(tmp, "f", "x")).__enter__(),
    Err((NotADirectoryError,), r"output folder .*f is a file"),
)
add(
    G,
    "output folder cannot be made",
    lambda tmp: _files().OutputFolder("/proc/warpnet/x").__enter__(),
    Err((OSError,), r"cannot create the output folder /proc/warpnet/x"),
)
add(
    G,
    "nested folder in one process",
    lambda tmp: [_files().OutputFolder(tmp).__enter__() for _ in range(2)],
    Ok(lambda r: len(r) == 2),
)
for name, rel, pat in [
    ("..", "../x.usd", r"no '..'"),
    ("absolute", "/etc/x.usd", r"no absolute path"),
    ("link out", "link/x.usd", r"outside the output folder"),
]:

    def _inside(tmp, rel=rel):
        (tmp / "link").symlink_to(tempfile.gettempdir())
        return _files().inside(tmp, rel)

    add(G, f"output path escapes ({name})", _inside, Err((V,), pat))
add(
    G,
    "SIGINT during a run",
    lambda tmp: _signal_run(tmp, signal.SIGINT),
    Ok(lambda r: r[0] not in (0, "hang") and r[1] == []),
    slow=True,
)
add(
    G,
    "SIGTERM during a run",
    lambda tmp: _signal_run(tmp, signal.SIGTERM),
    Ok(lambda r: r[0] == 143 and r[1] == []),
    slow=True,
)
add(
    G,
    "SIGTERM to the command line",
    _cli_sigterm,
    Ok(lambda r: r[0] == 143 and r[2] == [] and "terminated by SIGTERM" in r[1] and "Traceback" not in r[1]),
    slow=True,
)

# a full disk: ENOSPC from the system, or the USD library's text of it (what usd-core raised on a full tmpfs, abridged)
_USD_FULL = (
    "\n\tError in 'pxrInternal_v0_26_11__pxrReserved__::ArFilesystemWritableAsset::Write' at line 78 in file "
    "/opt/USD/pxr/usd/ar/filesystemWritableAsset.cpp : 'Error occurred writing file: No space left on device'\n"
    + "\tError in 'Sdf_CrateFile::CrateFile::_UnpackValue' : 'Corrupt asset <>: exception thrown unpacking a value'\n"
    * 60
)


@contextlib.contextmanager
def _patched(owner, name, replacement):
    old = getattr(owner, name)
    setattr(owner, name, replacement)
    try:
        yield
    finally:
        setattr(owner, name, old)


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _usd_no_space(layer, *args):
    from pxr import Tf

    raise Tf.ErrorException(_USD_FULL)


def _full_csv(tmp):
    target = write(tmp, "a.csv", "old")
    try:
        with _patched(Path, "write_text", _no_space):
            return _files().write_text(target, "new", overwrite=True)
    finally:  # whatever happened, the earlier file is whole and nothing else was left
        left = sorted(x.name for x in tmp.iterdir())
        if target.read_text() != "old" or left != ["a.csv"]:
            raise AssertionError(f"{target.read_text()!r}, {left}")


def _full_usd(tmp):
    from pxr import Sdf

    from warpnet.io.usd import UsdExporter

    with _patched(Sdf.Layer, "Save", _usd_no_space):
        with UsdExporter(tmp / "c.usd", topology_points=X, edges=E, color_by=None) as ex:
            ex.write_frame(X)


def _full_lock(tmp):
    with _patched(os, "write", _no_space), _files().OutputFolder(tmp / "o"):
        pass


def _full_cli(tmp, argv, owner, name, replacement):
    with _patched(owner, name, replacement):
        return cli(argv, tmp)


def _full_scene(tmp):
    from pxr import Sdf

    scene_file(tmp)
    return _full_cli(tmp, ["run", "scene.toml", "--out", "o", "--no-progress"], Sdf.Layer, "Save", _usd_no_space)


SPIN_CSV = "run --duration 0.05 --network chain --segments 4 --no-usd --no-plot --no-progress --out o".split()
FULL = r": not written: the disk is full \([\d.]+ (bytes|KiB|MiB|GiB) free\); "
add(G, "full disk: a CSV", _full_csv, Err((OSError,), r"a\.csv" + FULL + "the earlier a.csv is kept$"))
add(G, "full disk: a USD chunk (the USD library's text)", _full_usd, Err((OSError,), r"c\.usd" + FULL))
add(G, "full disk: the output folder's lock", _full_lock, Err((OSError,), r"cannot take its lock .*: the disk is full"))
add(
    G,
    "full disk: warpnet run (spin-up CSV)",
    lambda tmp: _full_cli(tmp, SPIN_CSV, Path, "write_text", _no_space),
    Cli(r"spin-up-beam\.csv" + FULL + "nothing was written$"),
)
add(G, "full disk: warpnet run SCENE (USD)", _full_scene, Cli(r"scene\.usd" + FULL + "nothing was written$"))

# -- mesh and USD files -------------------------------------------------------------------------------------------
G = "mesh and USD files"
QUAD_OBJ = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n"
MESH = [
    ("garbage bytes .obj", "g.obj", bytes(range(256)) * 4, r"g.obj"),
    ("garbage bytes .ply", "g.ply", b"ply\n" + bytes(range(256)) * 4, r"g.ply"),
    ("garbage bytes .stl", "g.stl", bytes(range(7, 200)) * 3, r"g.stl"),
    ("empty .obj", "e.obj", b"", r"e.obj"),
    ("OBJ face index 99", "f.obj", QUAD_OBJ.replace("f 1 2 3 4", "f 1 2 99"), r"f.obj.*(face|index|vertex)"),
    ("OBJ vertex inf", "i.obj", QUAD_OBJ.replace("v 1 0 0", "v inf 0 0"), r"i.obj.*not finite"),
    ("OBJ vertex nan", "n.obj", QUAD_OBJ.replace("v 1 0 0", "v nan 0 0"), r"n.obj.*not finite"),
    ("OBJ vertex 1e39", "b.obj", QUAD_OBJ.replace("v 1 0 0", "v 1e39 0 0"), r"b.obj.*float32"),
    ("OBJ without faces", "v.obj", "v 0 0 0\nv 1 0 0\n", r"v.obj"),
    ("unknown extension", "m.xyz123", QUAD_OBJ, r"m.xyz123"),
    ("USD garbage", "g.usda", b"#usda 1.0\n\x00\x01 def {{{ garbage", r"g.usda"),
    ("USD empty file", "e.usd", b"", r"e.usd"),
    ("USD without a mesh", "n.usda", '#usda 1.0\ndef Xform "W"\n{\n}\n', r"n.usda: no UsdGeom.Mesh"),
    ("USD face index -1", "m1.usda", usda("[(0,0,0), (1,0,0), (1,1,0)]", "[3]", "[0, 1, -1]"), r"m1.usda.*-1"),
    ("USD face index 7", "m7.usda", usda("[(0,0,0), (1,0,0), (1,1,0)]", "[3]", "[0, 1, 7]"), r"m7.usda.*7"),
    ("USD negative face count", "mc.usda", usda("[(0,0,0), (1,0,0), (1,1,0)]", "[-3]", "[0, 1, 2]"), r"mc.usda.*-3"),
    (
        "USD counts and indices disagree",
        "md.usda",
        usda("[(0,0,0), (1,0,0), (1,1,0)]", "[4]", "[0, 1, 2]"),
        r"md.usda.*faceVertex",
    ),
    (
        "USD point inf",
        "mi.usda",
        usda("[(0,0,0), (inf,0,0), (1,1,0)]", "[3]", "[0, 1, 2]"),
        r"mi.usda: mesh /M: points\[1\] is not finite: \[inf, 0.0, 0.0\]",
    ),
]
for name, fname, data, pat in MESH:
    add(G, name, lambda tmp, fname=fname, data=data: from_mesh(write(tmp, fname, data)), Err((V,), pat))
add(G, "mesh file missing", lambda tmp: from_mesh(tmp / "none.obj"), Err(FILE, r"none.obj"))
add(G, "mesh path is a folder", lambda tmp: from_mesh(tmp), Err(FILE, re.escape(str(Path(tempfile.gettempdir())))))
add(G, "a valid OBJ quad", lambda tmp: from_mesh(write(tmp, "q.obj", QUAD_OBJ)), Ok(lambda net: net.node_count == 4))
add(
    G,
    "a valid USD triangle",
    lambda tmp: from_mesh(write(tmp, "t.usda", usda("[(0,0,0), (1,0,0), (1,1,0)]", "[3]", "[0, 1, 2]"))),
    Ok(lambda net: net.node_count == 3),
)
BOWTIE = "[(0,0,0), (1,1,0), (1,0,0), (0,1,0)]"
DART = "[(0.4,0.4,0), (1,0,0), (0.4,1,0), (0,0,0)]"  # its first vertex sees the others: a good fan
STAR = "[" + ", ".join(f"({np.cos(a):.6f}, {np.sin(a):.6f}, 0)" for a in np.arange(5) * 4 * np.pi / 5) + "]"
for name, data, pat in [
    (
        "USD bowtie quad",
        usda(BOWTIE, "[4]", "[0, 1, 2, 3]"),
        r"m.usda: mesh /M: face 0 = \[0, 1, 2, 3\]: zero net area",
    ),
    (
        "USD pentagram face",
        usda(STAR, "[5]", "[0, 1, 2, 3, 4]"),
        r"m.usda: mesh /M: face 0 = \[0, 1, 2, 3, 4\]: its fan triangulation from vertex 0 folds over",
    ),
    (
        "USD dart seen from outside its kernel",
        usda("[(0,0,0), (0.4,0.4,0), (1,0,0), (0.4,1,0)]", "[4]", "[0, 1, 2, 3]"),
        r"face 0 = \[0, 1, 2, 3\]: .* folds over: the triangle \[0, 1, 2\] has negative area",
    ),
    (
        "USD pentagon starting with three vertices in a line",
        usda("[(0,0,0), (0.5,0,0), (1,0,0), (1,1,0), (0,1,0)]", "[5]", "[0, 1, 2, 3, 4]"),
        r"face 0 = \[0, 1, 2, 3, 4\]: .* a triangle \[0, 1, 2\] of zero area \(its vertices in a line\)",
    ),
]:
    add(G, name, lambda tmp, data=data: from_mesh(write(tmp, "m.usda", data)), Err((V,), pat))
add(
    G,
    "bowtie quad from arrays",
    lambda tmp: from_mesh((np.array([[0.0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2, 3]]))),
    Err((V,), r"arrays: face 0 = \[0, 1, 2, 3\]: zero net area \(a self-intersecting polygon\)"),
)
add(
    G,
    "a dart seen from its reflex corner",
    lambda tmp: from_mesh(write(tmp, "d.usda", usda(DART, "[4]", "[0, 1, 2, 3]"))),
    Ok(lambda net: len(net.faces) == 2),
)

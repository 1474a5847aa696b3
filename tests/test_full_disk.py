"""A full disk (ENOSPC, a full quota, or the USD library's error that carries it) ends every write in one line naming
the file and the free space, and the earlier output stays as it was: CSV, PNG and JSON through ``atomic_write``, USD
through ``UsdExporter`` (chunks, top layer, publishing), the output folder's lock, and the command line (exit 1, one
line on stderr)."""

import errno
import os
from pathlib import Path

import pytest

from warpnet.cli import main
from warpnet.io import files, full_disk
from warpnet.io.full_disk import DiskFull, disk_full, free_space, is_disk_full

ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
USD_TEXT = (
    "\n\tError in 'pxrInternal_v0_26_11__pxrReserved__::ArFilesystemWritableAsset::Write' at line 78 in file "
    "/opt/USD/pxr/usd/ar/filesystemWritableAsset.cpp : 'Error occurred writing file: No space left on device'\n\t"
    "Error in 'pxrInternal_v0_26_11__pxrReserved__::WriteToAsset' at line 242 in file crateFile.cpp : 'Failed writing "
    "usdc data: Error occurred writing file: No space left on device'\n"
    + "\tError in '_UnpackValue' : 'Corrupt asset <>: exception thrown unpacking a value'\n"
    * 40
)
"""What usd-core raised when a chunk's Save() ran out of space on a 200 KiB tmpfs (abridged)."""


def _raise(exc):
    def fail(*args, **kwargs):
        raise exc

    return fail


def test_what_counts_as_a_full_disk():
    from pxr import Tf

    assert is_disk_full(ENOSPC)
    assert is_disk_full(OSError(errno.EDQUOT, os.strerror(errno.EDQUOT)))
    assert is_disk_full(Tf.ErrorException(USD_TEXT))
    assert not is_disk_full(OSError(errno.EACCES, os.strerror(errno.EACCES)))
    assert not is_disk_full(OSError(errno.EACCES, "No space left on device"))  # the number decides for an OSError
    assert not is_disk_full(Tf.ErrorException("Error in 'Save' : 'Failed to open file'"))
    assert not is_disk_full(ValueError("positions[3] is not finite"))


@pytest.mark.parametrize("free, words", [(0, "0 bytes free"), (1536, "1.5 KiB free"), (3 * 2**30, "3 GiB free")])
def test_free_space_in_words(monkeypatch, tmp_path, free, words):
    monkeypatch.setattr(full_disk.shutil, "disk_usage", lambda p: _Usage(free))
    assert free_space(tmp_path / "not" / "yet") == words
    e = disk_full(tmp_path / "a.csv")
    assert str(e) == f"{tmp_path / 'a.csv'}: not written: the disk is full ({words}); nothing was written"
    assert e.errno == errno.ENOSPC and e.filename == str(tmp_path / "a.csv")


class _Usage:
    def __init__(self, free):
        self.free, self.total, self.used = free, 10 * 2**30, 0


@pytest.mark.parametrize("where", ["write", "commit"])
@pytest.mark.parametrize("earlier", [True, False])
def test_atomic_write_names_the_file_and_keeps_the_earlier_one(monkeypatch, tmp_path, where, earlier):
    target = tmp_path / "result.json"
    if earlier:
        files.write_json(target, {"old": 1})
    if where == "commit":
        monkeypatch.setattr(files.os, "replace", _raise(ENOSPC))
        monkeypatch.setattr(files.os, "link", _raise(ENOSPC))
    with pytest.raises(DiskFull) as info:
        files.atomic_write(
            target, _raise(ENOSPC) if where == "write" else lambda p: Path(p).write_text("{}"), overwrite=True
        )
    kept = "the earlier result.json is kept" if earlier else "nothing was written"
    assert str(info.value).startswith(f"{target}: not written: the disk is full (")
    assert str(info.value).endswith(f" free); {kept}")
    assert "\n" not in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == (["result.json"] if earlier else [])
    if earlier:
        assert target.read_text() == '{\n  "old": 1\n}\n'


def test_output_folder_lock_on_a_full_disk(monkeypatch, tmp_path):
    out = tmp_path / "o"
    monkeypatch.setattr(files.os, "write", _raise(ENOSPC))
    with pytest.raises(DiskFull, match=r"^output folder .*/o: cannot take its lock \.warpnet\.lock: the disk is full"):
        with files.OutputFolder(out):
            pass
    assert list(out.iterdir()) == []  # the lock file it could not write is gone


def _cli(argv, capsys):
    rc = main(argv)
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and "CUDA" not in ln]
    return rc, err


SPIN = ["run", "--duration", "0.05", "--network", "chain", "--segments", "4", "--no-usd", "--no-progress", "--out", "o"]


@pytest.mark.parametrize("output", ["csv", "png"])
def test_cli_spin_up_on_a_full_disk(monkeypatch, tmp_path, capsys, output):
    monkeypatch.chdir(tmp_path)
    assert _cli(SPIN, capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in (tmp_path / "o").iterdir()}
    real = files.commit

    def commit(tmp, path, **kw):  # the rename of one output fails for lack of space
        if Path(path).suffix == f".{output}":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))
        real(tmp, path, **kw)

    monkeypatch.setattr(files, "commit", commit)
    rc, err = _cli([*SPIN, "--overwrite"], capsys)
    assert rc == 1
    target = tmp_path / "o" / f"spin-up-beam.{output}"
    assert len(err) == 1, err
    assert err[0].startswith(f"warpnet: error: {target}: not written: the disk is full (")
    assert err[0].endswith(f"); the earlier spin-up-beam.{output} is kept")
    assert {p.name: p.read_bytes() for p in (tmp_path / "o").iterdir()}.keys() == before.keys()
    assert target.read_bytes() == before[target.name]


SCENE = (
    '[network]\nbuilder = "grid"\nnx = 3\nny = 3\nsize = [0.1, 0.1]\n\n[material]\nareal_density = 0.2\n'
    "stretch_stiffness = 100.0\n\n[run]\nduration = 0.1\nfps = 20.0\n"
)


def _frames(top: Path) -> list:
    """The points of every frame of the stage ``top`` (through its clips), read by a fresh stage."""
    from pxr import Usd

    stage = Usd.Stage.Open(str(top))
    attr = stage.GetPrimAtPath("/World/Mesh").GetAttribute("points")
    return [[tuple(p) for p in attr.Get(t)] for t in attr.GetTimeSamples()]


@pytest.mark.parametrize("fails", ["chunk", "top layer", "publish"])
def test_cli_scene_usd_on_a_full_disk(monkeypatch, tmp_path, capsys, fails):
    """The USD library's error of a full disk from a clip chunk's or the top layer's Save(), or ENOSPC at the
    publishing rename: one line, and the earlier stage (top file and clips) is as it was and reads its own frames."""
    from pxr import Sdf, Tf

    from warpnet.io import usd_files

    monkeypatch.chdir(tmp_path)
    (tmp_path / "scene.toml").write_text(SCENE)
    argv = ["run", "scene.toml", "--out", "o", "--no-progress"]
    assert _cli(argv, capsys)[0] == 0
    out = tmp_path / "o"
    (top,) = out.glob("*.usd")
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    points = _frames(top)
    save, commit = Sdf.Layer.Save, usd_files.commit

    def failing_save(layer, *args):
        if (Path(layer.realPath).name.startswith("chunk_")) == (fails == "chunk"):
            raise Tf.ErrorException(USD_TEXT)
        return save(layer, *args)

    def failing_commit(tmp, path, **kw):
        if Path(path) == top:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))
        commit(tmp, path, **kw)

    if fails == "publish":
        monkeypatch.setattr(usd_files, "commit", failing_commit)
    else:
        monkeypatch.setattr(Sdf.Layer, "Save", failing_save)
    rc, err = _cli([*argv, "--overwrite"], capsys)
    monkeypatch.undo()
    assert rc == 1
    assert len(err) == 1 and len(err[0]) < 200, err
    assert err[0].startswith(f"warpnet: error: {top}: not written: the disk is full (")
    assert err[0].endswith(f"); the earlier {top.name} is kept")
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert _frames(top) == points

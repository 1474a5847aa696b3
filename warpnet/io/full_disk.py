"""A write that fails for lack of space, as one line naming the file.

The system says ``ENOSPC`` (or ``EDQUOT``, a full quota) as an ``OSError``; the USD library says it inside a long
``Tf.ErrorException`` (every C++ frame of the failed write, then the re-read of the truncated file). Either becomes
one :class:`DiskFull`: the file, the free space left (``shutil.disk_usage``) and whether an earlier copy of the
file is kept, which the writers guarantee (a temporary name, then a rename: :mod:`warpnet.io.files`,
:mod:`warpnet.io.usd_files`).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import shutil
from pathlib import Path

NO_SPACE = tuple(e for e in (errno.ENOSPC, getattr(errno, "EDQUOT", None)) if e is not None)
"""The error numbers of a full disk or a full quota."""


class DiskFull(OSError):
    """A write that failed for lack of space; ``str()`` is one line naming the file (also ``filename``)."""

    def __str__(self) -> str:
        return str(self.strerror)


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` says the disk is full: an ``OSError`` of :data:`NO_SPACE`, or another library's error (the
    USD library's ``Tf.ErrorException``) whose text carries the system's message for one."""
    if isinstance(exc, OSError) and exc.errno is not None:
        return exc.errno in NO_SPACE
    text = str(exc)
    return any(os.strerror(e) in text for e in NO_SPACE)


def free_space(path: str | os.PathLike) -> str:
    """The free space of the file system of ``path`` (its nearest existing folder), in words."""
    p = Path(path).absolute()
    for folder in (p, *p.parents):
        if folder.is_dir():
            try:
                free = float(shutil.disk_usage(folder).free)
            except OSError:
                break
            for unit in ("bytes", "KiB", "MiB", "GiB"):
                if free < 1024.0 or unit == "GiB":
                    return f"{free:.0f} bytes free" if unit == "bytes" else f"{free:.3g} {unit} free"
                free /= 1024.0
    return "free space unknown"


def disk_full(path: str | os.PathLike) -> DiskFull:
    """The :class:`DiskFull` of a failed write of ``path``."""
    p = Path(path).absolute()
    kept = f"the earlier {p.name} is kept" if p.exists() else "nothing was written"
    return DiskFull(errno.ENOSPC, f"{p}: not written: the disk is full ({free_space(p.parent)}); {kept}", str(p))


@contextlib.contextmanager
def reporting_full_disk(path: str | os.PathLike):
    """Inside the block, an error of a full disk (:func:`is_disk_full`) becomes :func:`disk_full` of ``path``."""
    try:
        yield
    except DiskFull:
        raise
    except Exception as exc:
        if not is_disk_full(exc):
            raise
        raise disk_full(path) from None


def full_disk_named(attr: str = "path"):
    """Method decorator: an error of a full disk in the method becomes :func:`disk_full` of the object's ``attr``
    (left as it is while the attribute is not set yet)."""

    def wrap(method):
        @functools.wraps(method)
        def run(self, *args, **kwargs):
            try:
                return method(self, *args, **kwargs)
            except DiskFull:
                raise
            except Exception as exc:
                path = getattr(self, attr, None)
                if path is None or not is_disk_full(exc):
                    raise
                raise disk_full(path) from None

        return run

    return wrap

"""Input checks shared by every public entry: each raises ``ValueError`` naming the argument, the element and the
value, before any Warp array is made.

Values go to the device as float32: a value that is finite in float64 but not representable in float32 (a stiffness
of 1e39 rounds to inf, a mass of 1e-46 to 0) is rejected here, with the float32 range in the message, rather than
turning into an inf or a division by zero inside a kernel. Counts (nodes, frames, substeps) are checked against what
fits in memory and in time.
"""

from __future__ import annotations

import math
import os

import numpy as np

FLOAT32_MAX = float(np.finfo(np.float32).max)
"""Largest finite float32 (~3.4e38): larger magnitudes become inf on the device."""
FLOAT32_TINY = float(np.finfo(np.float32).tiny)
"""Smallest normal float32 (~1.2e-38): a non-zero mass, stiffness or length below it underflows on the device."""
MAX_SUBSTEPS_PER_FRAME = 10_000_000
"""More substeps per frame than this cannot finish in any reasonable time (a stiff or light network with dt="auto")."""


def float32_issue(value: float, *, tiny: bool = False) -> str | None:
    """Why ``value`` (a finite float) does not survive the conversion to float32, or None."""
    a = abs(value)
    if a > FLOAT32_MAX:
        return f"outside the float32 range of the device (|x| <= {FLOAT32_MAX:.4g})"
    if tiny and 0.0 < a < FLOAT32_TINY:
        return f"underflows float32 on the device (non-zero values need |x| >= {FLOAT32_TINY:.4g})"
    return None


def real(
    name: str, value, *, minimum: float = -math.inf, strict: bool = False, tiny: bool = False, device: bool = True
) -> float:
    """``value`` as a finite float >= ``minimum`` (> if ``strict``) within the float32 range, else ``ValueError``.

    ``tiny``: also reject non-zero magnitudes that underflow float32 (masses, stiffnesses, lengths, time steps);
    ``device=False``: a host-only value (a duration), not held to the float32 range.
    """
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} = {value!r}: expected a real number, got a bool")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} = {value!r}: expected a real number") from None
    shown = repr(x) if isinstance(value, (float, np.floating)) else repr(value)
    if not math.isfinite(x) or x < minimum or (strict and x == minimum):
        bound = "" if minimum == -math.inf else f" and {'>' if strict else '>='} {minimum:g}"
        raise ValueError(f"{name} = {shown}: must be finite{bound}")
    why = float32_issue(x, tiny=tiny) if device else None
    if why:
        raise ValueError(f"{name} = {shown}: {why}")
    return x


def positive(name: str, value, *, allow_zero: bool = False) -> float:
    """``value`` as a finite float > 0 (>= 0 with ``allow_zero``) that neither overflows nor underflows float32."""
    return real(name, value, minimum=0.0, strict=not allow_zero, tiny=True)


def count(name: str, value, *, minimum: int = 0, maximum: int | None = None, unit: str = "") -> int:
    """``value`` as an int in [minimum, maximum]; a bool, a non-integral float or a nan is a ``ValueError``."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok and isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        ok = True
    if not ok:
        raise ValueError(f"{name} = {value!r}: expected an integer{unit and ' number of ' + unit}")
    n = int(value)
    if n < minimum:
        raise ValueError(f"{name} = {n}: must be >= {minimum}")
    if maximum is not None and n > maximum:
        raise ValueError(f"{name} = {n}: must be <= {maximum:,}")
    return n


def available_memory() -> int:
    """Physical memory of this machine [bytes] (a large number where it cannot be read)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, ValueError, OSError):
        return 1 << 62


def fits_in_memory(name: str, nbytes: float, what: str = "") -> None:
    """``ValueError`` if ``nbytes`` exceeds the machine's physical memory (an allocation that cannot succeed)."""
    have = available_memory()
    if not nbytes <= have:
        raise ValueError(
            f"{name}: {what + ' ' if what else ''}needs ~{nbytes / 2**30:,.3g} GiB, more than the "
            f"{have / 2**30:,.3g} GiB of memory of this machine"
        )


def substeps_per_frame(frame_dt: float, dt: float, what: str = "", *, chosen: bool = False) -> int:
    """ceil(frame_dt / dt) substeps per frame, or ``ValueError`` when there are too many to ever finish. ``chosen``:
    the user gave dt (the error then says so; otherwise dt came from the network's stability limit)."""
    n = frame_dt / dt if dt > 0 else math.inf
    if not n <= MAX_SUBSTEPS_PER_FRAME:
        why = (
            f"choose dt >= {frame_dt / MAX_SUBSTEPS_PER_FRAME:.3g} s"
            if chosen
            else "the network is too stiff or too light for an explicit step; check the masses and stiffnesses"
        )
        raise ValueError(
            f"{what + ': ' if what else ''}dt = {dt:.4g} s needs {n:.3g} substeps per frame of "
            f"{frame_dt:.4g} s (at most {MAX_SUBSTEPS_PER_FRAME:,} can finish): {why}"
        )
    return max(1, math.ceil(n - 1e-9))


def device_of(value, name: str = "device"):
    """The Warp device named by ``value`` (None: Warp's default), or ``ValueError`` listing the available ones."""
    import warp as wp

    try:
        return wp.get_device(value)
    except (RuntimeError, ValueError, TypeError):
        have = ", ".join(str(d) for d in wp.get_devices())
        hint = " (no CUDA device or driver on this machine: use --device cpu)" if "cuda" in str(value) else ""
        raise ValueError(f"{name} = {value!r}: not available here; available: {have}{hint}") from None


def vec3(name: str, value, *, nonzero: bool = False) -> np.ndarray:
    """``value`` as a finite float64 3-vector within the float32 range (non-zero if asked)."""
    try:
        arr = np.asarray(value, dtype=np.float64) if np.ndim(value) else None
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (3,):
        raise ValueError(f"{name} = {value!r}: expected a 3-vector")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} = {arr.tolist()}: must be finite")
    if np.abs(arr).max() > FLOAT32_MAX:
        raise ValueError(f"{name} = {arr.tolist()}: {float32_issue(np.abs(arr).max(), tiny=False)}")
    if nonzero and not np.linalg.norm(arr) > 0.0:
        raise ValueError(f"{name} = {arr.tolist()}: must be a non-zero vector")
    return arr


def as_float_array(name: str, value, shape: tuple, *, allow_scalar: bool = False, tiny: bool = False) -> np.ndarray:
    """Return ``value`` as a float64 array of ``shape`` (``-1`` entries are free), finite and within the float32
    range (``tiny``: non-zero entries must not underflow float32 either), or raise ``ValueError``."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a real numeric array ({exc})") from None
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name}: expected a real numeric array, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.bool_):
        raise ValueError(f"{name}: expected a real numeric array, got dtype bool")
    if allow_scalar and arr.ndim == 0:
        full = tuple(1 if s == -1 else s for s in shape)
        arr = np.full(full, float(arr))
    if arr.ndim != len(shape) or any(s != -1 and a != s for a, s in zip(arr.shape, shape, strict=False)):
        want = "(" + ", ".join("n" if s == -1 else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    arr = arr.astype(np.float64)
    if not arr.size:
        return arr
    rows = np.abs(arr.reshape(arr.shape[0], -1))
    nonfinite = ~np.isfinite(rows).all(axis=1)
    big = (rows > FLOAT32_MAX).any(axis=1) & ~nonfinite
    small = ((rows > 0.0) & (rows < FLOAT32_TINY)).any(axis=1) if tiny else np.zeros(len(rows), dtype=bool)
    bad = np.flatnonzero(nonfinite | big | small)
    if len(bad):  # the first bad row, whatever is wrong with it
        k = bad[0]
        if nonfinite[k]:
            raise ValueError(f"{name}[{k}] is not finite: {_show(arr[k])}")
        why = float32_issue(math.inf) if big[k] else float32_issue(FLOAT32_TINY / 2, tiny=True)
        raise ValueError(f"{name}[{k}] = {_show(arr[k])}: {why}")
    return arr


def _show(row):
    return row.tolist() if np.ndim(row) else float(row)


def as_index_array(name: str, value, ncols: int) -> np.ndarray:
    """Return ``value`` as an int64 array of shape (n, ncols), or raise ``ValueError``."""
    arr = np.asarray(value)
    if arr.size == 0:
        return np.zeros((0, ncols), dtype=np.int64)
    if not np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.bool_):
        raise ValueError(f"{name}: expected an integer array, got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != ncols:
        raise ValueError(f"{name}: expected shape (n, {ncols}), got {arr.shape}")
    return arr.astype(np.int64)


def per_element(name: str, value, count: int, *, minimum: float = 0.0, strict: bool = False) -> np.ndarray:
    """A scalar or a (count,) array of finite values >= minimum (> if strict), as float64; non-zero values must
    neither overflow nor underflow float32 (these are masses, stiffnesses, lengths and angles)."""
    if np.ndim(value) == 0:
        x = real(name, value, tiny=True)
        arr = np.full(count, x)
    else:
        arr = as_float_array(name, value, (count,), tiny=True)
    bad = np.flatnonzero(arr <= minimum) if strict else np.flatnonzero(arr < minimum)
    if len(bad):
        rel = ">" if strict else ">="
        raise ValueError(f"{name}[{bad[0]}] = {float(arr[bad[0]])!r}: must be {rel} {minimum}")
    if np.ndim(value) == 0 and (x < minimum or (strict and x == minimum)):
        raise ValueError(f"{name} = {value!r}: must be {'>' if strict else '>='} {minimum}")
    return arr


def face_array(name: str, value, node_count: int, *, element: str = "node") -> np.ndarray:
    """(f, 3) triangles or (f, 4) quads of ``element`` (node, vertex) indices in [0, node_count), as int64."""
    arr = np.asarray(value)
    if arr.ndim != 2 or arr.shape[1] not in (3, 4) or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"{name}: expected an integer array of shape (f, 3) or (f, 4), got {arr.shape} {arr.dtype}")
    bad = np.flatnonzero((arr < 0).any(axis=1) | (arr >= node_count).any(axis=1))
    if len(bad):
        raise ValueError(f"{name}[{bad[0]}] = {arr[bad[0]].tolist()}: {element} index out of range [0, {node_count})")
    return arr.astype(np.int64)


def polygons(name: str, counts, indices, point_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Polygons as per-face vertex counts (each >= 3) and flat vertex indices in [0, point_count) whose number is
    the sum of the counts (USD's faceVertexCounts / faceVertexIndices), as int64."""
    c = np.asarray(counts).reshape(-1)
    i = np.asarray(indices).reshape(-1)
    for label, a in (("faceVertexCounts", c), ("faceVertexIndices", i)):
        if a.size and (not np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.bool_)):
            raise ValueError(f"{name}: {label} must be integers, got dtype {a.dtype}")
    c, i = c.astype(np.int64), i.astype(np.int64)
    bad = np.flatnonzero(c < 3)
    if len(bad):
        raise ValueError(f"{name}: faceVertexCounts[{bad[0]}] = {c[bad[0]]}: a face needs at least 3 vertices")
    if c.sum() != len(i):
        raise ValueError(f"{name}: faceVertexCounts sum to {c.sum()} but there are {len(i)} faceVertexIndices")
    bad = np.flatnonzero((i < 0) | (i >= point_count))
    if len(bad):
        face = int(np.searchsorted(np.cumsum(c), bad[0], side="right"))
        raise ValueError(
            f"{name}: faceVertexIndices[{bad[0]}] = {i[bad[0]]} (face {face}): out of range for {point_count} points"
        )
    return c, i

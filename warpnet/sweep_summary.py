"""The bookkeeping of a sweep: each variant's ``result.json`` (sealed, and checked before a rerun trusts it) and the
summary, ``summary.csv`` and ``summary.json``, rewritten whole as variants finish.

A result record holds ``schema`` (:data:`RESULT_SCHEMA`), the scene's ``scene_sha256`` (its file's bytes; None for
the spin-up beam), ``params``, ``status`` ("ok" or "failed"), ``figures``, ``error``, ``wall_s``, ``path`` (how the
variant ran: "single" or "batch k"), ``note`` (the batch's size, or why the variant ran alone), ``host`` and
``sha256``, the digest of everything else in canonical JSON. :func:`read_result` trusts a record only if it parses,
has this schema and these types, its digest matches (not edited, not truncated) and it was made from the same scene
file; otherwise it says why, and the sweep runs that variant again.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from pathlib import Path
from typing import Protocol

from .io.files import write_text

RESULT = "result.json"
RESULT_SCHEMA = "warpnet.sweep.result/1"
"""The format of a result record; a record of another (or no) schema is not trusted."""


class Recorded(Protocol):
    """What a summary needs of a variant (:class:`warpnet.sweep.Variant`): its record as a JSON-able dict."""

    def record(self) -> dict: ...


class Summary:
    """summary.csv and summary.json of a sweep, rewritten whole (temporary name, then rename) at every change."""

    def __init__(self, out: Path, scene: str, variants: list[Recorded], backend: str):
        self.out, self.scene, self.variants, self.backend = out, scene, variants, backend

    def write(self, wall_s: float | None = None, backend_s: dict | None = None) -> None:
        records = [v.record() for v in self.variants]
        doc = dict(
            scene=self.scene,
            backend=self.backend,
            total=len(records),
            sweep_wall_s=wall_s,
            backend_s=backend_s or {},
            counts={s: sum(r["status"] == s for r in records) for s in ("ok", "failed", "skipped", "pending")},
            variants=records,
        )
        write_text(self.out / "summary.json", json.dumps(doc, indent=1, default=jsonable), overwrite=True)
        params = list(dict.fromkeys(k for r in records for k in r["params"]))
        figures = list(dict.fromkeys(k for r in records for k in r["figures"]))
        buf = io.StringIO()
        w = csv.writer(buf)
        named = [f"result.{k}" if k in params else k for k in figures]  # a figure may share a swept key's name
        w.writerow(["variant", "status", "path", "note", "wall_s", *params, *named, "error"])
        for r in records:
            cells = [r["params"].get(k) for k in params] + [r["figures"].get(k) for k in figures]
            how = [r.get("path", ""), r.get("note", "")]
            w.writerow([r["name"], r["status"], *how, r["wall_s"], *map(_cell, cells), r["error"] or ""])
        write_text(self.out / "summary.csv", buf.getvalue(), overwrite=True)


def jsonable(x):
    """A JSON fallback for NumPy values and anything else (its str)."""
    if hasattr(x, "tolist"):
        return x.tolist()
    return str(x)


def _cell(x) -> str:
    if x is None:
        return ""
    if isinstance(x, (list, tuple, dict)):
        return json.dumps(x, default=jsonable)
    return str(x)


def scene_digest(scene: str, spin_up: str) -> str | None:
    """sha256 of the scene file a sweep runs (a path, or a built-in scene's file); None for the spin-up beam."""
    if scene == spin_up:
        return None
    from .scenes.scene import SCENE_DIR

    path = Path(scene)
    if not (path.suffix == ".toml" or path.exists()):
        path = SCENE_DIR / f"{scene}.toml"
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _digest(record: dict) -> str:
    body = {k: v for k, v in record.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, default=jsonable).encode()).hexdigest()


def seal(record: dict) -> str:
    """``record`` (schema and digest added) as the JSON text of a result file."""
    record = json.loads(json.dumps({"schema": RESULT_SCHEMA, **record}, default=jsonable))  # canonical values
    record["sha256"] = _digest(record)
    return json.dumps(record, indent=1)


def write_result(out_dir: str | os.PathLike, record: dict) -> dict:
    """Write ``record`` (the host added) as the sealed ``result.json`` of the variant folder ``out_dir`` (temporary
    name, then rename); returns the record."""
    record["host"] = os.uname().nodename if hasattr(os, "uname") else ""
    write_text(Path(out_dir) / RESULT, seal(record), overwrite=True)
    return record


_TYPES = {
    "params": (dict,),
    "status": (str,),
    "figures": (dict,),
    "error": (str, type(None)),
    "wall_s": (int, float, type(None)),
}


def read_result(path: Path, scene_sha256: str | None) -> tuple[dict | None, str | None]:
    """(record, None) for a result file the sweep can trust (module docstring), else (None, why not)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        return None, f"unreadable ({type(exc).__name__})"
    try:
        rec = json.loads(text)
    except ValueError as exc:
        return None, f"not JSON ({exc})"
    if not isinstance(rec, dict):
        return None, f"not a JSON object (a {type(rec).__name__})"
    if rec.get("schema") != RESULT_SCHEMA:
        return None, f"schema {rec.get('schema')!r}, not {RESULT_SCHEMA!r} (written by another version)"
    bad = next((k for k, t in _TYPES.items() if not isinstance(rec.get(k), t) or isinstance(rec.get(k), bool)), None)
    if bad is not None:
        return None, f"{bad} = {rec.get(bad)!r}: not a {' or '.join(t.__name__ for t in _TYPES[bad])}"
    if rec["status"] not in ("ok", "failed"):
        return None, f"status = {rec['status']!r}: not 'ok' or 'failed'"
    if rec["wall_s"] is not None and not (math.isfinite(rec["wall_s"]) and rec["wall_s"] >= 0):
        return None, f"wall_s = {rec['wall_s']!r}: not a time"
    if rec.get("sha256") != _digest(rec):
        return None, "its sha256 does not match its content (edited or corrupt)"
    if rec.get("scene_sha256") != scene_sha256:
        return None, "made from another scene file (or the scene file changed since)"
    return rec, None

"""What :func:`~warpnet.diff.fit_material` matches: a target, its loss on the rollout's last frame and that loss's
gradient with respect to the node positions (the seed of the rollout's adjoint).

* :class:`Positions`: node positions (n, 3) [m]; L = (1/n) sum_i |x_i - x_i*|^2 [m^2] over the chosen nodes.
* :class:`DrapeCoefficient`: one number DC*; L = (DC - DC*)^2, DC from the soft silhouette of
  :mod:`warpnet.diff.silhouette` (DC = (A - A_disk) / (A_specimen - A_disk)). One number determines one field.
* :class:`SilhouetteTarget`: a 2D point set (the outline seen from above, x and y [m] in the scene's frame);
  L = (1/K) sum_k (r_k - r_k*)^2 [m^2], r_k the soft radius of the drape's nodes and edges in bin k, r_k* the same
  soft radius of the target's points.

The silhouette targets need the axis (``center``, default: the centroid of the held nodes at rest, else of every
node), the bins K (default: a bin arc of half the median edge length h at the specimen's outer radius), the
temperature T (default h / 4) and the points sampled per edge (default 4). :func:`read_target` reads a target from a
file (.npy, .csv, .json, USD); :func:`as_target` takes what ``fit_material(target=...)`` accepts.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..core.checks import as_float_array, count, positive, real
from .params import term
from .silhouette import Silhouette, edge_samples

F32 = float(np.finfo(np.float32).eps)
OPTIONS = ("bins", "temperature", "per_edge", "center")
"""Keys of a silhouette or drape-coefficient target beside its value."""
SILHOUETTE_OPTIONS = ("turn",)
"""Keys of a silhouette target only (:class:`SilhouetteTarget`)."""
DC_OPTIONS = ("specimen_area", "disk_area")
"""Keys of a drape-coefficient target only: A_specimen, A_disk [m^2] (default: the soft areas of the flat mesh and
of its held triangles)."""
KINDS = ("drape_coefficient", "silhouette", "positions")


class Positions:
    """Node positions (n, 3) [m] of the drape to match; ``nodes``: the nodes the loss counts (default: the free
    ones)."""

    kind = "positions"

    def __init__(self, positions, nodes=None, label: str = "target"):
        self.target = np.asarray(positions, dtype=np.float64)
        self.nodes, self.label = nodes, label

    def bind(self, model) -> None:
        n = model.node_count
        if self.target.shape != (n, 3) or not np.isfinite(self.target).all():
            raise ValueError(f"{self.label}: expected finite node positions of shape ({n}, 3), got {self.target.shape}")
        nodes = self.nodes
        self.sel = np.flatnonzero(~model.fixed) if nodes is None else np.unique(np.asarray(nodes, dtype=np.int64))
        if len(self.sel) == 0 or self.sel.min() < 0 or self.sel.max() >= n:
            raise ValueError(f"nodes: expected node indices in [0, {n}), got {nodes!r}")
        t = self.target[self.sel]
        extent = float(np.ptp(t, axis=0).max()) if len(self.sel) > 1 else 1.0
        self.floor = (4.0 * F32 * max(extent, float(np.abs(self.target).max()))) ** 2

    def evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray, dict]:
        diff = x[self.sel] - self.target[self.sel]
        loss = float(np.mean(np.sum(diff**2, axis=1)))
        seed = np.zeros_like(x)
        seed[self.sel] = 2.0 * diff / len(self.sel)
        return loss, seed, {"rms_m": math.sqrt(loss)}


class _Outline:
    """What the two silhouette targets share: the soft outline of the model's mesh and the flat and disk areas."""

    def __init__(self, bins=None, temperature=None, per_edge=4, center=None, label="target"):
        self.label = label
        self.bins = None if bins is None else count(f"{label}: bins", bins, minimum=8)
        self.temperature = None if temperature is None else positive(f"{label}: temperature", temperature)
        self.per_edge = count(f"{label}: per_edge", per_edge, minimum=1)
        self.center = None if center is None else as_float_array(f"{label}: center", center, (2,))

    def _bind_outline(self, model, specimen_area=None, disk_area=None) -> None:
        tris = term(model, "membrane").triangles
        x0 = np.asarray(model.initial_positions, dtype=np.float64)
        held = np.asarray(model.fixed, dtype=bool)
        c = self.center
        if c is None:
            c = x0[held, :2].mean(axis=0) if held.any() else x0[:, :2].mean(axis=0)
        e = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1), axis=0)
        h = float(np.median(np.linalg.norm(x0[e[:, 0], :2] - x0[e[:, 1], :2], axis=1)))
        outer = float(np.hypot(*(x0[:, :2] - c).T).max())
        bins = self.bins if self.bins is not None else max(8, round(4.0 * math.pi * outer / h))
        temp = self.temperature if self.temperature is not None else 0.25 * h
        self.outline = Silhouette(c, bins, temp, model.device)
        self.samples = edge_samples(tris, np.arange(model.node_count), self.per_edge)
        if specimen_area is None:
            specimen_area = self.outline.area(self.outline.radii(x0, self.samples, f"{self.label}: the flat mesh"))
        if disk_area is None:
            disk = tris[held[tris].all(axis=1)]
            if len(disk):
                samples = edge_samples(disk, np.unique(disk), self.per_edge)
                disk_area = self.outline.area(self.outline.radii(x0, samples, f"{self.label}: the held disk"))
            else:
                disk_area = 0.0
        self.specimen_area, self.disk_area = specimen_area, disk_area
        if not self.disk_area < self.specimen_area:
            raise ValueError(
                f"{self.label}: disk_area = {self.disk_area:.6g} m^2 must be < specimen_area = "
                f"{self.specimen_area:.6g} m^2"
            )

    def dc(self, r: np.ndarray) -> float:
        return (self.outline.area(r) - self.disk_area) / (self.specimen_area - self.disk_area)

    def drape_coefficient(self, x) -> float:
        """The soft DC of node positions ``x`` (n, 3) [m] (bound to a model first)."""
        return self.dc(self.outline.radii(x, self.samples, "positions"))


class DrapeCoefficient(_Outline):
    """A drape coefficient DC* to reach (module docstring); ``specimen_area`` and ``disk_area`` [m^2] replace the
    soft areas of the flat mesh and of its held triangles."""

    kind = "drape_coefficient"

    def __init__(self, value, *, specimen_area=None, disk_area=None, label="target", **options):
        super().__init__(label=label, **options)
        self.value = real(f"{label}: drape_coefficient", value)
        if not 0.0 <= self.value <= 1.0:
            raise ValueError(f"{label}: drape_coefficient = {value!r}: expected a number in [0, 1]")
        self._areas = tuple(
            None if v is None else positive(f"{label}: {k}", v, allow_zero=k == "disk_area")
            for k, v in (("specimen_area", specimen_area), ("disk_area", disk_area))
        )

    def bind(self, model) -> None:
        self._bind_outline(model, *self._areas)
        self.floor = (10.0 * F32) ** 2

    def evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray, dict]:
        scale = self.outline.dtheta / (self.specimen_area - self.disk_area)  # dDC/dr_k = scale r_k
        out = {}

        def grad_r(r):
            out["dc"] = self.dc(r)
            return 2.0 * (out["dc"] - self.value) * scale * r

        _, seed = self.outline.radii_and_grad(x, grad_r, self.samples, "the rollout's last frame")
        return (out["dc"] - self.value) ** 2, seed, {"drape_coefficient": out["dc"]}


class SilhouetteTarget(_Outline):
    """A 2D point set (m, 2) [m] (module docstring) whose outline the drape should have. ``turn``: compare with
    the target turned about the axis by the whole number of bins that fits each rollout best (a drop's folds fall
    where they fall; a photograph's orientation may be unknown), the loss then the least over the K turns."""

    kind = "silhouette"

    def __init__(self, points, *, turn: bool = False, label="target", **options):
        super().__init__(label=label, **options)
        p = np.asarray(points, dtype=np.float64) if not isinstance(points, np.ndarray) else points
        self.points = as_float_array(f"{label}: silhouette", p, (-1, 2))
        if len(self.points) < 3:
            raise ValueError(f"{label}: silhouette: expected at least 3 points (x, y) [m], got {len(self.points)}")
        if not isinstance(turn, (bool, np.bool_)):
            raise ValueError(f"{label}: turn = {turn!r}: expected true or false")
        self.turn = bool(turn)

    def bind(self, model) -> None:
        self._bind_outline(model)
        self.radii = self.outline.radii(self.points, None, f"{self.label}: silhouette")
        self.floor = (4.0 * F32 * float(self.radii.max())) ** 2

    def evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray, dict]:
        k = self.outline.bins
        out = {}

        def grad_r(r):
            goal = self.radii
            if self.turn:  # the turn s of least sum_k (r_k - r*_(k - s))^2; the gradient is that turn's
                shifts = np.stack([np.roll(goal, j) for j in range(k)])
                out["turn"] = int(np.argmin(np.sum((r[None, :] - shifts) ** 2, axis=1)))
                goal = shifts[out["turn"]]
            out["r"], out["goal"] = r, goal
            return 2.0 * (r - goal) / k

        _, seed = self.outline.radii_and_grad(x, grad_r, self.samples, "the rollout's last frame")
        loss = float(np.mean((out["r"] - out["goal"]) ** 2))
        what = {"rms_m": math.sqrt(loss), "drape_coefficient": self.dc(out["r"])}
        if self.turn:
            what["turn_deg"] = math.degrees(out["turn"] * self.outline.dtheta)
        return loss, seed, what


def as_target(target, cloth=None, *, nodes=None, label: str = "target"):
    """A target object of what ``fit_material(target=...)`` takes: a target object, node positions (n, 3), a dict
    with one of the keys :data:`KINDS` (and the options :data:`OPTIONS`, :data:`DC_OPTIONS`), or a file
    (:func:`read_target`; ``cloth`` matches a mesh's points to nodes)."""
    if hasattr(target, "bind") and hasattr(target, "evaluate"):
        out = target
    elif isinstance(target, (str, Path)):
        out = read_target(target, cloth, label=label)
    elif isinstance(target, dict):
        out = from_dict(target, label)
    else:
        out = Positions(target, label=label)
    if nodes is not None:
        if not isinstance(out, Positions):
            raise ValueError(f"nodes: only for a positions target, not a {out.kind} one")
        out.nodes = nodes
    return out


def from_dict(data: dict, label: str = "target"):
    """A target of a dict (:func:`as_target`); ``ValueError`` naming ``label`` and the key."""
    kinds = [k for k in KINDS if k in data]
    if len(kinds) != 1:
        raise ValueError(f"{label}: expected exactly one of the keys {', '.join(KINDS)}, got {sorted(data)}")
    kind = kinds[0]
    allowed = {"positions": (), "silhouette": OPTIONS + SILHOUETTE_OPTIONS}.get(kind, OPTIONS + DC_OPTIONS)
    extra = [k for k in data if k != kind and k not in allowed]
    if extra:
        raise ValueError(f"{label}: {extra[0]!r} is not a key of a {kind} target (keys: {', '.join((kind, *allowed))})")
    options = {k: v for k, v in data.items() if k != kind}
    if kind == "drape_coefficient":
        return DrapeCoefficient(data[kind], label=label, **options)
    if kind == "silhouette":
        return SilhouetteTarget(data[kind], label=label, **options)
    return Positions(data[kind], label=label)


def read_target(file, cloth=None, prim: str | None = None, label: str | None = None):
    """The target in ``file``: a .json object (:func:`from_dict`; e.g. ``{"drape_coefficient": 0.647}``), a .npy
    array (n, 3) of node positions [m] or (m, 2) of silhouette points [m], a .csv of silhouette points (x, y per
    line, a header line allowed), or a USD stage's mesh (``prim``, default the first) at its last time code
    (positions, matched to ``cloth``'s nodes)."""
    from ..cloth.mesh_io import USD_SUFFIXES

    p = Path(file)
    label = f"target {file}" if label is None else label
    if p.is_dir():
        raise IsADirectoryError(f"{label}: a folder; give a .json, .npy, .csv file or a USD stage")
    if not p.is_file():
        raise FileNotFoundError(f"{label}: no such file")
    suffix = p.suffix.lower()
    if prim is not None and suffix not in USD_SUFFIXES:
        raise ValueError(f"--target-prim {prim}: only for a USD target, not for {p.name}")
    if suffix == ".json":
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"{label}: not valid JSON ({exc})") from None
        if not isinstance(data, dict):
            raise ValueError(f'{label}: expected a JSON object, e.g. {{"drape_coefficient": 0.647}}')
        return from_dict(data, label)
    if suffix == ".csv":
        return SilhouetteTarget(_csv_points(p, label), label=label)
    if suffix == ".npy":
        try:
            arr = np.load(p, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise ValueError(f"{label}: not a readable .npy array ({' '.join(str(exc).split())})") from None
        if arr.ndim == 2 and arr.shape[1] == 2:
            return SilhouetteTarget(arr, label=label)
        return Positions(_positions(label, arr, cloth), label=label)
    if suffix in USD_SUFFIXES:
        from ..io.usd_read import read_animated_mesh

        try:
            _, frames, _, name = read_animated_mesh(p, prim)
        except ValueError as exc:
            raise ValueError(f"--target {exc}") from None
        return Positions(_positions(label, _nodes_of(frames[-1], cloth, f"{label}: mesh {name}"), cloth), label=label)
    raise ValueError(
        f"{label}: expected a .json target, a .npy array (n, 3) or (m, 2), a .csv of points (x, y) or a USD stage "
        f"({', '.join(USD_SUFFIXES)})"
    )


def _csv_points(p: Path, label: str) -> np.ndarray:
    """(m, 2) float64 of a CSV of x, y per line (a first line that is not numbers is a header)."""
    lines = [(k + 1, ln.split("#")[0].strip()) for k, ln in enumerate(p.read_text(encoding="utf-8").splitlines())]
    lines = [(k, ln) for k, ln in lines if ln]
    rows = []
    for j, (k, ln) in enumerate(lines):
        cells = [c.strip() for c in ln.split(",")]
        try:
            row = [float(c) for c in cells]
        except ValueError:
            if j == 0:
                continue  # a header
            raise ValueError(f"{label}: line {k}: {ln!r} is not two numbers x, y [m]") from None
        if len(row) != 2:
            raise ValueError(f"{label}: line {k}: {ln!r}: expected two columns x, y [m], got {len(row)}")
        rows.append(row)
    return as_float_array(f"{label}: silhouette", np.array(rows).reshape(-1, 2), (-1, 2))


def _positions(label: str, arr, cloth) -> np.ndarray:
    if cloth is None:
        return as_float_array(label, arr, (-1, 3))
    n = cloth.node_count
    try:
        return as_float_array(label, arr, (n, 3))
    except ValueError as exc:
        raise ValueError(f"{exc} (node positions [m] of the scene's {n} nodes)") from None


def _nodes_of(points: np.ndarray, cloth, label: str) -> np.ndarray:
    """Node positions from a mesh's points: through the source vertices of a cloth read from a mesh file, else
    the points themselves (a grid's output mesh lists its nodes in order)."""
    n = cloth.node_count
    vi = cloth.meta.get("vertex_index") if cloth.grid_shape is None else None
    if vi is not None and len(points) == len(vi):
        nodes = np.full((n, 3), np.nan)
        used = np.asarray(vi) >= 0
        nodes[np.asarray(vi)[used]] = points[used]
        return nodes
    if len(points) != n:
        also = f" ({len(vi)} source vertices)" if vi is not None else ""
        raise ValueError(f"{label}: {len(points)} points, but the scene's cloth has {n} nodes{also}")
    return points

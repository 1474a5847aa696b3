"""A builder for programmatic construction of a network; ``finalize(device)`` makes the :class:`Model`."""

from __future__ import annotations

import numpy as np

from .constraints import PrescribedMotion, RigidRotation, SpinUp
from .model import Model


class NetworkBuilder:
    """Collect nodes, edges, elbows, constraints and loads, then :meth:`finalize` to a Model.

    Example::

        b = NetworkBuilder()
        a = b.add_node((0, 0, 0), mass=0.0, pinned=True)
        c = b.add_node((1, 0, 0), mass=1.0)
        b.add_edge(a, c, stiffness=1e3)
        model = b.finalize("cpu")
    """

    def __init__(self, *, gravity=(0.0, 0.0, 0.0), damping: float = 0.0):
        self._x: list = []
        self._m: list = []
        self._pinned: list[int] = []
        self._forces: dict[int, np.ndarray] = {}
        self._edges: list = []
        self._k: list = []
        self._rest: list = []
        self._elbows: list = []
        self._j: list = []
        self._faces: list = []
        self.drivers: list = []
        self.gravity = gravity
        self.damping = damping
        self.elbow_policy = "all"
        self.elbow_stiffness: float | None = None
        """J [N m/rad] of policy-chosen elbows (when no elbow was added explicitly)."""

    @property
    def node_count(self) -> int:
        return len(self._x)

    @property
    def edge_count(self) -> int:
        return len(self._edges)

    def add_node(self, position, mass: float, *, pinned: bool = False, force=None) -> int:
        """Add a node at ``position`` [m] with ``mass`` [kg]; returns its index."""
        self._x.append(np.asarray(position, dtype=np.float64).reshape(3))
        self._m.append(float(mass))
        i = len(self._x) - 1
        if pinned:
            self._pinned.append(i)
        if force is not None:
            self._forces[i] = np.asarray(force, dtype=np.float64).reshape(3)
        return i

    def add_nodes(self, positions, masses) -> np.ndarray:
        """Add many nodes; ``masses`` scalar or per node. Returns their indices."""
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        mass = np.broadcast_to(np.asarray(masses, dtype=np.float64), (len(pos),))
        start = len(self._x)
        self._x.extend(pos)
        self._m.extend(mass.tolist())
        return np.arange(start, start + len(pos))

    def add_edge(self, a: int, b: int, stiffness: float, rest_length: float | None = None) -> int:
        """Add an edge between nodes ``a`` and ``b`` with K [N/m] (rest length defaults to the initial one)."""
        self._edges.append((int(a), int(b)))
        self._k.append(float(stiffness))
        self._rest.append(np.nan if rest_length is None else float(rest_length))
        return len(self._edges) - 1

    def add_edges(self, edges, stiffness) -> np.ndarray:
        e = np.asarray(edges).reshape(-1, 2)
        k = np.broadcast_to(np.asarray(stiffness, dtype=np.float64), (len(e),))
        start = len(self._edges)
        self._edges.extend(map(tuple, e.tolist()))
        self._k.extend(k.tolist())
        self._rest.extend([np.nan] * len(e))
        return np.arange(start, start + len(e))

    def add_elbow(self, node: int, p: int, q: int, stiffness: float) -> None:
        """Add the elbow [node; (p, q)] explicitly (edge indices; stored with p > q)."""
        p, q = max(p, q), min(p, q)
        self._elbows.append((int(node), int(p), int(q)))
        self._j.append(float(stiffness))

    def set_elbows(self, policy: str, stiffness: float) -> None:
        """Choose elbows by policy ("all", "straight", "none") with one J [N m/rad] for all of them."""
        self.elbow_policy, self.elbow_stiffness = policy, float(stiffness)

    def add_face(self, nodes) -> None:
        """A face for rendering (3 or 4 node indices)."""
        self._faces.append(tuple(int(i) for i in nodes))

    def pin(self, nodes) -> None:
        self._pinned.extend(int(i) for i in np.atleast_1d(nodes))

    def drive_rotation(self, nodes, angle=None, *, axis=(0.0, 0.0, 1.0), center=(0.0, 0.0, 0.0)) -> None:
        """Rheonomic nodes turned rigidly about an axis (eq. 28); ``angle`` defaults to eq. (52)'s SpinUp()."""
        self.drivers.append(RigidRotation(np.asarray(nodes), angle or SpinUp(), axis=axis, center=center))

    def drive(self, nodes, motion) -> None:
        """Rheonomic nodes following ``motion(t) -> (X, V)``."""
        self.drivers.append(PrescribedMotion(np.asarray(nodes), motion))

    def finalize(self, device=None, **kwargs) -> Model:
        """Check everything and build the Model on ``device``; extra keywords go to :meth:`Model.from_arrays`."""
        n = len(self._x)
        x = np.array(self._x, dtype=np.float64).reshape(-1, 3)
        edges = np.array(self._edges, dtype=np.int64).reshape(-1, 2)
        rest = np.array(self._rest, dtype=np.float64)
        rest_lengths = None
        if len(rest) and not np.isnan(rest).all():
            init = np.linalg.norm(x[edges[:, 1]] - x[edges[:, 0]], axis=1) if len(edges) else rest
            rest_lengths = np.where(np.isnan(rest), init, rest)
        if self._elbows:
            elbows, j = np.array(self._elbows, dtype=np.int64), np.array(self._j)
        else:
            elbows, j = self.elbow_policy, (self.elbow_stiffness or 0.0)
        forces = None
        if self._forces:
            forces = np.zeros((n, 3))
            for i, f in self._forces.items():
                forces[i] = f
        return Model.from_arrays(
            x, edges, np.array(self._m), np.array(self._k), j, elbows, device,
            rest_lengths=rest_lengths, pinned=np.array(self._pinned, dtype=np.int64), drivers=self.drivers,
            gravity=self.gravity, damping=self.damping, node_forces=forces,
            faces=np.array(self._faces, dtype=np.int64) if self._faces else None, **kwargs,
        )  # fmt: skip

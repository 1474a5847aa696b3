"""Cloth and drapery networks: grid and mesh builders, a cloth material and its mapping to m, K and J.

A builder returns a :class:`ClothNetwork` (plain NumPy arrays: positions, edges, faces, lumped node areas and the
per-edge stretch weights); ``net.model(material, device, pinned=..., gravity=...)`` makes the
:class:`~warpnet.Model`. Units are SI throughout: m, kg, N, s.

The mapping from a :class:`ClothMaterial` (areal density rho_A [kg/m^2], stretch stiffness k_s [N/m], bending
stiffness D [N m]) to the network, derived for a rectangular grid of spacing (hx, hy) and written per element so
that it also applies to non-uniform meshes:

* **Masses** m_i = rho_A A_i, with A_i the node's lumped area: 1/3 of every incident triangle, 1/4 of every
  incident quad (a rectangle split along either diagonal and averaged). sum(A_i) is the sheet's area.
* **Edges** K_e = k_s w_e with the dimensionless weight w_e = a_e / l_e^2, a_e = sum over the faces at the edge of
  (triangle area) or (quad area / 2). On a grid this is K = k_s hy/hx for an x-edge (k_s times the width hy it
  stands for over its length hx; half on the boundary rows), so a strip of width W pulled along x carries
  F = k_s W strain exactly (Poisson ratio 0, no shear stiffness: the quads are free to shear in-plane).
  On an equilateral triangle mesh the same formula gives an isotropic sheet of 2-D Young's modulus k_s and
  Poisson ratio 1/3 (a triangulated rectangular grid comes out ~20 % stiffer along its axes).
  ``grid(shear=True)`` adds both diagonals and uses the weights of :func:`_shear_grid_weights`, which make the
  lattice isotropic with 2-D Young's modulus k_s and Poisson ratio 1/3 (exact for any cell aspect < sqrt(3)).
* **Elbows** carry J = D (A_i / L_e) / (L_b c_i). A line of edges through node i bends by phi = kappa L_e,
  L_e = (l_p + l_q)/2, and stands for a strip of width A_i / L_e (hy on an x-line of a grid); as a beam of
  EI = D width over the length L_e it needs J = EI / L_e, which is D hy/hx on a grid, the chain-beam rule
  J = EI/h of :func:`warpnet.beams.chain_beam` applied to each grid line. L_b is the bending length: edges whose
  two ends are both pinned do not bend, so L_b counts only the others; at a clamp made of two pinned rows the
  clamp elbow gets L_b = L_e/2, i.e. J = 2 EI/h, the clamp correction of ``chain_beam``. c_i normalises nodes
  crossed by several lines: c_i = max over directions alpha of sum_lines cos^4(alpha_line - alpha), so the
  stiffest bending direction at the node carries exactly D (c = 1 on a grid, whose axes are then exact; 9/8 on an
  equilateral triangle mesh, which is then isotropic). Straight elbows carry no twist: a grid bent at 45 degrees
  to its axes is softer (D/2).
  With ``bending="all"`` every pair of edges at a node gets an elbow with the same formula. Non-straight elbows
  do not resist small out-of-plane bending (their unsigned angle changes only to second order), but they resist
  in-plane shear with a stiffness of the order of D: a weak shear, like a loose weave. For a membrane that resists
  shear properly use ``grid(shear=True)``.

Limitation: on an irregular triangle mesh few edge pairs are straight within ``straight_tol``, and the Payre
elbow with a kinked rest angle resists out-of-plane bending only at second order, so such meshes bend more easily
than D says. Grids (or meshes made of straight lines) represent D as derived above.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from . import ordering
from .model import Model
from .topology import as_float_array, as_index_array, edge_lengths, elbow_angles, elbow_apices, enumerate_elbows

SIDES = ("bottom", "top", "left", "right")
"""Grid boundaries: v = 0, v = max, u = 0, u = max (u along the first size axis, v along the second)."""
CORNERS = ("bottom-left", "bottom-right", "top-left", "top-right")
BENDING = ("straight", "all", "none")
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
_PLANES = {"xy": ((1.0, 0, 0), (0, 1.0, 0)), "xz": ((1.0, 0, 0), (0, 0, 1.0)), "yz": ((0, 1.0, 0), (0, 0, 1.0))}


def _positive(name: str, value, *, allow_zero: bool = False) -> float:
    v = float(value)
    ok = (v >= 0.0 if allow_zero else v > 0.0) and np.isfinite(v)
    if not ok:
        raise ValueError(f"{name} = {value!r}: must be finite and {'>=' if allow_zero else '>'} 0")
    return v


@dataclass(frozen=True)
class ClothMaterial:
    """A thin sheet, in SI units.

    Attributes:
        areal_density: rho_A, mass per unit area [kg/m^2] (cotton shirting ~0.1-0.2, denim ~0.4).
        stretch_stiffness: k_s, the 2-D Young's modulus E t [N/m]: the tension per unit width per unit strain.
        bending_stiffness: D, the flexural rigidity [N m] (bending moment per unit width per unit curvature;
            E t^3 / (12 (1 - nu^2)) for a plate). Woven cotton: ~1e-6 to 1e-4.
        bending: which elbows carry J: "straight" (pairs of edges with a rest angle within ``straight_tol`` of pi,
            the default), "all" (every pair; adds a weak in-plane shear stiffness) or "none".
        straight_tol: tolerance [rad] for a straight elbow.
    """

    areal_density: float
    stretch_stiffness: float
    bending_stiffness: float = 0.0
    bending: str = "straight"
    straight_tol: float = 1e-3

    def __post_init__(self):
        _positive("areal_density", self.areal_density)
        _positive("stretch_stiffness", self.stretch_stiffness)
        _positive("bending_stiffness", self.bending_stiffness, allow_zero=True)
        _positive("straight_tol", self.straight_tol)
        if self.bending not in BENDING:
            raise ValueError(f"bending = {self.bending!r}: expected one of {BENDING}")

    @classmethod
    def from_young(
        cls,
        E: float,
        thickness: float,
        poisson: float = 0.0,
        *,
        density: float | None = None,
        areal_density: float | None = None,
        **kwargs,
    ) -> ClothMaterial:
        """From a Young's modulus E [Pa], a thickness t [m] and a Poisson ratio: k_s = E t and
        D = E t^3 / (12 (1 - nu^2)). Give the mass as ``density`` [kg/m^3] (rho_A = rho t) or ``areal_density``
        [kg/m^2]; other keywords go to the constructor."""
        E, t = _positive("E", E), _positive("thickness", thickness)
        if not (-1.0 < poisson < 0.5):
            raise ValueError(f"poisson = {poisson!r}: must lie in (-1, 0.5)")
        if (density is None) == (areal_density is None):
            raise ValueError("give exactly one of density [kg/m^3] or areal_density [kg/m^2]")
        rho_a = _positive("density", density) * t if density is not None else areal_density
        return cls(rho_a, E * t, E * t**3 / (12.0 * (1.0 - poisson**2)), **kwargs)


@dataclass
class ClothNetwork:
    """A cloth's network as arrays, before any Warp device is involved. Build with :func:`grid` or
    :func:`from_mesh`; see the module docstring for how the material maps onto it."""

    positions: np.ndarray
    """Node positions [m], (n, 3) float64."""
    edges: np.ndarray
    """Unique mesh edges (B, E), B < E, (m, 2) int64."""
    faces: np.ndarray
    """Faces kept for rendering: (f, 4) quads for grids, (f, 3) triangles for meshes, int64."""
    node_area: np.ndarray
    """Lumped area A_i [m^2] per node, (n,)."""
    edge_weight: np.ndarray
    """K_e / k_s, dimensionless, (m,)."""
    grid_shape: tuple[int, int] | None = None
    """(nx, ny) for a grid, whose node (i, j) is index j nx + i; None for a mesh."""
    shear: bool = False
    """True if the grid has its diagonals."""
    meta: dict = field(default_factory=dict)
    """Builder parameters (for the record)."""

    @property
    def node_count(self) -> int:
        return len(self.positions)

    @property
    def edge_count(self) -> int:
        return len(self.edges)

    @property
    def total_area(self) -> float:
        """Sheet area [m^2]."""
        return float(self.node_area.sum())

    # -- material mapping ----------------------------------------------------------------------------------------
    def masses(self, material: ClothMaterial) -> np.ndarray:
        """m_i = rho_A A_i [kg], (n,)."""
        return material.areal_density * self.node_area

    def edge_stiffness(self, material: ClothMaterial) -> np.ndarray:
        """K_e = k_s w_e [N/m], (m,)."""
        return material.stretch_stiffness * self.edge_weight

    def elbows(self, policy: str = "straight", straight_tol: float = 1e-3) -> np.ndarray:
        """The (k, 3) elbows (i, p, q) of ``policy``, in the order the Model gets them."""
        return enumerate_elbows(self.positions, self.edges, policy, straight_tol)

    def elbow_stiffness(
        self, material: ClothMaterial, elbows: np.ndarray, pinned=None, straight_tol: float | None = None
    ) -> np.ndarray:
        """J [N m/rad] for each elbow of ``elbows`` (module docstring); ``pinned`` (indices or a boolean mask)
        marks the edges that cannot bend (both ends pinned)."""
        el = as_index_array("elbows", elbows, 3)
        if len(el) == 0:
            return np.zeros(0)
        tol = material.straight_tol if straight_tol is None else straight_tol
        ell = edge_lengths(self.positions, self.edges)
        i, p, q = el[:, 0], el[:, 1], el[:, 2]
        l_e = 0.5 * (ell[p] + ell[q])
        fixed = self._mask(pinned)
        bends = ~(fixed[self.edges[:, 0]] & fixed[self.edges[:, 1]])
        l_b = 0.5 * (ell[p] * bends[p] + ell[q] * bends[q])
        l_b = np.where(l_b > 0.0, l_b, l_e)  # an elbow with no bending edge never moves; any J will do
        straight = np.pi - elbow_angles(self.positions, self.edges, el) <= tol
        c = self._line_normalization(el[straight])
        return material.bending_stiffness * self.node_area[i] / (l_e * l_b * c[i])

    def model(self, material: ClothMaterial, device=None, elbows=None, **kwargs) -> Model:
        """The :class:`~warpnet.Model` of this cloth in ``material``.

        ``elbows`` overrides ``material.bending`` ("straight", "all", "none" or a (k, 3) array); other keywords go
        to :meth:`warpnet.Model.from_arrays` (pinned, gravity [m/s^2], damping [1/s], velocities, drivers...).
        """
        policy = material.bending if elbows is None else elbows
        el = self.elbows(policy, material.straight_tol) if isinstance(policy, str) else as_index_array(
            "elbows", policy, 3)  # fmt: skip
        j = self.elbow_stiffness(material, el, kwargs.get("pinned"))
        kwargs.setdefault("faces", self.faces)
        return Model.from_arrays(
            self.positions, self.edges, self.masses(material), self.edge_stiffness(material), j, el, device,
            straight_tol=material.straight_tol, **kwargs,
        )  # fmt: skip

    # -- node selections -----------------------------------------------------------------------------------------
    def boundary(self, side: str) -> np.ndarray:
        """Node indices of a grid side ("bottom", "top", "left", "right"), corners included."""
        nx, ny = self._grid("boundary")
        idx = np.arange(nx * ny).reshape(ny, nx)
        rows = {"bottom": idx[0], "top": idx[-1], "left": idx[:, 0], "right": idx[:, -1]}
        if side not in rows:
            raise ValueError(f"side = {side!r}: expected one of {SIDES}")
        return rows[side].copy()

    def corner(self, name: str) -> int:
        """Node index of a grid corner ("bottom-left", "bottom-right", "top-left", "top-right")."""
        nx, ny = self._grid("corner")
        if name not in CORNERS:
            raise ValueError(f"corner = {name!r}: expected one of {CORNERS}")
        v, u = name.split("-")
        return (0 if v == "bottom" else ny - 1) * nx + (0 if u == "left" else nx - 1)

    def nodes_in_box(self, lower, upper) -> np.ndarray:
        """Nodes with lower <= X <= upper componentwise [m]."""
        lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        return np.flatnonzero(((self.positions >= lo) & (self.positions <= hi)).all(axis=1))

    # -- helpers -------------------------------------------------------------------------------------------------
    def _grid(self, what: str) -> tuple[int, int]:
        if self.grid_shape is None:
            raise ValueError(f"{what}: only a grid network has named sides and corners (use node indices)")
        return self.grid_shape

    def _mask(self, pinned) -> np.ndarray:
        mask = np.zeros(self.node_count, dtype=bool)
        if pinned is not None:
            pin = np.asarray(pinned)
            if pin.dtype == bool:
                mask |= pin.reshape(-1)
            else:
                mask[pin.reshape(-1).astype(np.int64)] = True
        return mask

    def _line_normalization(self, straight: np.ndarray) -> np.ndarray:
        """c_i = max_alpha sum over the straight lines at i of cos^4(angle to alpha); 1 where no line."""
        c = np.ones(self.node_count)
        if len(straight) == 0:
            return c
        ijk = elbow_apices(straight, self.edges)
        d = self.positions[ijk[:, 1]] - self.positions[ijk[:, 2]]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        normal = _node_normals(self.positions, self.faces)[ijk[:, 0]]
        # Angles measured in the tangent plane from the first line at each node, so that a grid axis is alpha = 0.
        nodes, first = np.unique(ijk[:, 0], return_index=True)
        e1 = d[first[np.searchsorted(nodes, ijk[:, 0])]]
        e2 = np.cross(normal, e1)
        bad = np.linalg.norm(e2, axis=1) < 1e-12 * np.linalg.norm(normal, axis=1).max()
        if bad.any():  # no usable normal (a node on no face): any plane through the first line
            helper = np.where(np.abs(e1[bad, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
            e2[bad] = np.cross(e1[bad], helper)
        e2 /= np.linalg.norm(e2, axis=1, keepdims=True)
        a = np.arctan2(np.einsum("ij,ij->i", d, e2), np.einsum("ij,ij->i", d, e1))
        best = np.zeros(self.node_count)
        for alpha in np.linspace(0.0, np.pi, 180, endpoint=False):
            s = np.zeros(self.node_count)
            np.add.at(s, ijk[:, 0], np.cos(a - alpha) ** 4)
            best = np.maximum(best, s)
        has = best > 0
        c[has] = best[has]
        return c


def _node_normals(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unnormalised), from triangles or quads (cross product of the diagonals)."""
    if faces.shape[1] == 3:
        fn = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])
    else:
        fn = np.cross(x[faces[:, 2]] - x[faces[:, 0]], x[faces[:, 3]] - x[faces[:, 1]])
    n = np.zeros_like(x)
    for k in range(faces.shape[1]):
        np.add.at(n, faces[:, k], fn)
    return n


def _frame(orientation) -> np.ndarray:
    """(3, 3) rows (U, V, N): the grid's u and v axes and its normal."""
    if isinstance(orientation, str):
        if orientation not in _PLANES:
            raise ValueError(f"orientation = {orientation!r}: expected one of {tuple(_PLANES)} or a 3x3 frame")
        u, v = (np.array(a) for a in _PLANES[orientation])
        return np.array([u, v, np.cross(u, v)])
    f = as_float_array("orientation", orientation, (3, 3))
    if not np.allclose(f @ f.T, np.eye(3), atol=1e-6):
        raise ValueError(f"orientation: the rows (u, v, normal) must be orthonormal, got {f.tolist()}")
    return f


def _shear_grid_weights(hx: float, hy: float) -> tuple[float, float, float]:
    """Per-cell K / k_s of (an x-edge, a y-edge, a diagonal) that make a grid with crossed diagonals isotropic.

    A central-force lattice of cell hx x hy, with per-cell spring constants K_x, K_y (one spring each) and K_d (two
    diagonals of length L), has the Cauchy-Born membrane stiffness C_abcd = sum K l^2 n_a n_b n_c n_d / (hx hy):
    C_1212 = C_1122 = 2 K_d hx hy / L^2 and C_1111 = (K_x hx^2 + 2 K_d hx^4 / L^2) / (hx hy). An isotropic sheet
    of 2-D Young's modulus k_s and Poisson ratio 1/3 (the only one with C_1122 = C_1212) has C_1212 = 3 k_s / 8 and
    C_1111 = 9 k_s / 8, hence K_d = 3 k_s L^2 / (16 hx hy) and K_x = k_s (hy/hx) (9/8 - 3 hx^2 / (8 hy^2)).
    """
    if not (hx * hx < 3.0 * hy * hy and hy * hy < 3.0 * hx * hx):
        raise ValueError(f"shear=True needs a cell aspect hx/hy in (1/sqrt(3), sqrt(3)); got hx = {hx}, hy = {hy}")
    kx = (hy / hx) * (9.0 / 8.0 - 3.0 * hx * hx / (8.0 * hy * hy))
    ky = (hx / hy) * (9.0 / 8.0 - 3.0 * hy * hy / (8.0 * hx * hx))
    kd = 3.0 * (hx * hx + hy * hy) / (16.0 * hx * hy)
    return kx, ky, kd


def grid(
    nx: int,
    ny: int,
    size=(1.0, 1.0),
    *,
    origin=(0.0, 0.0, 0.0),
    orientation="xy",
    shear: bool = False,
) -> ClothNetwork:
    """A rectangular sheet of nx x ny nodes spanning ``size`` = (w, h) [m] from ``origin`` [m].

    ``orientation`` is a plane ("xy": u = x, v = y; "xz": u = x, v = z, a vertical sheet; "yz") or a 3x3 array of
    orthonormal rows (u axis, v axis, normal). Node (i, j), at origin + i hx u + j hy v, is index j nx + i; its
    sides are "bottom" (j = 0), "top", "left" (i = 0), "right". Faces are quads wound (u, v) counter-clockwise.
    ``shear`` adds both diagonals of every cell (isotropic membrane, Poisson ratio 1/3; module docstring).
    """
    nx, ny = int(nx), int(ny)
    if nx < 2 or ny < 2:
        raise ValueError(f"grid: need nx, ny >= 2 nodes, got ({nx}, {ny})")
    w, h = (_positive(f"size[{k}]", s) for k, s in enumerate(np.asarray(size, dtype=float).reshape(2)))
    frame = _frame(orientation)
    o = as_float_array("origin", np.asarray(origin, dtype=float).reshape(1, 3), (1, 3))[0]
    hx, hy = w / (nx - 1), h / (ny - 1)
    j, i = np.divmod(np.arange(nx * ny), nx)
    x = o + np.outer(i * hx, frame[0]) + np.outer(j * hy, frame[1])
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.column_stack([a, b, c, d])
    horiz = np.column_stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()])
    vert = np.column_stack([idx[:-1, :].ravel(), idx[1:, :].ravel()])
    # Cells adjacent to each edge: 2 inside, 1 on the boundary rows/columns (which stand for half a width).
    h_cells = np.repeat(np.where((np.arange(ny) == 0) | (np.arange(ny) == ny - 1), 1.0, 2.0), nx - 1)
    v_cells = np.tile(np.where((np.arange(nx) == 0) | (np.arange(nx) == nx - 1), 1.0, 2.0), ny - 1)
    if shear:
        kx, ky, kd = _shear_grid_weights(hx, hy)
    else:
        kx, ky, kd = hy / hx, hx / hy, 0.0
    edges = [horiz, vert]
    weight = [0.5 * kx * h_cells, 0.5 * ky * v_cells]  # each cell gives half its per-cell spring to each x-edge
    if shear:
        edges += [np.column_stack([a, c]), np.column_stack([b, d])]
        weight += [np.full(len(a), kd), np.full(len(a), kd)]
    area = np.zeros(nx * ny)
    for k in range(4):
        np.add.at(area, faces[:, k], 0.25 * hx * hy)
    return ClothNetwork(
        positions=x, edges=np.concatenate(edges).astype(np.int64), faces=faces.astype(np.int64), node_area=area,
        edge_weight=np.concatenate(weight), grid_shape=(nx, ny), shear=bool(shear),
        meta=dict(builder="grid", nx=nx, ny=ny, size=(w, h), spacing=(hx, hy), frame=frame.tolist()),
    )  # fmt: skip


def from_mesh(source, *, prim_path: str | None = None, weld: bool = True, reorder: bool = True) -> ClothNetwork:
    """A cloth from a triangle/polygon mesh: a file path, a (vertices [m], faces) pair, or an object with
    ``vertices`` and ``faces`` (a ``trimesh.Trimesh``).

    OBJ/PLY/STL/OFF/GLB... are read by trimesh (``pip install warpnet[mesh]``); .usd/.usda/.usdc/.usdz by usd-core:
    the ``UsdGeom.Mesh`` at ``prim_path`` (default: the first one), its points taken at the earliest time, in world
    space and meters (the stage's metersPerUnit). Polygons are triangulated as fans. With ``weld`` coincident
    vertices (within 1e-9 of the mesh size) are merged, so seams of UV-split files do not cut the cloth. Vertices
    used by no face are dropped, as are faces that repeat a vertex.

    With ``reorder`` (the default) the nodes are then renumbered along a Morton curve
    (:func:`warpnet.ordering.morton_order`) and the edges sorted by (B, E), so that the edge and elbow kernels
    touch memory nearly in order whatever the file's vertex order (a random order costs ~1.8x per substep at
    256^2 nodes on the CPU; docs/benchmarks.md, "Node ordering"). ``reorder=False`` keeps the source's order.
    Either way ``net.meta["vertex_index"]`` maps each source vertex to its node (-1 if dropped), e.g. to pin
    vertices chosen by their index in the file: ``pinned=net.meta["vertex_index"][file_indices]``.
    """
    if isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        if not os.path.exists(path):
            raise FileNotFoundError(f"mesh file not found: {path}")
        if os.path.splitext(path)[1].lower() in USD_SUFFIXES:
            verts, tris = _read_usd(path, prim_path)
        else:
            verts, tris = _read_trimesh(path)
        label = path
    else:
        if hasattr(source, "vertices") and hasattr(source, "faces"):
            verts, faces = source.vertices, source.faces
        else:
            verts, faces = source
        verts = as_float_array("vertices", verts, (-1, 3))
        faces = np.asarray(faces)
        if faces.ndim != 2 or faces.shape[1] < 3:
            raise ValueError(f"faces: expected an (f, k >= 3) integer array, got shape {faces.shape}")
        faces = as_index_array("faces", faces, faces.shape[1])
        bad = np.flatnonzero((faces < 0).any(axis=1) | (faces >= len(verts)).any(axis=1))
        if len(bad):
            raise ValueError(f"faces[{bad[0]}] = {faces[bad[0]].tolist()}: vertex index out of range")
        tris = _fan(faces.ravel(), np.full(len(faces), faces.shape[1]))
        label = "arrays"
    return _from_triangles(verts, tris, weld, label, reorder)


def _fan(indices: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Fan triangulation (v0, v_k, v_k+1) of polygons given as flat indices and per-face vertex counts."""
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.cumsum(counts) - counts
    ntri = np.maximum(counts - 2, 0)
    face = np.repeat(np.arange(len(counts)), ntri)
    k = np.arange(ntri.sum()) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    s = starts[face]
    return np.column_stack([indices[s], indices[s + k + 1], indices[s + k + 2]]).astype(np.int64)


def _read_trimesh(path: str):
    try:
        import trimesh  # lazy: only mesh files need it
    except ImportError as exc:
        raise ImportError(f"reading {path!r} needs trimesh: pip install warpnet[mesh]") from exc
    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def _read_usd(path: str, prim_path: str | None):
    from pxr import Usd, UsdGeom  # lazy: importing warpnet.cloth must not need usd-core

    stage = Usd.Stage.Open(path)
    if stage is None:
        raise ValueError(f"{path}: cannot open as a USD stage")
    if prim_path is not None:
        prim = stage.GetPrimAtPath(prim_path)
        if not prim or not prim.IsA(UsdGeom.Mesh):
            raise ValueError(f"{path}: no UsdGeom.Mesh at {prim_path!r}")
    else:
        prim = next((p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)), None)
        if prim is None:
            raise ValueError(f"{path}: no UsdGeom.Mesh prim in the stage")
    mesh = UsdGeom.Mesh(prim)
    t = Usd.TimeCode.EarliestTime()
    pts, counts, idx = (a.Get(t) for a in (mesh.GetPointsAttr(), mesh.GetFaceVertexCountsAttr(),
                                             mesh.GetFaceVertexIndicesAttr()))  # fmt: skip
    if pts is None or counts is None or idx is None:
        raise ValueError(f"{path}: mesh {prim.GetPath()} lacks points, faceVertexCounts or faceVertexIndices")
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    world = np.asarray(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(t), dtype=np.float64)
    pts = (np.column_stack([pts, np.ones(len(pts))]) @ world)[:, :3]  # USD matrices act on row vectors
    pts *= UsdGeom.GetStageMetersPerUnit(stage)
    idx = np.asarray(idx, dtype=np.int64)
    tris = _fan(idx, np.asarray(counts, dtype=np.int64))
    if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
        tris = tris[:, ::-1].copy()
    return pts, tris


def _from_triangles(verts: np.ndarray, tris: np.ndarray, weld: bool, label: str, reorder: bool) -> ClothNetwork:
    vertex_index = np.arange(len(verts), dtype=np.int64)  # source vertex -> node, composed through each renumbering
    if len(verts) and weld:
        scale = max(float(np.ptp(verts, axis=0).max()), 1e-300)
        key = np.round(verts / (1e-9 * scale))
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        order = np.argsort(first)  # keep the vertices in the order of their first occurrence
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        vertex_index = rank[inverse.reshape(-1)]
        verts, tris = verts[first[order]], vertex_index[tris]
    tris = tris[(tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])]
    if len(tris) == 0:
        raise ValueError(f"{label}: the mesh has no (non-degenerate) triangle")
    used = np.unique(tris)
    remap = np.full(len(verts), -1)
    remap[used] = np.arange(len(used))
    verts, tris = verts[used], remap[tris]
    vertex_index = remap[vertex_index]
    if reorder:
        # Renumber here, before anything indexed by node or edge (node_area, edges, edge_weight) is computed, so
        # that all of it comes out in the new order by construction; np.unique below then yields the edges sorted
        # by (B, E) in the new numbering, as ordering.reorder would. The triangles keep their row order and winding.
        verts, _, tris, new_index = ordering.reorder(verts, np.zeros((0, 2), dtype=np.int64), tris)
        vertex_index = np.where(vertex_index >= 0, new_index[np.maximum(vertex_index, 0)], -1)
    area2 = np.cross(verts[tris[:, 1]] - verts[tris[:, 0]], verts[tris[:, 2]] - verts[tris[:, 0]])
    area_t = 0.5 * np.linalg.norm(area2, axis=1)
    node_area = np.zeros(len(verts))
    for k in range(3):
        np.add.at(node_area, tris[:, k], area_t / 3.0)
    flat = np.flatnonzero(node_area <= 0.0)
    if len(flat):
        src = int(np.flatnonzero(vertex_index == flat[0])[0])  # name the source's vertex, not the renumbered node
        raise ValueError(f"{label}: vertex {src} touches only zero-area triangles (a free node needs a mass)")
    pairs = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    edges, inv = np.unique(pairs, axis=0, return_inverse=True)
    a_e = np.zeros(len(edges))
    np.add.at(a_e, inv.reshape(-1), np.tile(area_t, 3))
    weight = a_e / edge_lengths(verts, edges) ** 2
    return ClothNetwork(positions=verts, edges=edges.astype(np.int64), faces=tris, node_area=node_area,
                        edge_weight=weight, meta=dict(builder="mesh", source=label, reordered=bool(reorder),
                                                      vertex_index=vertex_index))  # fmt: skip


def critical_time_step(model: Model) -> float:
    """An estimate of the explicit stability limit 2 / omega_max [s] of ``model``'s substep.

    omega_max^2 is bounded (Gershgorin) by the largest row sum of |M^-1 K| over the free nodes: an edge adds
    2 K |n_c| |n|_1 to the row of component c of each end (n its unit vector), an elbow adds J |g_a| sum_b |g_b|
    with g the gradient of its angle (|g| = 1/l at a far end, up to 1/l_p + 1/l_q at the apex). On a chain of
    equal masses this is exactly omega_max = 2 sqrt(K/m). Contact and wind terms are not included.
    """
    x, e = model.initial_positions, model.edges
    free = ~model.pinned & (model.node_mass_np > 0)
    inv_m = np.where(free, 1.0 / np.where(model.node_mass_np > 0, model.node_mass_np, 1.0), 0.0)
    row = np.zeros((model.node_count, 3))
    if len(e):
        d = x[e[:, 1]] - x[e[:, 0]]
        n = d / np.linalg.norm(d, axis=1, keepdims=True)
        r = 2.0 * model.edge_stiffness_np[:, None] * np.abs(n) * np.abs(n).sum(axis=1, keepdims=True)
        np.add.at(row, e[:, 0], r)
        np.add.at(row, e[:, 1], r)
    if model.elbow_count:
        ijk = model.elbow_nodes_np
        ell = edge_lengths(x, e)
        gp, gq = 1.0 / ell[model.elbows[:, 1]], 1.0 / ell[model.elbows[:, 2]]
        total = 2.0 * (gp + gq)
        j = model.elbow_stiffness_np
        for node, g in ((ijk[:, 0], gp + gq), (ijk[:, 1], gp), (ijk[:, 2], gq)):
            np.add.at(row, node, (j * g * total)[:, None])
    lam = (row * inv_m[:, None]).max()
    return float("inf") if lam <= 0 else 2.0 / float(np.sqrt(lam))

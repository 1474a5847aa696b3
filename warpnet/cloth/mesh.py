"""Mesh helpers shared by the cloth builders, wind and output: triangulation, areas, lumping, normals; sphere, box
and disk meshes."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..core.checks import face_array, fits_in_memory, positive, vec3


def triangles(faces, node_count: int) -> np.ndarray:
    """(f, 3) triangles of ``faces`` ((f, 3) triangles or (f, 4) quads, split along (a, c)), checked, int32."""
    arr = face_array("faces", faces, node_count)
    if arr.shape[1] == 4:  # quads (a, b, c, d) -> triangles (a, b, c), (a, c, d)
        arr = np.concatenate([arr[:, [0, 1, 2]], arr[:, [0, 2, 3]]])
    return arr.astype(np.int32)


def triangle_areas(positions: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Area [m^2] of every triangle, (f,)."""
    x = np.asarray(positions, dtype=np.float64)
    return 0.5 * np.linalg.norm(np.cross(x[tris[:, 1]] - x[tris[:, 0]], x[tris[:, 2]] - x[tris[:, 0]]), axis=1)


def lumped_areas(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """A third of the area [m^2] of every incident triangle (quads split in two), per node: NumPy (n,)."""
    tri = triangles(faces, len(positions))
    return np.bincount(
        tri.reshape(-1), weights=np.repeat(triangle_areas(positions, tri) / 3.0, 3), minlength=len(positions)
    )


def fan_triangulate(indices: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Fan triangulation (v0, v_k, v_k+1) of polygons given as flat indices and per-face vertex counts."""
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.cumsum(counts) - counts
    ntri = np.maximum(counts - 2, 0)
    face = np.repeat(np.arange(len(counts)), ntri)
    k = np.arange(ntri.sum()) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    s = starts[face]
    return np.column_stack([indices[s], indices[s + k + 1], indices[s + k + 2]]).astype(np.int64)


def check_polygons(label: str, points, indices, counts, *, merge: float | None = None) -> None:
    """Refuse, with a ``ValueError`` naming the face and its vertices, a polygon (4 or more vertices) that the fan
    triangulation of :func:`fan_triangulate` cannot represent: one with a non-finite vertex, one of zero net area
    (its Newell normal, the sum of p_i x p_i+1, vanishes: a figure-8), or one whose fan folds over (a triangle of
    zero or negative area along that normal: a self-intersecting polygon, or a concave one whose first vertex does
    not see all the others). Left to the sheet terms, such a face makes overlapping triangles of opposite normals.
    Fan triangles that repeat a vertex, or whose vertices lie within ``merge`` [m] (the welding distance) of each
    other, are dropped by the builder and not checked."""
    counts, idx = np.asarray(counts, dtype=np.int64), np.asarray(indices, dtype=np.int64)
    x = np.asarray(points, dtype=np.float64)
    if not len(counts) or counts.max() < 4:
        return
    starts = np.cumsum(counts) - counts
    corner = x[idx]
    bad = ~np.isfinite(corner).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        f = int(np.searchsorted(np.cumsum(counts), k, side="right"))
        raise ValueError(f"{label}: face {f} = {_face(idx, starts, counts, f)}: vertex {idx[k]} is not finite")
    rel = corner - np.repeat(corner[starts], counts, axis=0)  # about each face's first vertex, for accuracy
    succ = np.arange(len(idx)) + 1
    succ[starts + counts - 1] = starts
    newell = np.add.reduceat(np.cross(rel, rel[succ]), starts, axis=0)  # twice the vector area of every face
    tol = 1e-12 * np.maximum.reduceat(np.einsum("ij,ij->i", rel, rel), starts)  # of the squared size
    nlen = np.linalg.norm(newell, axis=1)
    tri = fan_triangulate(idx, counts)
    face = np.repeat(np.arange(len(counts)), np.maximum(counts - 2, 0))
    p0 = x[tri[:, 0]]
    d1, d2 = x[tri[:, 1]] - p0, x[tri[:, 2]] - p0
    area2 = np.einsum("ij,ij->i", np.cross(d1, d2), newell[face]) / np.maximum(nlen, 1e-300)[face]
    bad = np.flatnonzero((counts[face] >= 4) & ~(area2 > tol[face]))
    if len(bad):  # dropped by the builder: a repeated vertex, or vertices that welding merges
        t = tri[bad]
        drop = (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 0] == t[:, 2])
        if merge is not None:
            a, b = d1[bad], d2[bad]
            drop |= np.minimum(np.minimum((a * a).sum(1), (b * b).sum(1)), ((a - b) ** 2).sum(1)) <= merge**2
        bad = bad[~drop]
    if not len(bad):
        return
    k = bad[0]
    f, fan = face[k], f"its fan triangulation from vertex {tri[k, 0]}"
    shown = f"{label}: face {f} = {_face(idx, starts, counts, f)}"
    if not nlen[f] > tol[f]:
        raise ValueError(f"{shown}: zero net area (a self-intersecting polygon); split it into triangles")
    if abs(area2[k]) <= tol[f]:
        raise ValueError(
            f"{shown}: {fan} has a triangle {tri[k].tolist()} of zero area (its vertices in a line); split the face "
            "or start it at another vertex"
        )
    raise ValueError(
        f"{shown}: {fan} folds over: the triangle {tri[k].tolist()} has negative area ({0.5 * area2[k]:.3g} m^2 "
        "along the face's normal), a self-intersecting or concave polygon; split it into triangles or convex faces"
    )


def _face(idx: np.ndarray, starts: np.ndarray, counts: np.ndarray, f: int) -> list[int]:
    return idx[starts[f] : starts[f] + counts[f]].tolist()


def node_normals(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unnormalised), from triangles or quads (cross product of the diagonals)."""
    if faces.shape[1] == 3:
        fn = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])
    else:
        fn = np.cross(x[faces[:, 2]] - x[faces[:, 0]], x[faces[:, 3]] - x[faces[:, 1]])
    n = np.zeros_like(x)
    for k in range(faces.shape[1]):
        np.add.at(n, faces[:, k], fn)
    return n


def sphere_mesh(center=(0.0, 0.0, 0.0), radius: float = 1.0, n_lon: int = 64, n_lat: int = 32):
    """A closed UV sphere: (points (n, 3) [m], triangles (f, 3) counter-clockwise seen from outside). Its vertices
    lie on the sphere, so its faces lie up to radius (1 - cos(pi / n_lon)) inside it."""
    theta = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]  # polar angle of the rings, poles excluded
    phi = np.linspace(0.0, 2.0 * np.pi, n_lon, endpoint=False)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring = np.stack([st * np.cos(phi), st * np.sin(phi), np.broadcast_to(ct, (len(theta), n_lon))], axis=-1)
    pts = np.concatenate([[[0.0, 0.0, 1.0]], ring.reshape(-1, 3), [[0.0, 0.0, -1.0]]])
    idx = 1 + np.arange((n_lat - 1) * n_lon).reshape(n_lat - 1, n_lon)
    nxt = np.roll(idx, -1, axis=1)
    south = len(pts) - 1
    tris = [np.column_stack([np.zeros(n_lon, np.int64), idx[0], nxt[0]])]
    a, b, c, d = idx[:-1].ravel(), idx[1:].ravel(), nxt[1:].ravel(), nxt[:-1].ravel()
    tris += [np.column_stack([a, b, c]), np.column_stack([a, c, d])]
    tris += [np.column_stack([idx[-1], np.full(n_lon, south), nxt[-1]])]
    return np.asarray(center, dtype=np.float64) + radius * pts, np.concatenate(tris).astype(np.int64)


def box_mesh(center=(0.0, 0.0, 0.0), half_extents=(0.5, 0.5, 0.5)):
    """A closed axis-aligned box: (8 points [m], 12 triangles counter-clockwise seen from outside)."""
    c, h = np.asarray(center, dtype=np.float64), np.asarray(half_extents, dtype=np.float64)
    corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], dtype=np.float64)
    quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    return c + h * corners, np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])


def disk_mesh(radius: float, spacing: float, held_radius: float = 0.0, center=(0.0, 0.0, 0.0)):
    """A flat horizontal disk of ``radius`` [m] about ``center`` [m]: (points (n, 3), triangles (f, 3) wound
    counter-clockwise seen from +z). Its nodes lie on concentric rings, one at ``held_radius`` (when > 0) and one on
    the rim, the rings spaced by at most ``spacing`` [m] and each ring's nodes by about ``spacing``, neighbouring
    rings staggered by half a pitch; triangulated by Delaunay (near-equilateral triangles of side ~ ``spacing``)."""
    from scipy.spatial import Delaunay

    radius, spacing = positive("radius", radius), positive("spacing", spacing)
    held_radius = positive("held_radius", held_radius, allow_zero=True)
    if not held_radius < radius:
        raise ValueError(f"held_radius = {held_radius!r}: must be < radius = {radius!r}")
    nodes = 3.7 * (radius / spacing) ** 2  # pi r^2 / (sqrt(3)/2 spacing^2), a little over
    fits_in_memory(f"disk_mesh(spacing = {spacing!r})", 2000 * nodes, "the disk")  # network.BYTES_PER_NODE
    bounds = [0.0, held_radius, radius] if held_radius > 0.0 else [0.0, radius]
    radii = np.concatenate(
        [
            np.linspace(r0, r1, max(1, math.ceil((r1 - r0) / spacing - 1e-9)) + 1)[1:]
            for r0, r1 in itertools.pairwise(bounds)
        ]
    )
    rings = [np.zeros((1, 2))]
    for k, r in enumerate(radii):
        m = max(6, round(2.0 * math.pi * r / spacing))
        phi = 2.0 * math.pi * (np.arange(m) + 0.5 * (k % 2)) / m
        rings.append(r * np.column_stack([np.cos(phi), np.sin(phi)]))
    p = np.concatenate(rings)
    tri = Delaunay(p).simplices.astype(np.int64)
    d1, d2 = p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]]
    cw = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] < 0.0
    tri[cw] = tri[cw][:, ::-1]
    return np.column_stack([p, np.zeros(len(p))]) + vec3("center", center), tri

"""Cloth networks from triangle and polygon meshes: files read by trimesh (OBJ, PLY, STL, ...) or usd-core
(``UsdGeom.Mesh``), or arrays; welding, triangulation and Morton renumbering. The source's own topology, UVs and
transforms are kept in ``net.meta["sources"]`` (:class:`~warpnet.io.usd_read.SourceMesh`) so that an output can be
written back in the source's terms (:class:`~warpnet.io.usd.UsdExporter` ``source=``)."""

from __future__ import annotations

import os

import numpy as np

from ..core.checks import as_float_array, as_index_array
from ..core.topology import edge_lengths
from ..io.usd_read import SourceMesh, error_gist, identifier
from . import ordering
from .mesh import check_polygons, fan_triangulate, lumped_areas, triangle_areas
from .network import ClothNetwork

USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")


def from_mesh(
    source,
    *,
    prim_path: str | list[str] | None = None,
    weld: bool = True,
    reorder: bool = True,
    pin_primvar: str | None = None,
    pin_subset: str | None = None,
) -> ClothNetwork:
    """A cloth from a triangle/polygon mesh: a file path, a (vertices [m], faces) pair, or an object with
    ``vertices`` and ``faces`` (a ``trimesh.Trimesh``).

    OBJ/PLY/STL/OFF/GLB... are read by trimesh (``pip install warpnet[mesh]``); .usd/.usda/.usdc/.usdz by usd-core:
    the ``UsdGeom.Mesh`` at ``prim_path`` (default: the first one; a list of paths makes one cloth of several prims,
    welded where they touch), its points taken at the earliest time, in world space and meters (the stage's
    metersPerUnit). Polygons (quads, n-gons) are triangulated as fans for the physics only: ``net.meta["sources"]``
    keeps every source mesh's faces, UVs (``primvars:st`` in any interpolation, indexed or not; OBJ/PLY UVs read
    by trimesh) and transform. ``pin_primvar`` / ``pin_subset`` (USD) name a primvar (points whose value is > 0)
    or a ``GeomSubset`` of faces or points to pin: their nodes are ``net.meta["pinned"]``. With ``weld`` coincident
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
        if os.path.splitext(path)[1].lower() not in USD_SUFFIXES and (
            pin_primvar is not None or pin_subset is not None or prim_path is not None
        ):
            raise ValueError(f"{path}: prim_path, pin_primvar and pin_subset apply to USD files only")
        sources, verts, tris, pins = _read_file(path, prim_path, pin_primvar, pin_subset)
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
        tris = fan_triangulate(faces.ravel(), np.full(len(faces), faces.shape[1]))
        label = "arrays"
        sources = [
            SourceMesh(
                name="Mesh",
                file=label,
                path=None,
                point_count=len(verts),
                face_counts=np.full(len(faces), faces.shape[1], dtype=np.int64),
                face_indices=faces.ravel().astype(np.int64),
                points=verts,
            )
        ]
        pins = None
    merge = 1e-9 * float(np.ptp(verts, axis=0).max()) if weld and len(verts) else None  # as from_triangles welds
    for src in sources:  # before any numerical work: the faces that their fan triangulation cannot represent
        name = f"{src.file}: mesh {src.path}" if src.path else src.file
        check_polygons(name, src.points, src.face_indices, src.face_counts, merge=merge)
    net = from_triangles(verts, tris, weld, label, reorder)
    net.meta["sources"] = sources
    if pins is not None:
        nodes = net.meta["vertex_index"][pins]
        net.meta["pinned"] = np.unique(nodes[nodes >= 0])
    return net


class MeshFileError(ValueError):
    """A mesh file that cannot be read or holds an invalid mesh; the message names the file."""


def _read_file(path: str, prim_path, pin_primvar, pin_subset):
    """(sources, vertices, triangles, pins) of a mesh file, checked; a parser failure is a :class:`MeshFileError`."""
    if os.path.isdir(path):
        raise MeshFileError(f"{path}: a folder, not a mesh file")
    usd = os.path.splitext(path)[1].lower() in USD_SUFFIXES
    try:
        if usd:
            sources, verts, tris, pins = _read_usd(path, prim_path, pin_primvar, pin_subset)
        else:
            (sources, verts, tris), pins = read_trimesh(path), None
    except (MeshFileError, ImportError, FileNotFoundError):
        raise
    except ValueError as exc:  # the USD reader's own messages start with the file name
        raise MeshFileError(str(exc) if str(exc).startswith(path) else f"{path}: {error_gist(exc)}") from None
    except Exception as exc:  # parsers raise anything on a bad file: IndexError, UnicodeDecodeError, Tf.ErrorException
        raise MeshFileError(f"{path}: cannot read as a {'USD' if usd else 'mesh'} file: {error_gist(exc)}") from exc
    try:
        verts = as_float_array("vertices", verts, (-1, 3))
        tris = as_index_array("faces", tris, 3)
        bad = np.flatnonzero((tris < 0).any(axis=1) | (tris >= len(verts)).any(axis=1))
        if len(bad):
            raise ValueError(
                f"faces[{bad[0]}] = {tris[bad[0]].tolist()}: vertex index out of range for {len(verts)} vertices"
            )
    except ValueError as exc:
        raise MeshFileError(f"{path}: {exc}") from None
    return sources, verts, tris, pins


def read_trimesh(path: str):
    try:
        import trimesh  # lazy: only mesh files need it
    except ImportError as exc:
        raise ImportError(f"reading {path!r} needs trimesh: pip install warpnet[mesh]") from exc
    mesh = trimesh.load(path, force="mesh", process=False)
    verts, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
    if faces.size == 0:
        raise MeshFileError(f"{path}: no faces in the file (a cloth needs triangles or polygons)")
    uv = getattr(mesh.visual, "uv", None)
    uv = None if uv is None or len(uv) != len(verts) else (np.asarray(uv, dtype=np.float32), None, "vertex")
    name = identifier(os.path.splitext(os.path.basename(path))[0])
    src = SourceMesh(
        name=name,
        file=path,
        path=None,
        point_count=len(verts),
        uv=uv,
        points=verts,
        face_counts=np.full(len(faces), 3, dtype=np.int64),
        face_indices=faces.ravel(),
    )
    return [src], verts, faces


def _read_usd(path: str, prim_path, pin_primvar: str | None, pin_subset: str | None):
    from ..io.usd_read import pinned_points, read_mesh_prims

    sources, points = read_mesh_prims(path, prim_path)
    tris, pins = [], []
    for src in sources:
        t = fan_triangulate(src.face_indices, src.face_counts) + src.offset
        tris.append(t[:, ::-1] if src.left_handed else t)
        if pin_primvar is not None or pin_subset is not None:
            pins.append(pinned_points(path, src, primvar=pin_primvar, subset=pin_subset) + src.offset)
    pins = np.concatenate(pins) if pins else None
    return sources, np.concatenate(points), np.ascontiguousarray(np.concatenate(tris)), pins


def from_triangles(verts: np.ndarray, tris: np.ndarray, weld: bool, label: str, reorder: bool) -> ClothNetwork:
    vertex_index = np.arange(len(verts), dtype=np.int64)  # source vertex -> node, composed through each renumbering
    if len(verts) and weld:
        scale = max(float(np.ptp(verts, axis=0).max()), 1e-300)
        first, inverse = _unique_rows(np.round(verts / (1e-9 * scale)))
        order = np.argsort(first)  # keep the vertices in the order of their first occurrence
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        vertex_index = rank[inverse.reshape(-1)]
        verts, tris = verts[first[order]], vertex_index[tris]
    tris = tris[(tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])]
    if len(tris) == 0:
        raise ValueError(f"{label}: the mesh has no (non-degenerate) triangle")
    used = np.zeros(len(verts), dtype=bool)
    used[tris.reshape(-1)] = True
    used = np.flatnonzero(used)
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
    area_t = triangle_areas(verts, tris)
    node_area = lumped_areas(verts, tris)
    flat = np.flatnonzero(node_area <= 0.0)
    if len(flat):
        src = int(np.flatnonzero(vertex_index == flat[0])[0])  # name the source's vertex, not the renumbered node
        raise ValueError(f"{label}: vertex {src} touches only zero-area triangles (a free node needs a mass)")
    p, q = tris.T.reshape(-1), np.roll(tris, -1, axis=1).T.reshape(-1)  # the sides (0, 1), (1, 2), (2, 0)
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    key, inv = np.unique(lo * len(verts) + hi, return_inverse=True)  # the edges sorted by (B, E)
    edges = np.column_stack([key // len(verts), key % len(verts)])
    a_e = np.bincount(inv, weights=np.tile(area_t, 3), minlength=len(edges))
    weight = a_e / edge_lengths(verts, edges) ** 2
    return ClothNetwork(
        positions=verts,
        edges=edges.astype(np.int64),
        faces=tris,
        node_area=node_area,
        edge_weight=weight,
        meta=dict(builder="mesh", source=label, reordered=bool(reorder), vertex_index=vertex_index),
    )


def _unique_rows(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the first row of each distinct row of ``key`` (n, k), the index of each row's group): one stable lexsort
    (``np.unique(axis=0)`` sorts the rows as opaque records, ~10x slower)."""
    order = np.lexsort(key.T[::-1])
    k = key[order]
    new = np.ones(len(k), dtype=bool)
    new[1:] = (k[1:] != k[:-1]).any(axis=1)
    inverse = np.empty(len(k), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return order[new], inverse


def written_sources(net: ClothNetwork) -> tuple[list[SourceMesh], np.ndarray | None]:
    """(sources, vertex_index) that a standalone output writes: the refined mesh of a refined network
    (``net.meta["refined"]``, one point per node; :func:`warpnet.cloth.refine.refine`), else :func:`sources_of` and
    ``net.meta["vertex_index"]``. An override layer writes :func:`sources_of` (the source's own points) either way."""
    refined = net.meta.get("refined")
    if refined is not None:
        return [refined], None
    return sources_of(net), net.meta.get("vertex_index")


def sources_of(net: ClothNetwork) -> list[SourceMesh]:
    """The source meshes of ``net`` (``net.meta["sources"]``); for a grid, one quad mesh named "Mesh" whose
    ``st`` runs from (0, 0) at node (0, 0) to (1, 1) at the far corner (vertex interpolation); for other
    networks their render faces."""
    if "sources" in net.meta:
        return net.meta["sources"]
    faces, uv = np.asarray(net.faces), None
    if net.grid_shape is not None:
        nx, ny = net.grid_shape
        j, i = np.divmod(np.arange(nx * ny), nx)
        uv = (np.column_stack([i / (nx - 1), j / (ny - 1)]).astype(np.float32), None, "vertex")
    return [
        SourceMesh(
            name="Mesh",
            file="",
            path=None,
            point_count=net.node_count,
            face_counts=np.full(len(faces), faces.shape[1], dtype=np.int64),
            face_indices=faces.ravel().astype(np.int64),
            uv=uv,
            points=net.positions,
        )
    ]

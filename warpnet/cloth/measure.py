"""Measurements of a draped sheet: its shadow (the area it covers seen from above) and the drape coefficient.

**Drape coefficient** (Cusick 1968, "The measurement of fabric drape", J. Text. Inst. 59, 253-260; BS 5058:1973,
"Method for the assessment of drape of fabrics"; ISO 9073-9:2008, "Textiles - Test methods for nonwovens - Part 9:
Determination of drapability including drape coefficient"): a circular specimen is held concentrically between two
smaller horizontal disks and its unsupported ring drapes into folds under its own weight; with A_shadow the area of
its vertical projection (the shadow a lamp above casts, the disk included), A_disk the supporting disk's area and
A_specimen the flat specimen's,

    DC = (A_shadow - A_disk) / (A_specimen - A_disk),

1 for a specimen that stays flat, 0 for one that hangs straight down from the disk's rim. The standard geometry
(:data:`CUSICK_SPECIMEN_DIAMETER`, :data:`CUSICK_DISK_DIAMETER`) is a 30 cm specimen on an 18 cm disk (BS 5058 also
allows 24 and 36 cm specimens for limp and stiff fabrics).

**Shadow.** :func:`projected_area` is the area of the union of the sheet's triangles projected on the horizontal
plane, rasterised (a pixel counts when its centre lies in a triangle): exact up to the pixel, whatever the mesh.
The convex hull of the nodes (:func:`hull_area`) bridges every valley between two folds and so overstates the
shadow of a folded drape; it is kept for the older drape benchmarks' coefficient over a sphere.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.checks import as_float_array, face_array, positive
from .mesh import triangles as split_triangles

CUSICK_SPECIMEN_DIAMETER = 0.30
"""Diameter [m] of the specimen of the standard Cusick test (BS 5058:1973, ISO 9073-9:2008)."""
CUSICK_DISK_DIAMETER = 0.18
"""Diameter [m] of the supporting (and clamping) disks of the standard Cusick test."""


def hull_area(xy) -> float:
    """Area [m^2] of the convex hull of 2-D points (n, 2) (``scipy.spatial.ConvexHull``); 0 for fewer than three
    points or points on one line."""
    from scipy.spatial import ConvexHull, QhullError

    pts = as_float_array("xy", xy, (-1, 2))
    if len(np.unique(pts, axis=0)) < 3:
        return 0.0
    try:
        return float(ConvexHull(pts).volume)  # in 2-D the "volume" is the area
    except QhullError:  # collinear
        return 0.0


def projected_area(positions, triangles, pixel: float = 1e-3) -> tuple[float, np.ndarray, np.ndarray]:
    """(area [m^2], boolean image, its lower-left corner [m] (2,)) of the union of ``triangles`` ((f, 3), or (f, 4)
    quads split in two) of ``positions`` (n, 3) [m] projected on the horizontal plane (z dropped), rasterised at
    ``pixel`` [m]: the pixels whose centre lies in a triangle (edges included), image axis 0 along x."""
    x = as_float_array("positions", positions, (-1, 3))
    tris = split_triangles(face_array("triangles", triangles, len(x)), len(x)).astype(np.int64)
    pixel = positive("pixel", pixel)
    p = x[:, :2]
    lo = p.min(axis=0) - pixel
    shape = np.ceil((p.max(axis=0) - lo) / pixel).astype(int) + 2
    img = np.zeros(shape, dtype=bool)
    a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
    bl = np.floor((np.minimum(np.minimum(a, b), c) - lo) / pixel).astype(int)
    size = np.ceil((np.maximum(np.maximum(a, b), c) - lo) / pixel).astype(int) - bl + 1
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    live = np.abs(det) > 1e-18
    side = size.max(axis=1)
    for s in np.unique(side[live]):  # triangles grouped by box size, each group's boxes one array of offsets
        ks = np.flatnonzero(live & (side == s))
        off = np.arange(s)
        for chunk in np.array_split(ks, max(1, len(ks) * s * s // 4_000_000 + 1)):
            gx = bl[chunk, 0, None, None] + off[None, :, None]
            gy = bl[chunk, 1, None, None] + off[None, None, :]
            qx = lo[0] + (gx + 0.5) * pixel - a[chunk, 0, None, None]
            qy = lo[1] + (gy + 0.5) * pixel - a[chunk, 1, None, None]
            d = det[chunk, None, None]
            u = (qx * (c[chunk, 1] - a[chunk, 1])[:, None, None] - qy * (c[chunk, 0] - a[chunk, 0])[:, None, None]) / d
            v = (qy * (b[chunk, 0] - a[chunk, 0])[:, None, None] - qx * (b[chunk, 1] - a[chunk, 1])[:, None, None]) / d
            inside = (u >= 0) & (v >= 0) & (u + v <= 1)
            img[gx.repeat(s, axis=2)[inside], np.broadcast_to(gy, inside.shape)[inside]] = True
    return float(img.sum()) * pixel * pixel, img, lo


def drape_coefficient(
    positions, specimen_area: float, support_area: float, triangles=None, pixel: float = 1e-3
) -> float:
    """DC = (A_shadow - A_disk) / (A_specimen - A_disk) (module docstring) of a sheet at ``positions`` (n, 3) [m]:
    ``specimen_area`` [m^2] the flat specimen's area, ``support_area`` [m^2] the supporting disk's (or the
    supporting body's cross-section). A_shadow is the projected area of ``triangles`` (:func:`projected_area` at
    ``pixel``) when they are given, else the convex hull of the nodes (:func:`hull_area`), which overstates the
    shadow of a folded sheet."""
    specimen_area = positive("specimen_area", specimen_area)
    support_area = positive("support_area", support_area, allow_zero=True)
    if not support_area < specimen_area:
        raise ValueError(f"support_area = {support_area!r}: must be < specimen_area = {specimen_area!r}")
    x = as_float_array("positions", positions, (-1, 3))
    shadow = hull_area(x[:, :2]) if triangles is None else projected_area(x, triangles, pixel)[0]
    return (shadow - support_area) / (specimen_area - support_area)


def cusick_areas(specimen_diameter: float = CUSICK_SPECIMEN_DIAMETER, disk_diameter: float = CUSICK_DISK_DIAMETER):
    """(A_specimen, A_disk) [m^2] of circles of the given diameters [m] (default: the standard test's)."""
    return math.pi * specimen_diameter**2 / 4.0, math.pi * disk_diameter**2 / 4.0


def fold_count(img: np.ndarray, lo, pixel: float = 1e-3, center=(0.0, 0.0), prominence: float = 0.01) -> int:
    """Lobes of a shadow image (:func:`projected_area`): peaks of at least ``prominence`` [m] of its outer radius
    about ``center`` [m] over 720 azimuths, smoothed over 5 degrees."""
    from scipy.signal import find_peaks

    ix, iy = np.nonzero(img)
    px = lo[0] + (ix + 0.5) * pixel - center[0]
    py = lo[1] + (iy + 0.5) * pixel - center[1]
    bins = 720
    k = ((np.arctan2(py, px) + math.pi) / (2 * math.pi) * bins).astype(int) % bins
    r = np.zeros(bins)
    np.maximum.at(r, k, np.hypot(px, py))
    w = 10  # 5 degrees
    rs = np.convolve(np.concatenate([r[-w:], r, r[:w]]), np.ones(w) / w, mode="same")[w:-w]
    peaks, _ = find_peaks(np.concatenate([rs, rs, rs]), prominence=prominence)
    return int(np.count_nonzero((peaks >= bins) & (peaks < 2 * bins)))

"""The Cusick drape scene and the drape measurements: the disk mesh, the shadow of a sheet (the union of its
projected triangles, against exact areas of overlapping and folded shapes), the drape coefficient at its two
limits, and the scene's checks."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from warpnet.cloth.measure import (
    CUSICK_DISK_DIAMETER,
    CUSICK_SPECIMEN_DIAMETER,
    cusick_areas,
    drape_coefficient,
    fold_count,
    hull_area,
    projected_area,
)
from warpnet.cloth.mesh import disk_mesh, triangle_areas
from warpnet.scenes import SceneError, load_scene


def _polygon_area(m: int, r: float) -> float:
    """Area of a regular m-gon inscribed in a circle of radius r."""
    return 0.5 * m * r * r * math.sin(2.0 * math.pi / m)


@pytest.mark.parametrize("spacing", [0.02, 0.007])
def test_disk_mesh_rings_and_area(spacing):
    x, tri = disk_mesh(0.15, spacing, 0.09, center=(0.1, -0.2, 0.3))
    p = x - [0.1, -0.2, 0.3]
    assert np.all(p[:, 2] == 0.0)
    r = np.hypot(p[:, 0], p[:, 1])
    rim = np.isclose(r, 0.15, rtol=1e-12)
    assert np.isclose(r, 0.09, rtol=1e-12).sum() >= 6  # a ring on the held circle
    # Delaunay of a convex point set covers its hull: the rim polygon, exactly
    assert triangle_areas(x, tri).sum() == pytest.approx(_polygon_area(int(rim.sum()), 0.15), rel=1e-12)
    d1, d2 = p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]]
    assert np.all(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > 0)  # counter-clockwise seen from +z
    ell = np.linalg.norm(np.diff(x[np.concatenate([tri[:, :2], tri[:, 1:]])], axis=1)[:, 0], axis=1)
    assert 0.5 * spacing < ell.min() and ell.max() < 1.6 * spacing
    with pytest.raises(ValueError, match="held_radius = 0.2: must be < radius"):
        disk_mesh(0.15, spacing, 0.2)


def test_projected_area_counts_overlaps_once():
    """A unit square (two triangles) and a copy of one of them shifted by 0.5 along x: the union is 1.125 m^2,
    the convex hull 1.25 m^2."""
    x = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0, 0.1], [1.5, 0, 0.2], [0.5, 1, 0.3]], float)
    tri = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    area, img, lo = projected_area(x, tri, pixel=1e-3)
    assert area == pytest.approx(1.125, abs=3e-3)  # a perimeter of 5 m at 1 mm pixels
    assert hull_area(x[:, :2]) == pytest.approx(1.25, rel=1e-12)
    assert projected_area(x, np.array([[0, 1, 2, 3]]), pixel=1e-3)[0] == pytest.approx(1.0, abs=3e-3)  # a quad
    with pytest.raises(ValueError, match="triangles"):
        projected_area(x, np.array([[0, 1, 9]]))


def test_projected_area_of_a_folded_star_is_below_its_hull():
    """A disk's outer ring pushed in and out (8 lobes, 5 cm deep): the shadow is the lobed outline's area (the
    polar integral of r(phi)^2 / 2), well below the hull, which bridges the valleys; 8 folds counted."""
    x, tri = disk_mesh(0.15, 0.004)
    r = np.hypot(x[:, 0], x[:, 1])
    phi = np.arctan2(x[:, 1], x[:, 0])
    outer = 0.12 + 0.025 * np.cos(8 * phi)  # [m], the folded ring's outline
    s = np.where(r > 0.09, 0.09 + (r - 0.09) / 0.06 * (outer - 0.09), r)
    y = np.column_stack([s * np.cos(phi), s * np.sin(phi), -(r - s)])
    t = np.linspace(0, 2 * np.pi, 100001)[:-1]
    exact = 0.5 * np.mean((0.12 + 0.025 * np.cos(8 * t)) ** 2) * 2 * np.pi
    area, img, lo = projected_area(y, tri, pixel=5e-4)
    assert area == pytest.approx(exact, rel=2e-3)  # the polygon of 4 mm chords
    assert hull_area(y[:, :2]) > 1.25 * exact
    assert fold_count(img, lo, pixel=5e-4) == 8


def test_drape_coefficient_limits():
    """1 for the flat specimen, 0 for one that hangs straight down from the disk's rim; the standard areas."""
    a_spec, a_disk = cusick_areas()
    assert a_spec == pytest.approx(math.pi * 0.15**2) and a_disk == pytest.approx(math.pi * 0.09**2)
    assert (CUSICK_SPECIMEN_DIAMETER, CUSICK_DISK_DIAMETER) == (0.30, 0.18)
    x, tri = disk_mesh(0.15, 0.005, 0.09)
    r = np.hypot(x[:, 0], x[:, 1])
    m_rim, m_held = (int(np.isclose(r, c, rtol=1e-12).sum()) for c in (0.15, 0.09))
    flat, held = _polygon_area(m_rim, 0.15), _polygon_area(m_held, 0.09)
    assert drape_coefficient(x, flat, held, tri, pixel=2e-4) == pytest.approx(1.0, abs=2e-3)
    hang = x.copy()  # the ring outside the disk turned down onto the cylinder r = 0.09 m
    out = r > 0.09 + 1e-9
    hang[out, :2] *= (0.09 / r[out])[:, None]
    hang[out, 2] = -(r[out] - 0.09)
    assert drape_coefficient(hang, flat, held, tri, pixel=2e-4) == pytest.approx(0.0, abs=5e-3)
    with pytest.raises(ValueError, match="support_area"):
        drape_coefficient(x, 0.01, 0.02)


def test_cusick_scene_holds_the_disk():
    sc = load_scene("cusick")
    assert (sc.network["radius"], sc.network["held_radius"]) == (0.15, 0.09)
    coarse = sc.with_overrides({"network.spacing": 0.02})
    cloth = coarse.cloth()
    held = coarse.pinned_nodes(cloth)
    r = np.linalg.norm((cloth.positions - coarse.network["origin"])[:, :2], axis=1)
    np.testing.assert_array_equal(held, np.flatnonzero(r < 0.09 + 1e-9))
    assert cloth.total_area == pytest.approx(math.pi * 0.15**2, rel=0.01)
    model, solver, sim = coarse.build("cpu")
    assert type(solver).__name__ == "ImplicitSolver" and sim.substeps == 5
    assert int(model.fixed.sum()) == len(held)


@pytest.mark.parametrize(
    "override, message",
    [
        ({"network.nx": 8}, r"\[network\]\.nx = 8: does not apply to builder = 'disk'"),
        ({"network.held_radius": 0.2}, r"\[network\]\.held_radius = 0\.2: must be < radius = 0\.15"),
        ({"network.spacing": -0.01}, r"\[network\]\.spacing = -0\.01"),
        ({"network.rotate": [0, 0, 30]}, r"\[network\]\.rotate = .*does not apply to builder = 'disk'"),
    ],
)
def test_cusick_scene_bad_network(override, message):
    with pytest.raises(SceneError, match=message):
        load_scene("cusick", override)


@pytest.mark.parametrize("spacing, warns", [(0.005, True), (0.0035, False)])
def test_cusick_scene_warns_when_coarser_than_its_fabric_needs(spacing, warns):
    """The drape coefficient is within 0.4 % of the finest mesh's at 3.5 mm, not at 5 mm (docs/cloth_validation.md,
    section 5): c / 4 of the bending length (5.4 mm for this fabric) on the longest edge tells them apart."""
    sc = load_scene("cusick", {"network.spacing": spacing})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc.cloth()
    said = [str(w.message) for w in caught if "coarser than the fabric needs" in str(w.message)]
    assert bool(said) == warns, said
    assert not said or said[0].startswith("cusick.toml: ") and said[0].endswith("lower [network].spacing")


def test_grid_scene_warns_with_its_own_fix():
    with pytest.warns(UserWarning, match=r"drape.toml: the mesh is coarser .* raise \[network\]\.nx and ny$"):
        load_scene("drape", {"network.nx": 16, "network.ny": 16}).cloth()

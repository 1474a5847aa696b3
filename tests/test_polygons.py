"""Polygons the fan triangulation cannot represent are refused by ``from_mesh`` with the face and its vertices, before
any numerical work; every polygon it accepts is covered by its fan exactly once (the triangles' areas add up to the
polygon's shoelace area, none folded)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from warpnet.cloth.mesh import check_polygons, triangle_areas
from warpnet.cloth.mesh_io import from_mesh

SQUARE = [[2.0, 0, 0], [3, 0, 0], [3, 1, 0], [2, 1, 0]]  # a good face 0 beside the bad one


def _mesh(points, face):
    """A square (face 0) and the polygon ``face`` over ``points`` (face 1), as (vertices, counts, indices)."""
    pts = np.array(SQUARE + list(points), dtype=np.float64)
    return pts, [4, len(face)], [0, 1, 2, 3, *(4 + np.asarray(face))]


BAD = {
    "bowtie": ([[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0]], r"zero net area \(a self-intersecting polygon\)"),
    "pentagram": (
        [[np.cos(a), np.sin(a), 0.0] for a in np.arange(5) * 4 * np.pi / 5],
        r"folds over: the triangle \[4, 6, 7\] has negative area \(-0.657 m\^2",
    ),
    "dart, first vertex outside its kernel": (
        [[0, 0, 0], [0.4, 0.4, 0], [1, 0, 0], [0.4, 1, 0]],
        r"folds over: the triangle \[4, 5, 6\] has negative area \(-0.2 m\^2",
    ),
    "three vertices in a line": (
        [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
        r"a triangle \[4, 5, 6\] of zero area \(its vertices in a line\)",
    ),
}


@pytest.mark.parametrize("name", list(BAD))
def test_a_polygon_its_fan_cannot_represent_is_refused_naming_the_face(name):
    points, pattern = BAD[name]
    pts, counts, idx = _mesh(points, np.arange(len(points)))
    face = r"face 1 = \[" + ", ".join(str(4 + k) for k in range(len(points))) + r"\]: "
    with pytest.raises(ValueError, match=r"^arrays: " + face + ".*" + pattern):
        from_mesh((pts, _square_padded(counts, idx)))
    with pytest.raises(ValueError, match=r"^m.usda: " + face + ".*" + pattern):
        check_polygons("m.usda", pts, idx, counts)


def _square_padded(counts, idx):
    """The faces as an (f, k) array (from_mesh's array form needs faces of one size: the square repeats a vertex)."""
    k = max(counts)
    rows, start = [], 0
    for c in counts:
        f = idx[start : start + c]
        rows.append([*f, *[f[-1]] * (k - c)])
        start += c
    return np.array(rows)


def test_usd_file_names_the_prim_and_the_face(tmp_path):
    pts = SQUARE + [[0, 0, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0]]
    text = (
        '#usda 1.0\n\ndef Mesh "Cloth"\n{\n    point3f[] points = ['
        + ", ".join(f"({x}, {y}, {z})" for x, y, z in pts)
        + "]\n    int[] faceVertexCounts = [4, 4]\n    int[] faceVertexIndices = [0, 1, 2, 3, 4, 5, 6, 7]\n}\n"
    )
    path = tmp_path / "bow.usda"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"bow.usda: mesh /Cloth: face 1 = \[4, 5, 6, 7\]: zero net area"):
        from_mesh(str(path))


def test_non_finite_vertex_of_a_polygon_is_named():
    pts, counts, idx = _mesh([[0, 0, 0], [1, 0, 0], [1, 1, np.nan], [0, 1, 0]], [0, 1, 2, 3])
    with pytest.raises(ValueError, match=r"face 1 = \[4, 5, 6, 7\]: vertex 6 is not finite"):
        check_polygons("m", pts, idx, counts)


DART = [[0.4, 0.4, 0], [1, 0, 0], [0.4, 1, 0], [0, 0, 0]]  # seen from its reflex corner: its fan is good
SQUARE_0 = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]


@pytest.mark.parametrize("points, face, area", [(DART, [0, 1, 2, 3], 0.3), (SQUARE_0, [0, 1, 1, 2], 0.5)])
def test_valid_polygons_are_kept_with_their_area(points, face, area):
    net = from_mesh((np.array(points, dtype=float), np.array([face])))
    assert triangle_areas(net.positions, net.faces).sum() == pytest.approx(area, rel=1e-12)


def test_a_warped_quad_is_kept():
    net = from_mesh((np.array([[0, 0, 0], [1, 0, 0.2], [1, 1, 0], [0, 1, 0.2]]), np.array([[0, 1, 2, 3]])))
    assert len(net.faces) == 2


def _shoelace(p):
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(-4, 4), st.integers(-4, 4)), min_size=4, max_size=8, unique=True))
def test_accepted_exactly_when_the_fan_does_not_fold(corners):
    """Random polygons of distinct integer corners (most self-intersecting): refused exactly when a fan triangle
    (v0, v_k, v_k+1) has a signed area of the wrong sign or zero, or the polygon has none; else the cloth's area is
    the shoelace area."""
    p = np.array(corners, dtype=np.float64)
    s = _shoelace(p)
    d = p[1:] - p[0]
    fan = 0.5 * (d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0])
    folds = s == 0.0 or bool((fan * np.sign(s) <= 0.0).any())
    pts = np.column_stack([p, np.zeros(len(p))])
    try:
        net = from_mesh((pts, np.arange(len(p))[None, :]))
    except ValueError as exc:
        assert folds, str(exc)
        assert str(exc).startswith(f"arrays: face 0 = {list(range(len(p)))}: ")
        return
    assert not folds
    assert triangle_areas(net.positions, net.faces).sum() == pytest.approx(abs(s), rel=1e-12)

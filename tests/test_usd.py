"""Tests for warpnet.usd: every written stage is reopened with usd-core and checked."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Gf, Usd, UsdGeom, UsdValidation  # noqa: E402

from warpnet.io.usd import UsdExporter, diverging_colors, read_points  # noqa: E402

NX, NY, FPS = 5, 4, 24.0
WHITE, RED, BLUE = (1.0, 1.0, 1.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)


def grid(nx: int = NX, ny: int = NY, quads: bool = False):
    xs, ys = np.meshgrid(np.arange(nx, dtype=np.float64), np.arange(ny, dtype=np.float64))
    p0 = 0.1 * np.stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny)], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    # Counter-clockwise seen from +z, so normals must point to +z.
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    faces = np.stack([a, b, c, d], 1) if quads else tris
    horizontal = np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1)
    edges = np.concatenate([horizontal, np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], 1)])
    return p0, faces, edges


def frames(p0: np.ndarray, count: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [p0 + [0.0, 0.0, 0.01 * k * k] + 1e-3 * rng.standard_normal(p0.shape) for k in range(count)]


def attr(stage: Usd.Stage, prim: str, name: str) -> Usd.Attribute:
    a = stage.GetPrimAtPath(f"/World/{prim}").GetAttribute(name)
    assert a, f"{prim}.{name} missing"
    return a


def values(a: Usd.Attribute) -> list[np.ndarray]:
    return [np.asarray(a.Get(t)) for t in a.GetTimeSamples()]


def no_temporaries(directory) -> None:
    leftovers = [n for n in os.listdir(directory) if n.startswith(".")]
    assert not leftovers, leftovers


@pytest.fixture
def cloth(tmp_path):
    """10 frames in chunks of 3 (four clip files) with tensions, moments, mesh, curves and points."""
    p0, faces, edges = grid()
    pos = frames(p0, 10)
    tens = [np.linspace(-1.0, 1.0, len(edges)) * k for k in range(10)]
    mom = [np.arange(len(p0), dtype=np.float64) * 0.1 * (k + 1) for k in range(10)]
    path = tmp_path / "cloth.usda"
    with UsdExporter(
        path, topology_points=p0, faces=faces, edges=edges, write_points=True, fps=FPS, chunk_frames=3
    ) as ex:
        for k in range(10):
            ex.write_frame(pos[k], tensions=tens[k], node_moments=mom[k])
    assert ex.close() == path  # close() is idempotent and returns the final path
    return path, p0, faces, edges, pos, tens, mom


def test_layout_and_streaming_chunks(cloth):
    path = cloth[0]
    assert sorted(os.listdir(path.parent)) == ["cloth.usda", "cloth.usda.clips"]
    (gen,) = os.listdir(path.parent / "cloth.usda.clips")  # the run's clip generation: <pid>-<8 hex digits>
    assert gen.split("-")[0] == str(os.getpid()) and len(gen.split("-")[1]) == 8
    chunks = sorted(os.listdir(path.parent / "cloth.usda.clips" / gen))
    assert chunks == [f"chunk_{i:04d}.usdc" for i in range(4)] + ["manifest.usda"]
    stage = Usd.Stage.Open(str(path))
    for prim in ("Mesh", "Edges", "Nodes"):
        for name in ("points", "velocities", "extent", "primvars:displayColor", "primvars:moment"):
            assert attr(stage, prim, name).GetTimeSamples() == [float(k) for k in range(10)], (prim, name)
    assert read_points(path).shape == (10, NX * NY, 3)


def test_positions_extents_velocities(cloth):
    path, p0, faces, edges, pos, _, _ = cloth
    stage = Usd.Stage.Open(str(path))
    expect = np.asarray(pos, dtype=np.float32)
    np.testing.assert_array_equal(np.asarray(values(attr(stage, "Mesh", "points"))), expect)
    np.testing.assert_array_equal(np.asarray(values(attr(stage, "Nodes", "points"))), expect)
    curve_pts = np.asarray(values(attr(stage, "Edges", "points")))
    np.testing.assert_array_equal(curve_pts, expect[:, edges.ravel()])
    np.testing.assert_array_equal(read_points(path), expect)

    for prim, pts, pad in (("Mesh", expect, 0.0), ("Edges", curve_pts, 0.005), ("Nodes", expect, 0.01)):
        for k, ext in enumerate(values(attr(stage, prim, "extent"))):
            assert ext.shape == (2, 3)
            assert np.all(ext[0] <= pts[k].min(0)) and np.all(ext[1] >= pts[k].max(0))
            np.testing.assert_allclose(ext[0], pts[k].min(0) - pad, atol=1e-6)
            np.testing.assert_allclose(ext[1], pts[k].max(0) + pad, atol=1e-6)

    # Not given: central differences in units per second, one-sided at both ends.
    x, dt = np.asarray(pos), 1.0 / FPS
    fd = np.concatenate([[x[1] - x[0]], (x[2:] - x[:-2]) / 2.0, [x[-1] - x[-2]]]) / dt
    vel = np.asarray(values(attr(stage, "Mesh", "velocities")))
    np.testing.assert_allclose(vel, fd, rtol=1e-5, atol=1e-5)
    curve_vel = np.asarray(values(attr(stage, "Edges", "velocities")))
    np.testing.assert_allclose(curve_vel, fd[:, edges.ravel()], rtol=1e-5, atol=1e-5)


def test_metadata_and_schema(cloth):
    path, p0, faces, edges, _, _, _ = cloth
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == FPS and stage.GetFramesPerSecond() == FPS
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 9.0)
    assert stage.GetDefaultPrim().GetPath() == "/World" and stage.GetDefaultPrim().IsA(UsdGeom.Xform)

    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Mesh"))
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    assert mesh.GetDoubleSidedAttr().Get() is True
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [3] * len(faces)
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == faces.ravel().tolist()
    assert not mesh.GetFaceVertexIndicesAttr().GetTimeSamples()  # topology is static
    assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
    normals = values(mesh.GetNormalsAttr())
    assert len(normals) == 10
    np.testing.assert_allclose(np.linalg.norm(normals[0], axis=1), 1.0, rtol=1e-5)
    assert np.all(normals[0][:, 2] > 0.99)  # nearly flat, counter-clockwise grid faces +z

    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/Edges"))
    assert curves.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    assert curves.GetWrapAttr().Get() == UsdGeom.Tokens.nonperiodic
    assert list(curves.GetCurveVertexCountsAttr().Get()) == [2] * len(edges)
    assert list(curves.GetWidthsAttr().Get()) == pytest.approx([0.01])
    assert curves.GetWidthsInterpolation() == UsdGeom.Tokens.constant
    points = UsdGeom.Points(stage.GetPrimAtPath("/World/Nodes"))
    assert list(points.GetWidthsAttr().Get()) == pytest.approx([0.02])


def test_primvars_tension_moment_color(cloth):
    path, p0, faces, edges, _, tens, mom = cloth
    stage = Usd.Stage.Open(str(path))
    api = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Edges"))
    tension = api.GetPrimvar("tension")
    assert tension.GetInterpolation() == UsdGeom.Tokens.uniform
    np.testing.assert_array_equal(np.asarray(values(tension.GetAttr())), np.asarray(tens, np.float32))
    moment = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Mesh")).GetPrimvar("moment")
    assert moment.GetInterpolation() == UsdGeom.Tokens.vertex
    np.testing.assert_array_equal(np.asarray(values(moment.GetAttr())), np.asarray(mom, np.float32))

    color = api.GetPrimvar("displayColor")
    assert color.GetInterpolation() == UsdGeom.Tokens.uniform
    rgb = values(color.GetAttr())
    # The range is the 99th percentile of |tension| over the whole run (not the first nonzero frame, which
    # would saturate every later frame): here a = 8.64, between the last two frames' maxima 8 and 9.
    a = float(np.percentile(np.abs(np.concatenate(tens)), 99.0))
    assert 8.0 < a < 9.0
    np.testing.assert_array_equal(rgb[0], np.ones((len(edges), 3), np.float32))  # all zero: white
    for k in range(10):
        np.testing.assert_allclose(rgb[k], diverging_colors(tens[k], -a, a), atol=1e-6)
    np.testing.assert_allclose(rgb[9][0], BLUE)  # only the last frame reaches beyond the range
    assert rgb[8][0][0] > 0.0  # frame 8 (max 8 < a) is not saturated
    np.testing.assert_allclose(
        stage.GetPrimAtPath("/World").GetAttribute("warpnet:colorRange").Get(), (-a, a), rtol=1e-6
    )


def test_display_color_scale(tmp_path):
    rgb = diverging_colors([0.0, 2.0, -2.0, 4.0, -4.0], -2.0, 2.0)
    np.testing.assert_array_equal(rgb, [WHITE, RED, BLUE, RED, BLUE])  # saturates beyond the range
    np.testing.assert_allclose(diverging_colors([1.0, -1.0], -2.0, 2.0), [(1, 0.5, 0.5), (0.5, 0.5, 1)])
    # Two nodes, one edge per tension value: 0 -> white, +max -> red, -max -> blue, fixed color_range.
    p0 = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    edges = np.array([[0, 1], [1, 2], [2, 3]])
    path = tmp_path / "c.usdc"
    with UsdExporter(path, topology_points=p0, edges=edges, color_range=(-3.0, 3.0)) as ex:
        ex.write_frame(p0, tensions=[0.0, 3.0, -3.0])
        ex.write_frame(p0, tensions=[0.0, 9.0, -1.5])
    stage = Usd.Stage.Open(str(path))
    rgb = values(attr(stage, "Edges", "primvars:displayColor"))
    np.testing.assert_array_equal(rgb[0], [WHITE, RED, BLUE])
    np.testing.assert_allclose(rgb[1], [WHITE, RED, (0.5, 0.5, 1.0)])


def test_speed_color_and_given_velocities_and_times(tmp_path):
    p0, faces, _ = grid(quads=True)
    rng = np.random.default_rng(1)
    vel = [rng.standard_normal(p0.shape) for _ in range(4)]
    times = [0.5, 0.75, 1.0, 2.0]
    path = tmp_path / "q.usd"
    kw = dict(color_by="speed", fps=FPS, up_axis="Y", velocities="state")  # the given velocities, as they are
    with UsdExporter(path, topology_points=p0, faces=faces, **kw) as ex:
        for k in range(4):
            ex.write_frame(p0, velocities=vel[k], time=times[k])
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    codes = [t * FPS for t in times]
    assert attr(stage, "Mesh", "points").GetTimeSamples() == codes
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (codes[0], codes[-1])
    np.testing.assert_array_equal(np.asarray(values(attr(stage, "Mesh", "velocities"))), np.float32(vel))
    assert list(UsdGeom.Mesh(stage.GetPrimAtPath("/World/Mesh")).GetFaceVertexCountsAttr().Get()) == [4] * 12
    speed = np.linalg.norm(vel, axis=2)
    a = float(np.percentile(speed, 99.0))  # symmetric range (-a, a) from the whole run
    rgb = values(attr(stage, "Mesh", "primvars:displayColor"))
    for k in range(4):
        np.testing.assert_allclose(rgb[k], diverging_colors(speed[k], -a, a), atol=1e-6)


def test_validation_reports_no_errors(cloth):
    stage = Usd.Stage.Open(str(cloth[0]))
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) > 10
    found = UsdValidation.ValidationContext(validators).Validate(stage)
    errors = [e.GetErrorAsString() for e in found if e.GetType() == UsdValidation.ValidationErrorType.Error]
    assert not errors, errors
    # Control: the same validators do flag a stage without defaultPrim / upAxis / metersPerUnit.
    bare = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.CreateInMemory())
    assert {"MissingDefaultPrim", "MissingUpAxisMetadata"} <= {e.GetName() for e in bare}


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_exception_leaves_no_files(tmp_path, exc):
    p0, faces, edges = grid()
    with pytest.raises(exc), UsdExporter(tmp_path / "x.usdc", topology_points=p0, faces=faces) as ex:
        for k in range(7):
            ex.write_frame(p0 + k)
        raise exc("boom")
    assert os.listdir(tmp_path) == []


def test_existing_target(tmp_path):
    p0, faces, _ = grid()
    path = tmp_path / "x.usda"
    path.write_text("precious")
    with pytest.raises(FileExistsError, match="overwrite"):
        UsdExporter(path, topology_points=p0, faces=faces)
    # A failing run with overwrite=True leaves the existing file alone.
    with pytest.raises(ValueError), UsdExporter(path, topology_points=p0, faces=faces, overwrite=True) as ex:
        ex.write_frame(p0)
        ex.write_frame(p0[:3])
    assert path.read_text() == "precious"
    no_temporaries(tmp_path)
    # The target appearing while frames are written is caught again at close().
    other = tmp_path / "y.usdc"
    ex = UsdExporter(other, topology_points=p0, faces=faces)
    ex.write_frame(p0)
    other.write_text("late")
    with pytest.raises(FileExistsError):
        ex.close()
    assert other.read_text() == "late"
    other.unlink()
    no_temporaries(tmp_path)
    for z in (1.0, 2.0):  # twice, so an existing clip folder is replaced too
        with UsdExporter(path, topology_points=p0, faces=faces, overwrite=True, chunk_frames=1) as ex:
            ex.write_frame(p0 + z)
    np.testing.assert_array_equal(read_points(path), np.float32([p0 + 2.0]))
    assert sorted(os.listdir(tmp_path)) == ["x.usda", "x.usda.clips"]


@pytest.mark.parametrize(
    ("name", "binary", "magic"),
    [
        ("a.usda", None, b"#usda"),
        ("a.usdc", None, b"PXR-USDC"),
        ("a.usd", None, b"PXR-USDC"),
        ("a.usd", False, b"#usda"),
    ],
)
def test_extensions(tmp_path, name, binary, magic):
    p0, faces, _ = grid()
    with UsdExporter(tmp_path / name, topology_points=p0, faces=faces, binary=binary) as ex:
        ex.write_frame(p0)
        ex.write_frame(p0 + 1.0)
    assert (tmp_path / name).read_bytes().startswith(magic)
    assert read_points(tmp_path / name).shape == (2, NX * NY, 3)


def test_no_frames_gives_topology_frame(tmp_path):
    p0, faces, _ = grid()
    ex = UsdExporter(tmp_path / "e.usdc", topology_points=p0, faces=faces)
    path = ex.close()  # default color_by="tension" on a mesh without edges: silently no colour
    np.testing.assert_array_equal(read_points(path), np.float32([p0]))
    with pytest.raises(RuntimeError, match="after close"):
        ex.write_frame(p0)


def test_missing_color_quantity_warns(tmp_path):
    p0, faces, edges = grid()
    with UsdExporter(tmp_path / "w.usda", topology_points=p0, faces=faces, edges=edges) as ex:
        with pytest.warns(UserWarning, match="no tension in the first frame"):
            ex.write_frame(p0)
    stage = Usd.Stage.Open(str(tmp_path / "w.usda"))
    assert not stage.GetPrimAtPath("/World/Mesh").GetAttribute("primvars:displayColor").IsAuthored()
    assert not stage.GetPrimAtPath("/World/Edges").GetAttribute("primvars:tension")


def test_bad_input(tmp_path):
    p0, faces, edges = grid()
    n = len(p0)

    def make(name="b.usda", **kw):
        return UsdExporter(tmp_path / name, **{"topology_points": p0, "faces": faces, "edges": edges, **kw})

    bad_pos = p0.copy()
    bad_pos[7, 1] = np.nan
    bad_faces = faces.copy()
    bad_faces[3, 2] = n
    cases = [
        (dict(name="b.obj"), r"extension '\.obj'"),
        (dict(fps=0.0), "fps"),
        (dict(fps=-1.0), "fps"),
        (dict(topology_points=p0[:, :2]), r"topology_points must have shape \(\*, 3\), got \(20, 2\)"),
        (dict(topology_points=bad_pos), r"topology_points\[7, 1\] = nan is not finite"),
        (dict(faces=bad_faces), rf"faces\[3, 2\] = {n} is out of range for {n} points"),
        (dict(faces=faces[:, :2]), r"faces must have shape"),
        (dict(edges=-edges), r"edges\[0, 1\] = -1 is out of range"),
        (dict(edge_width=np.ones(3)), r"edge_width must have shape \(31,\)"),
        (dict(color_by="strain"), "color_by"),
        (dict(velocities="forward"), "velocities must be one of"),
        (dict(start_time_code=float("nan")), "start_time_code must be finite"),
        (dict(name="b.usda", binary=True), "binary"),
        (dict(faces=None, edges=None), "nothing to export"),
    ]
    for kw, msg in cases:
        with pytest.raises(ValueError, match=msg):
            make(**kw)
    no_temporaries(tmp_path)
    with make() as ex:
        with pytest.raises(ValueError, match=r"positions\[7, 1\] = nan"):
            ex.write_frame(bad_pos)
        with pytest.raises(ValueError, match=r"positions must have shape \(20, 3\), got \(19, 3\)"):
            ex.write_frame(p0[1:])
        with pytest.raises(ValueError, match=r"tensions must have shape \(31,\)"):
            ex.write_frame(p0, tensions=np.zeros(2))
        ex.write_frame(p0, tensions=np.zeros(len(edges)))  # rejected frames left the exporter usable
        with pytest.raises(ValueError, match="every frame"):
            ex.write_frame(p0)
        with pytest.raises(ValueError, match="increase"):
            ex.write_frame(p0, tensions=np.zeros(len(edges)), time=0.0)
    assert read_points(tmp_path / "b.usda").shape == (1, n, 3)


@pytest.mark.slow
def test_pxr_is_imported_lazily():
    code = "import sys, warpnet.io.usd; assert 'pxr' not in sys.modules, 'pxr imported eagerly'"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=os.path.dirname(os.path.dirname(__file__)))


def test_gf_types_in_extent(cloth):
    # Renderers read extent as a VtVec3fArray of two corners.
    stage = Usd.Stage.Open(str(cloth[0]))
    ext = attr(stage, "Mesh", "extent").Get(0)
    assert isinstance(ext[0], Gf.Vec3f) and len(ext) == 2

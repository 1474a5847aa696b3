"""USD in, USD out in the source's terms: topology, vertex order, UVs, transforms, pins, the override layer,
integer time codes and the built-in tablecloth scene (every file reopened with usd-core)."""

from __future__ import annotations

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Sdf, Usd, UsdGeom, UsdShade, Vt  # noqa: E402

from warpnet.cloth.mesh_io import from_mesh  # noqa: E402
from warpnet.io.usd import UsdExporter, read_points  # noqa: E402

FPS = 30.0


def _asset(path, *, animated_rod: bool = False):
    """A DCC-style asset in centimeters: a 4 x 3 vertex sheet of quads, one triangle and one pentagon, with a
    duplicated (UV-seam) vertex, face-varying indexed st, normals, a pin primvar and a GeomSubset, under a
    translated and rotated Xform; optionally an animated Rod."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    xf = UsdGeom.Xform.Define(stage, "/Asset")
    xf.AddTranslateOp().Set((10.0, 0.0, 50.0))
    xf.AddRotateZOp().Set(90.0)
    stage.SetDefaultPrim(xf.GetPrim())
    pts = [(x * 10.0, y * 10.0, 0.0) for y in range(3) for x in range(4)]  # 0..11
    pts.append((20.0, 10.0, 0.0))  # 12: a duplicate of vertex 6 (a UV seam), welded to it by position
    pts.append((35.0, 25.0, 0.0))  # 13: a point no face uses
    pts.append((25.0, 20.0, 0.0))  # 14: the midpoint of the top edge of the last cell, making it a pentagon
    faces = [[0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7], [2, 7, 6], [4, 5, 9, 8], [5, 12, 10, 9], [6, 7, 11, 14, 10]]
    mesh = UsdGeom.Mesh.Define(stage, "/Asset/Sheet")
    mesh.CreatePointsAttr(Vt.Vec3fArray(pts))
    mesh.CreateFaceVertexCountsAttr([len(f) for f in faces])
    mesh.CreateFaceVertexIndicesAttr([i for f in faces for i in f])
    mesh.CreateNormalsAttr(Vt.Vec3fArray([(0, 0, 1)] * len(pts)))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    corners = sum(len(f) for f in faces)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying)
    st.Set(Vt.Vec2fArray([(k / corners, 1 - k / corners) for k in range(corners)]))
    st.SetIndices(Vt.IntArray(list(range(corners))[::-1]))
    pin = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("pin", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
    pin.Set(Vt.FloatArray([1.0 if i in (0, 3) else 0.0 for i in range(len(pts))]))
    UsdGeom.Subset.CreateGeomSubset(mesh, "topRow", UsdGeom.Tokens.face, Vt.IntArray([len(faces) - 1]))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.catmullClark)
    if animated_rod:
        rod = UsdGeom.Xform.Define(stage, "/Rod")
        op = rod.AddTranslateOp()
        for tc, x in ((0.0, 0.0), (30.0, 30.0)):  # 30 cm in 1 s at 30 fps
            op.Set((x, 0.0, 0.0), tc)
    stage.SetStartTimeCode(0)
    stage.SetTimeCodesPerSecond(FPS)
    stage.Save()
    return np.array(pts), faces


def _world(pts_cm: np.ndarray) -> np.ndarray:
    """The asset's transform by hand: rotate 90 deg about z, translate (10, 0, 50) cm, then to meters."""
    x, y, z = pts_cm.T
    return 0.01 * np.column_stack([-y + 10.0, x, z + 50.0])


def test_reads_world_space_topology_uvs_and_pins(tmp_path):
    path = tmp_path / "asset.usda"
    pts, faces = _asset(path)
    net = from_mesh(path, prim_path="/Asset/Sheet", pin_primvar="pin")
    src = net.meta["sources"][0]
    vi = net.meta["vertex_index"]
    np.testing.assert_allclose(net.positions[vi[vi >= 0]], _world(pts[vi >= 0]), atol=1e-12)
    assert vi[13] == -1 and vi[12] == vi[6]  # unused point dropped, seam duplicate welded
    assert src.name == "Sheet" and src.face_counts.tolist() == [len(f) for f in faces]
    assert src.face_indices.tolist() == [i for f in faces for i in f]
    assert src.uv[2] == "faceVarying" and len(src.uv[1]) == src.face_counts.sum()
    assert src.normals_name == "normals"
    np.testing.assert_array_equal(np.sort(net.meta["pinned"]), np.sort(vi[[0, 3]]))
    pentagon = faces[-1]
    by_subset = from_mesh(path, pin_subset="topRow").meta["pinned"]
    np.testing.assert_array_equal(np.sort(by_subset), np.sort(np.unique(vi[pentagon])))
    with pytest.raises(ValueError, match=r"no primvar 'pinz' \(primvars: .*pin"):
        from_mesh(path, pin_primvar="pinz")
    with pytest.raises(ValueError, match=r"no UsdGeom.Mesh at '/Asset/Nope' \(meshes in the file: /Asset/Sheet"):
        from_mesh(path, prim_path="/Asset/Nope")


def _frames(net, count: int):
    rng = np.random.default_rng(3)
    return [
        net.positions + [0.0, 0.0, -0.01 * k] + 1e-3 * rng.standard_normal(net.positions.shape) for k in range(count)
    ]


def test_standalone_keeps_source_topology_order_and_st(tmp_path):
    path = tmp_path / "asset.usda"
    pts, faces = _asset(path)
    net = from_mesh(path)
    vi = net.meta["vertex_index"]
    out = tmp_path / "out.usd"
    xs = _frames(net, 4)
    with UsdExporter(
        out,
        topology_points=net.positions,
        faces=net.faces,
        edges=net.edges,
        write_curves=False,
        source=net.meta["sources"],
        vertex_index=vi,
        fps=FPS,
        material=True,
        color_by=None,
    ) as ex:
        for k, x in enumerate(xs):
            ex.write_frame(x, time=k / FPS)
    stage, asset_stage = Usd.Stage.Open(str(out)), Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Asset/Sheet"))
    asset = UsdGeom.Mesh(asset_stage.GetPrimAtPath("/Asset/Sheet"))
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == list(asset.GetFaceVertexCountsAttr().Get())
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == list(asset.GetFaceVertexIndicesAttr().Get())
    st, st0 = (UsdGeom.PrimvarsAPI(m).GetPrimvar("st") for m in (mesh, asset))
    assert st.GetInterpolation() == "faceVarying" and list(st.GetIndices()) == list(st0.GetIndices())
    np.testing.assert_array_equal(np.asarray(st.Get()), np.asarray(st0.Get()))
    assert mesh.GetSubdivisionSchemeAttr().Get() == "catmullClark"
    assert stage.GetPrimAtPath("/World/Asset/Sheet/topRow").IsA(UsdGeom.Subset)
    got = read_points(out, "/World/Asset/Sheet")
    assert got.shape == (4, len(pts), 3)
    for k, x in enumerate(xs):
        np.testing.assert_allclose(got[k][vi >= 0], x[vi[vi >= 0]], atol=1e-6)  # in the source's vertex order
        np.testing.assert_allclose(got[k][13], _world(pts[13:14])[0], atol=1e-6)  # the unused point stays
    np.testing.assert_array_equal(got[:, 12], got[:, 6])  # welded duplicates move together
    binding = UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()[0]
    shader = UsdShade.Shader(stage.GetPrimAtPath(binding.GetPath().AppendChild("DisplayColor")))
    assert shader.GetIdAttr().Get() == "UsdPrimvarReader_float3"
    assert shader.GetInput("varname").Get() == "displayColor"


def test_override_layer_composes_over_the_asset(tmp_path):
    path = tmp_path / "asset.usda"
    pts, faces = _asset(path)
    net = from_mesh(path)
    vi = net.meta["vertex_index"]
    over = tmp_path / "cloth.over.usda"
    xs = _frames(net, 5)
    with UsdExporter(
        over,
        topology_points=net.positions,
        source=net.meta["sources"],
        vertex_index=vi,
        mode="override",
        fps=FPS,
        chunk_frames=2,
    ) as ex:
        for k, x in enumerate(xs):
            ex.write_frame(x, time=k / FPS)
    layer = Sdf.Layer.FindOrOpen(str(over))
    specs = []
    layer.Traverse(Sdf.Path.absoluteRootPath, lambda p: specs.append(p) if p.IsPrimPath() else None)
    assert all(layer.GetPrimAtPath(p).specifier == Sdf.SpecifierOver for p in specs)  # only overs
    shot = Sdf.Layer.CreateNew(str(tmp_path / "shot.usda"))
    shot.timeCodesPerSecond = FPS  # else USD rescales the override's codes to the shot's rate (same seconds)
    shot.subLayerPaths.append(over.name)
    shot.subLayerPaths.append(path.name)
    shot.Save()
    stage, asset_stage = Usd.Stage.Open(shot.identifier), Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Asset/Sheet"))
    asset = UsdGeom.Mesh(asset_stage.GetPrimAtPath("/Asset/Sheet"))
    assert list(mesh.GetFaceVertexIndicesAttr().Get()) == list(asset.GetFaceVertexIndicesAttr().Get())
    st, st0 = (UsdGeom.PrimvarsAPI(m).GetPrimvar("st") for m in (mesh, asset))
    np.testing.assert_array_equal(np.asarray(st.ComputeFlattened()), np.asarray(st0.ComputeFlattened()))
    assert mesh.GetSubdivisionSchemeAttr().Get() == "catmullClark"
    attr = mesh.GetPointsAttr()
    assert attr.GetTimeSamples() == [0.0, 1.0, 2.0, 3.0, 4.0]
    world = UsdGeom.Xformable(mesh).ComputeLocalToWorldTransform(0)
    for k, x in enumerate(xs):
        local = np.asarray(attr.Get(float(k)), dtype=np.float64)
        w = 0.01 * (np.column_stack([local, np.ones(len(local))]) @ np.asarray(world))[:, :3]
        np.testing.assert_allclose(w[vi >= 0], x[vi[vi >= 0]], atol=2e-6)  # the simulation's points, in world meters
        n = np.asarray(mesh.GetNormalsAttr().Get(float(k)))
        assert n.shape == (len(pts), 3) and mesh.GetNormalsInterpolation() == "vertex"
    with pytest.raises(ValueError, match="needs source"):
        UsdExporter(tmp_path / "x.usda", topology_points=net.positions, faces=net.faces, mode="override")


def test_integer_frame_time_codes(tmp_path):
    """Times accumulated frame by frame (t += 1/fps) land a hair off k/fps; the codes must still be k."""
    p0 = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    out = tmp_path / "t.usda"
    t, frames = 0.0, 151
    with UsdExporter(out, topology_points=p0, faces=np.array([[0, 1, 2]]), fps=FPS, color_by="speed") as ex:
        for _ in range(frames):
            ex.write_frame(p0, time=t)
            t += 1.0 / FPS
    assert abs(t * FPS - round(t * FPS)) > 0  # the premise: float accumulation is inexact
    stage = Usd.Stage.Open(str(out))
    codes = stage.GetPrimAtPath("/World/Mesh").GetAttribute("points").GetTimeSamples()
    assert codes == [float(k) for k in range(frames)]
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, float(frames - 1))


def test_obj_uvs_carried_over(tmp_path):
    pytest.importorskip("trimesh")
    obj = tmp_path / "patch.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    net = from_mesh(obj)
    src = net.meta["sources"][0]
    assert src.uv is not None and src.uv[2] == "vertex"
    out = tmp_path / "patch.usda"
    with UsdExporter(
        out,
        topology_points=net.positions,
        faces=net.faces,
        source=[src],
        vertex_index=net.meta["vertex_index"],
        color_by=None,
    ) as ex:
        ex.write_frame(net.positions)
    stage = Usd.Stage.Open(str(out))
    st = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/patch")).GetPrimvar("st")
    np.testing.assert_allclose(np.asarray(st.Get()), src.uv[0])
    uv_of = {tuple(np.round(p, 6)): tuple(u) for p, u in zip(src.points, src.uv[0], strict=True)}
    assert uv_of[(1.0, 1.0, 0.0)] == (1.0, 1.0)


def test_pins_follow_an_animated_transform(tmp_path):
    """Pinned nodes ride on /Rod, keyed at 0 and 30 cm over 30 frames: x(t) = x0 + 0.3 t [m] exactly."""
    from warpnet.cloth import ClothMaterial
    from warpnet.cloth.keyframes import KeyframedMotion
    from warpnet.core.sim import Simulator
    from warpnet.core.stability import critical_time_step
    from warpnet.io.usd_read import read_xform_track

    path = tmp_path / "asset.usda"
    _asset(path, animated_rod=True)
    net = from_mesh(path, pin_primvar="pin")
    pins = net.meta["pinned"]
    times, mats = read_xform_track(path, "/Rod")
    np.testing.assert_allclose(times, [0.0, 1.0])
    drive = KeyframedMotion.following(pins, net.positions[pins], times, mats)
    model = net.model(ClothMaterial(0.2, 50.0, 0.0), "cpu", gravity=(0, 0, -9.81), drivers=[drive])
    substeps = int(np.ceil(1 / 30 / (0.5 * critical_time_step(model))))
    sim = Simulator(model, dt=1 / 30 / substeps, substeps=substeps)
    for frame in range(1, 16):
        sim.advance()
        x = sim.state.positions.numpy()[pins]
        np.testing.assert_allclose(x, net.positions[pins] + [0.3 * frame / 30, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(sim.state.velocities.numpy()[pins], [[0.3, 0.0, 0.0]] * len(pins), atol=1e-6)


def test_tablecloth_scene_writes_source_terms_override_and_colliders(tmp_path):
    from warpnet.scenes import load_scene, run_scene
    from warpnet.scenes.make_assets import ASSETS, write_assets

    for fresh, shipped in zip(write_assets(tmp_path / "assets"), sorted(ASSETS.glob("*.usda")), strict=True):
        assert fresh.read_text() == shipped.read_text(), f"{shipped.name} is not what make_assets.py writes"
    sc = load_scene("tablecloth", {"run.fps": 30.0})
    summary = run_scene(sc, tmp_path / "out", frames=2, progress=False)
    stage = Usd.Stage.Open(summary["usd"])
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, 2.0)
    cloth = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Tablecloth/Cloth"))
    asset_stage = Usd.Stage.Open(str(ASSETS / "tablecloth.usda"))
    asset = UsdGeom.Mesh(asset_stage.GetPrimAtPath("/Tablecloth/Cloth"))
    assert list(cloth.GetFaceVertexCountsAttr().Get()) == list(asset.GetFaceVertexCountsAttr().Get())
    st, st0 = (UsdGeom.PrimvarsAPI(m).GetPrimvar("st") for m in (cloth, asset))
    np.testing.assert_array_equal(np.asarray(st.ComputeFlattened()), np.asarray(st0.ComputeFlattened()))
    assert UsdShade.MaterialBindingAPI(cloth.GetPrim()).ComputeBoundMaterial()[0]
    table = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Colliders/Geom_0"))
    assert len(table.GetPointsAttr().Get()) == 40  # five boxes
    assert stage.GetPrimAtPath("/World/Colliders/Plane_1")
    # the override, sublayered over the asset, reproduces the standalone's world points
    shot = Sdf.Layer.CreateNew(str(tmp_path / "shot.usda"))
    shot.timeCodesPerSecond = 30.0
    shot.subLayerPaths.append(summary["override"])
    shot.subLayerPaths.append(str(ASSETS / "tablecloth.usda"))
    shot.Save()
    composed = Usd.Stage.Open(shot.identifier)
    mesh = UsdGeom.Mesh(composed.GetPrimAtPath("/Tablecloth/Cloth"))
    m = np.asarray(UsdGeom.Xformable(mesh).ComputeLocalToWorldTransform(2.0))
    local = np.asarray(mesh.GetPointsAttr().Get(2.0), dtype=np.float64)
    world = 0.01 * (np.column_stack([local, np.ones(len(local))]) @ m)[:, :3]
    np.testing.assert_allclose(world, read_points(summary["usd"], "/World/Tablecloth/Cloth")[-1], atol=2e-6)
    assert UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()[0].GetPath() == "/Tablecloth/Looks/Linen"


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"output.override": "x.over.usda"}, r"drape\.toml: \[output\]\.override = 'x\.over\.usda': needs a USD mesh"),
        ({"pins.primvar": "pin"}, r"drape\.toml: \[pins\]\.primvar = 'pin': needs a USD mesh network"),
        ({"output.color_range": [1, 2]}, r"\[output\]\.color_range = \[1, 2\]: expected \[lo, hi\] with lo <= 0"),
        ({"colliders.0": {"type": "mesh"}}, r"\[\[colliders\]\]\[0\]\.file: required key is missing"),
    ],
)
def test_scene_schema_errors(overrides, message):
    from warpnet.scenes import SceneError, load_scene

    with pytest.raises(SceneError, match=message):
        load_scene("drape", overrides)


def test_scene_mesh_collider_file_errors(tmp_path):
    from warpnet.scenes import SceneError, load_scene

    sc = load_scene("tablecloth", {"colliders.0.file": "missing.usda"})
    with pytest.raises(SceneError, match=r"tablecloth\.toml: \[\[colliders\]\]\[0\]\.file = 'missing\.usda': .*found"):
        sc.build("cpu")
    sc = load_scene("tablecloth", {"colliders.0.prim": "/Table/Nope"})
    with pytest.raises(SceneError, match=r"no UsdGeom\.Mesh at '/Table/Nope' \(meshes in the file: /Table/Geom"):
        sc.build("cpu")


def test_two_prims_make_one_cloth_and_two_outputs(tmp_path):
    path = tmp_path / "asset.usda"
    pts, faces = _asset(path)
    stage = Usd.Stage.Open(str(path))
    second = UsdGeom.Mesh.Define(stage, "/Asset/Panel")  # a triangle strip beside the sheet, not touching it
    second.CreatePointsAttr(Vt.Vec3fArray([(0, 40, 0), (10, 40, 0), (0, 50, 0), (10, 50, 0)]))
    second.CreateFaceVertexCountsAttr([3, 3])
    second.CreateFaceVertexIndicesAttr([0, 1, 2, 1, 3, 2])
    stage.Save()
    net = from_mesh(path, prim_path=["/Asset/Sheet", "/Asset/Panel"])
    a, b = net.meta["sources"]
    assert (a.offset, b.offset, b.point_count) == (0, len(pts), 4)
    vi = net.meta["vertex_index"]
    out = tmp_path / "two.usda"
    xs = _frames(net, 2)
    with UsdExporter(out, topology_points=net.positions, source=[a, b], vertex_index=vi, color_by=None) as ex:
        for x in xs:
            ex.write_frame(x)
    got = read_points(out, "/World/Asset/Panel")
    np.testing.assert_allclose(got[1], xs[1][vi[len(pts) :]], atol=1e-6)
    # without the clip folder a reader still finds the topology, but no points
    import shutil

    shutil.rmtree(tmp_path / "two.usda.clips")
    stage = Usd.Stage.Open(str(out))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/Asset/Panel"))
    assert list(mesh.GetFaceVertexCountsAttr().Get()) == [3, 3] and mesh.GetPointsAttr().Get(1.0) is None


def test_y_up_asset_falls_along_minus_y(tmp_path):
    """A Y-up asset (Maya, Houdini) with no [scene].gravity falls along -y and is written Y-up."""
    from warpnet.scenes import load_scene, run_scene

    stage = Usd.Stage.CreateNew(str(tmp_path / "yup.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)  # (unauthored, USD's fallback is centimeters)
    mesh = UsdGeom.Mesh.Define(stage, "/Cloth")
    mesh.CreatePointsAttr(Vt.Vec3fArray([(x * 0.1, 1.0, z * 0.1) for z in range(3) for x in range(3)]))
    mesh.CreateFaceVertexCountsAttr([4] * 4)
    mesh.CreateFaceVertexIndicesAttr([0, 3, 4, 1, 1, 4, 5, 2, 3, 6, 7, 4, 4, 7, 8, 5])
    stage.Save()
    scene = tmp_path / "yup.toml"
    scene.write_text('[network]\nmesh = "yup.usda"\n[material]\nareal_density = 0.2\nstretch_stiffness = 100.0\n')
    sc = load_scene(scene)
    summary = run_scene(sc, tmp_path / "out", frames=3, progress=False)
    out = Usd.Stage.Open(summary["usd"])
    assert UsdGeom.GetStageUpAxis(out) == UsdGeom.Tokens.y
    x = read_points(summary["usd"], "/World/Cloth")
    t = 3 / 30
    np.testing.assert_allclose(x[-1][:, 1], 1.0 - 0.5 * 9.81 * t * t, rtol=2e-3)  # free fall along -y
    np.testing.assert_allclose(x[-1][:, [0, 2]], x[0][:, [0, 2]], atol=1e-6)


def test_grid_cloth_gets_uvs(tmp_path):
    from warpnet.scenes import run_scene

    summary = run_scene("hanging-cloth", tmp_path, resolution=6, frames=1, progress=False)
    stage = Usd.Stage.Open(summary["usd"])
    st = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath("/World/Mesh")).GetPrimvar("st")
    uv = np.asarray(st.Get())
    assert st.GetInterpolation() == "vertex" and uv.shape == (36, 2)
    np.testing.assert_allclose(uv[[0, 5, 30, 35]], [[0, 0], [1, 0], [0, 1], [1, 1]])

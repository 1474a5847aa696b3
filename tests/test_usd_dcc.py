"""What a DCC reads from warpnet's USD: velocities consistent with the written motion, a sheet's stress and moment
colours, override layers and shots that stand on their own, time codes and rates from the source, rotated grids,
and usd-core's validators clean on the outputs of every built-in scene (tiny resolutions, a few frames)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Sdf, Usd, UsdGeom, UsdShade, UsdValidation, Vt  # noqa: E402

from warpnet.io.usd import diverging_colors  # noqa: E402
from warpnet.scenes import SceneError, list_scenes, load_scene, make_assets, run_scene  # noqa: E402

EXAMPLES = Path(__file__).parent.parent / "examples"


def samples(stage, path: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(time codes, values) of every time sample of ``path``'s attribute ``name``."""
    a = stage.GetPrimAtPath(path).GetAttribute(name)
    assert a, f"{path}.{name} missing"
    codes = np.array(a.GetTimeSamples())
    return codes, np.array([np.asarray(a.Get(t), dtype=np.float64) for t in codes])


def central_difference(codes: np.ndarray, x: np.ndarray, fps: float) -> np.ndarray:
    """(x[k+1] - x[k-1]) / (t[k+1] - t[k-1]), one-sided at both ends: the frame-averaged velocity of the motion."""
    t = codes / fps
    lo, hi = np.r_[0, np.arange(len(t) - 1)], np.r_[np.arange(1, len(t)), len(t) - 1]
    return (x[hi] - x[lo]) / (t[hi] - t[lo])[:, None, None]


def validation_errors(path) -> list[str]:
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    found = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
    return [e.GetErrorAsString() for e in found if e.GetType() == UsdValidation.ValidationErrorType.Error]


def coarse_tablecloth(tmp_path, monkeypatch) -> Path:
    """The tablecloth asset at 21 x 16 nodes (8 cm edges) instead of 41 x 31, for a quick run with contact."""
    monkeypatch.setattr(make_assets, "CLOTH_NODES", (21, 16))
    return make_assets.write_assets(tmp_path / "assets")[1]


def test_velocities_are_the_frame_averaged_motion_in_contact(tmp_path, monkeypatch):
    """On the tablecloth falling onto the table (contact from frame ~3), the written velocities of the mesh, the
    curves, the points and the override are the central difference of their written points; the simulator's own
    velocities at the frame ends are not (the contact response changes them within a frame)."""
    cloth = coarse_tablecloth(tmp_path, monkeypatch)
    sc = load_scene("tablecloth", {"network.mesh": str(cloth), "output.edges": True, "output.points": True})
    sim_v = []
    summary = run_scene(
        sc,
        tmp_path / "out",
        frames=8,
        progress=False,
        frames_callback=lambda s: sim_v.append(s.state.velocities.numpy()),
    )
    stage, over = Usd.Stage.Open(summary["usd"]), Usd.Stage.Open(summary["override"])
    fps = stage.GetTimeCodesPerSecond()
    for st, path in (
        (stage, "/World/Tablecloth/Cloth"),
        (stage, "/World/Edges"),
        (stage, "/World/Nodes"),
        (over, "/Tablecloth/Cloth"),
    ):
        codes, x = samples(st, path, "points")
        _, v = samples(st, path, "velocities")
        assert len(codes) == 9
        fd = central_difference(codes, x, fps)
        np.testing.assert_allclose(v, fd, atol=1e-4 * np.abs(fd).max(), err_msg=path)
    # contact: over the table top (z = 0.78 m) the cloth rests on it (in free fall it would be at 0.47 m by now)
    codes, x = samples(stage, "/World/Nodes", "points")
    on_top = (np.abs(x[-1][:, 0]) < 0.5) & (np.abs(x[-1][:, 1]) < 0.3)
    assert on_top.sum() > 50 and np.abs(x[-1][on_top, 2] - 0.784).max() < 0.01
    fd = central_difference(codes, x, fps)
    gap = [np.linalg.norm(sim_v[k - 1] - fd[k]) / np.linalg.norm(fd[k]) for k in range(3, 8)]
    assert min(gap) > 0.5, gap  # what "state" velocities would write: 57-210 % off the motion in frames 3-7


def _principal(v: np.ndarray) -> np.ndarray:
    """The eigenvalue of largest magnitude of each symmetric 2 x 2 tensor given in Voigt order (11, 22, 12)."""
    t = np.stack([np.stack([v[:, 0], v[:, 2]], -1), np.stack([v[:, 2], v[:, 1]], -1)], -2)
    w = np.linalg.eigvalsh(t)
    return np.where(np.abs(w[:, 0]) > np.abs(w[:, 1]), w[:, 0], w[:, 1])


def _node_mean(term, values: np.ndarray, n: int) -> np.ndarray:
    num, den = np.zeros(n), np.zeros(n)
    for tri, a, q in zip(term.triangles, term.area, values, strict=True):
        num[tri] += a * q
        den[tri] += a
    return np.divide(num, den, out=np.zeros(n), where=den > 0)


def test_sheet_colours_show_the_membrane_stress(tmp_path):
    """hanging-cloth (a sheet) colours by its membrane stress by default; primvars:stress and primvars:moment are
    the area-weighted means at the vertices of the triangles' principal stress and moment of largest magnitude,
    evaluated here again in float64 from the written points; the colour range is the run's 99th percentile."""
    sc = load_scene("hanging-cloth", {"network.nx": 5, "network.ny": 5, "integrator.substeps": 60})
    summary = run_scene(sc, tmp_path, frames=3, progress=False)
    stage = Usd.Stage.Open(summary["usd"])
    root = stage.GetPrimAtPath("/World")
    assert root.GetAttribute("warpnet:colorBy").Get() == "stress"
    model, _, _ = sc.build("cpu")
    terms = {t.name: t for t in model.terms}
    codes, x = samples(stage, "/World/Mesh", "points")
    _, stress = samples(stage, "/World/Mesh", "primvars:stress")
    _, moment = samples(stage, "/World/Mesh", "primvars:moment")
    for k in range(len(codes)):
        want = _node_mean(terms["membrane"], _principal(terms["membrane"].stress(x[k])), len(x[k]))
        np.testing.assert_allclose(stress[k], want, atol=1e-4 * np.abs(stress).max())
        want = _node_mean(terms["plate"], _principal(terms["plate"].state_np(x[k])), len(x[k]))
        np.testing.assert_allclose(moment[k], want, atol=1e-4 * np.abs(moment).max())
    assert np.abs(stress[-1]).max() > 1.0  # [N/m]: the pinned corners carry the sheet
    a = float(np.percentile(np.abs(stress), 99.0))
    np.testing.assert_allclose(root.GetAttribute("warpnet:colorRange").Get(), (-a, a), rtol=1e-5)
    _, rgb = samples(stage, "/World/Mesh", "primvars:displayColor")
    for k in range(len(codes)):
        np.testing.assert_allclose(rgb[k], diverging_colors(stress[k], -a, a), atol=1e-6)
    assert (rgb[-1] < 0.9).any()  # not blank white


def _scene(name: str, tmp_path, monkeypatch):
    if name == "tablecloth":
        return load_scene(name, {"network.mesh": str(coarse_tablecloth(tmp_path, monkeypatch))})
    sc = load_scene(name)
    if sc.network["builder"] == "disk":
        return sc.with_overrides({"network.spacing": 0.05})
    return sc.with_overrides({"network.nx": 4, "network.ny": 4, "integrator.substeps": 40})


@pytest.mark.parametrize("name", list_scenes())
def test_every_builtin_scene_opens_clean(name, tmp_path, monkeypatch):
    """Each built-in scene at 4 x 4 nodes (the tablecloth at 21 x 16), 2 frames from time code 1001: usd-core's
    validators report no error on its outputs; stage metadata, time codes, prim paths, velocities, colours and
    material as documented (docs/usd_output.md)."""
    sc = _scene(name, tmp_path, monkeypatch)
    summary = run_scene(sc, tmp_path / "out", frames=2, start_frame=1001, progress=False)
    outputs = [summary["usd"]] + ([summary["override"]] if summary["override"] else [])
    assert (name == "tablecloth") == (len(outputs) == 2)
    for path in outputs:
        assert not validation_errors(path), (path, validation_errors(path))
        stage = Usd.Stage.Open(path)
        assert stage.GetTimeCodesPerSecond() == stage.GetFramesPerSecond() == sc.run["fps"]
        assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1001.0, 1003.0)
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and stage.GetDefaultPrim()
        assert UsdGeom.GetStageMetersPerUnit(stage) == (0.01 if path.endswith(".over.usda") else 1.0)
    stage = Usd.Stage.Open(summary["usd"])
    mesh = "/World/Tablecloth/Cloth" if name == "tablecloth" else "/World/Mesh"
    codes, x = samples(stage, mesh, "points")
    assert codes.tolist() == [1001.0, 1002.0, 1003.0]
    np.testing.assert_allclose(
        samples(stage, mesh, "velocities")[1], central_difference(codes, x, sc.run["fps"]), atol=1e-4
    )
    assert stage.GetPrimAtPath("/World").GetAttribute("warpnet:colorBy").Get() == "stress"
    assert stage.GetPrimAtPath(mesh).GetAttribute("primvars:displayColor").GetTimeSamples() == codes.tolist()
    if name == "tablecloth":
        assert stage.GetPrimAtPath("/World/Tablecloth").IsA(UsdGeom.Xform)  # the source's hierarchy
        reader = UsdShade.Shader(stage.GetPrimAtPath("/World/Looks/ClothMaterial/DisplayColor"))
        assert reader.GetInput("varname").GetTypeName() == Sdf.ValueTypeNames.String
        assert "stress" in stage.GetPrimAtPath("/World/Looks/ClothMaterial").GetDocumentation()
        over = Usd.Stage.Open(summary["override"])
        assert samples(over, "/Tablecloth/Cloth", "points")[0].tolist() == codes.tolist()
        assert over.GetDefaultPrim().GetPath() == "/Tablecloth"


def test_time_codes_and_rate_from_the_source(tmp_path):
    """A Y-up source starting at time code 1 at 24 codes per second, in a scene without [run].fps: the output
    starts at 1, runs at 24 fps (frame 3 is t = 3/24 s of free fall), unless the scene or the call says otherwise."""
    stage = Usd.Stage.CreateNew(str(tmp_path / "src.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(1.0)
    stage.SetEndTimeCode(48.0)
    stage.SetTimeCodesPerSecond(24.0)
    mesh = UsdGeom.Mesh.Define(stage, "/Set/Cloth")
    mesh.CreatePointsAttr(Vt.Vec3fArray([(x * 0.1, 1.0, z * 0.1) for z in range(3) for x in range(3)]))
    mesh.CreateFaceVertexCountsAttr([4] * 4)
    mesh.CreateFaceVertexIndicesAttr([0, 3, 4, 1, 1, 4, 5, 2, 3, 6, 7, 4, 4, 7, 8, 5])
    stage.Save()
    scene = tmp_path / "src.toml"
    scene.write_text('[network]\nmesh = "src.usda"\n[material]\nareal_density = 0.2\nstretch_stiffness = 100.0\n')
    summary = run_scene(load_scene(scene), tmp_path / "a", frames=3, progress=False)
    out = Usd.Stage.Open(summary["usd"])
    assert out.GetTimeCodesPerSecond() == 24.0 and (out.GetStartTimeCode(), out.GetEndTimeCode()) == (1.0, 4.0)
    codes, x = samples(out, "/World/Set/Cloth", "points")
    assert codes.tolist() == [1.0, 2.0, 3.0, 4.0]
    np.testing.assert_allclose(x[-1][:, 1], 1.0 - 0.5 * 9.81 * (3 / 24) ** 2, rtol=2e-3)
    summary = run_scene(
        load_scene(scene, {"run.fps": 30.0, "output.start_frame": 0}), tmp_path / "b", frames=3, progress=False
    )
    out = Usd.Stage.Open(summary["usd"])
    assert out.GetTimeCodesPerSecond() == 30.0 and (out.GetStartTimeCode(), out.GetEndTimeCode()) == (0.0, 3.0)
    summary = run_scene(
        load_scene(scene, {"output.start_frame": 0}), tmp_path / "c", frames=1, start_frame=101, progress=False
    )
    assert Usd.Stage.Open(summary["usd"]).GetStartTimeCode() == 101.0  # the call over the scene over the source
    with pytest.raises(SceneError, match=r"start_frame = nan: expected a finite time code"):
        run_scene(load_scene(scene), tmp_path / "d", frames=1, start_frame=float("nan"), progress=False)


def test_rotated_grid(tmp_path):
    """[network].rotate as Euler XYZ degrees or axis-angle turns the grid about the world origin as SciPy's
    rotations do (extrinsic x, then y, then z); mesh networks: tests/test_refine.py."""
    from scipy.spatial.transform import Rotation

    base = load_scene("drape", {"network.nx": 4, "network.ny": 3}).cloth().positions
    angles = [30.0, -20.0, 45.0]
    got = load_scene("drape", {"network.nx": 4, "network.ny": 3, "network.rotate": angles}).cloth().positions
    np.testing.assert_allclose(got, base @ Rotation.from_euler("xyz", angles, degrees=True).as_matrix().T, atol=1e-12)
    spec = {"axis": [1.0, 2.0, 2.0], "angle": 70.0}
    got = load_scene("drape", {"network.nx": 4, "network.ny": 3, "network.rotate": spec}).cloth().positions
    want = Rotation.from_rotvec(np.radians(70.0) * np.array([1.0, 2.0, 2.0]) / 3.0).as_matrix()
    np.testing.assert_allclose(got, base @ want.T, atol=1e-12)
    for bad, msg in (([1, 2], "expected \\[rx, ry, rz\\]"), ({"axis": [0, 0, 0], "angle": 1}, "non-zero")):
        with pytest.raises(SceneError, match=rf"drape\.toml: \[network\]\.rotate = .*{msg}"):
            load_scene("drape", {"network.rotate": bad})


def test_shot_layer_moves_with_its_folder(tmp_path):
    """examples/layer_override.py: the shot, its override and the copied assets moved elsewhere as a folder still
    compose: the asset's cloth at the override's points, every asset path relative, validators clean."""
    sys.path.insert(0, str(EXAMPLES))
    try:
        from layer_override import write_shot
    finally:
        sys.path.remove(str(EXAMPLES))
    write_shot(tmp_path / "made", frames=2)
    shutil.move(tmp_path / "made", tmp_path / "moved")
    shot = tmp_path / "moved" / "shot.usda"
    layer = Sdf.Layer.FindOrOpen(str(shot))
    assert all(p.startswith("./") for p in layer.subLayerPaths)
    assert not validation_errors(shot), validation_errors(shot)
    stage = Usd.Stage.Open(str(shot))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01 and stage.GetEndTimeCode() == 2.0
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Tablecloth/Cloth"))
    m = np.asarray(UsdGeom.Xformable(mesh).ComputeLocalToWorldTransform(2.0))
    local = np.asarray(mesh.GetPointsAttr().Get(2.0), dtype=np.float64)
    world = 0.01 * (np.column_stack([local, np.ones(len(local))]) @ m)[:, :3]
    standalone = Usd.Stage.Open(str(tmp_path / "moved" / "tablecloth.usd"))
    np.testing.assert_allclose(world, samples(standalone, "/World/Tablecloth/Cloth", "points")[1][-1], atol=2e-6)
    assert stage.GetPrimAtPath("/Table/Geom").IsA(UsdGeom.Mesh)
    assert UsdShade.MaterialBindingAPI(mesh.GetPrim()).ComputeBoundMaterial()[0].GetPath() == "/Tablecloth/Looks/Linen"


def test_layout_layer_rotates_a_mesh(tmp_path):
    """docs/usd_output.md's layout route: a card authored flat, stood up by a layout layer that rotates it, is read
    vertical; its override layer, sublayered over the layout, reproduces the standalone's world points."""
    card = Usd.Stage.CreateNew(str(tmp_path / "card.usda"))
    UsdGeom.SetStageMetersPerUnit(card, 0.01)
    UsdGeom.SetStageUpAxis(card, UsdGeom.Tokens.z)
    card.SetDefaultPrim(UsdGeom.Xform.Define(card, "/Card").GetPrim())
    mesh = UsdGeom.Mesh.Define(card, "/Card/Mesh")
    mesh.CreatePointsAttr(Vt.Vec3fArray([(10.0 * i, 10.0 * j, 0.0) for j in range(3) for i in range(3)]))
    mesh.CreateFaceVertexCountsAttr([4] * 4)
    mesh.CreateFaceVertexIndicesAttr([0, 1, 4, 3, 1, 2, 5, 4, 3, 4, 7, 6, 4, 5, 8, 7])
    card.Save()
    (tmp_path / "layout.usda").write_text(
        '#usda 1.0\n(\n    subLayers = [@./card.usda@]\n    metersPerUnit = 0.01\n    upAxis = "Z"\n)\n\n'
        'over "Card"\n{\n    double3 xformOp:translate = (0, 0, 150)\n    float3 xformOp:rotateXYZ = (90, 0, 0)\n'
        '    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]\n}\n'
    )
    (tmp_path / "card.toml").write_text(
        '[network]\nmesh = "layout.usda"\nprim = "/Card/Mesh"\n[material]\nareal_density = 0.2\n'
        'stretch_stiffness = 100.0\n[pins]\nnodes = [6, 7, 8]\n[output]\noverride = "card.over.usda"\n'
    )
    summary = run_scene(load_scene(tmp_path / "card.toml"), tmp_path / "out", frames=2, progress=False)
    stage = Usd.Stage.Open(summary["usd"])
    _, x = samples(stage, "/World/Card/Mesh", "points")
    np.testing.assert_allclose(x[0][:, 1], 0.0, atol=1e-6)  # the flat card (z = 0) now stands in y = 0
    np.testing.assert_allclose(sorted(set(np.round(x[0][:, 2], 6))), [1.5, 1.6, 1.7])  # from 1.5 m up to 1.7 m
    shot = Sdf.Layer.CreateNew(str(tmp_path / "out" / "shot.usda"))
    shot.subLayerPaths.append("./card.over.usda")
    shot.subLayerPaths.append("../layout.usda")
    shot.Save()
    composed = Usd.Stage.Open(shot.identifier)
    m = UsdGeom.Mesh(composed.GetPrimAtPath("/Card/Mesh"))
    xf = np.asarray(UsdGeom.Xformable(m).ComputeLocalToWorldTransform(2.0))
    local = np.asarray(m.GetPointsAttr().Get(2.0), dtype=np.float64)
    np.testing.assert_allclose(0.01 * (np.column_stack([local, np.ones(9)]) @ xf)[:, :3], x[-1], atol=2e-6)

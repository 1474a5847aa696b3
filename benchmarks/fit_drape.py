"""Fitting the bending to a drape coefficient or a silhouette (warpnet.diff.fit_material, its silhouette targets).

``known``: the built-in ``cusick`` scene (a 30 cm specimen on an 18 cm disk) at mesh size ``--spacing`` [mm], the
explicit integrator (``dt = "auto"``), air damping ``--damping`` for ``--duration`` s, its material replaced by
``--density``, ``--stretch``, ``--shear`` and the bending ``--bending`` [N m]; the target is that drape's last frame
made by the default Simulator: its soft drape coefficient (``--target dc``), or its outline (``--target
silhouette``: the drape's node and edge points seen from above, ``--outline samples``; or the boundary pixels of
its rasterised shadow, ``--outline raster``, what a photograph gives). The fit starts from the bending times
``--start`` and fits ``bending_stiffness`` alone (one number determines one field).

``measured``: a preset fabric of warpnet.cloth.fabrics (``--fabric``, default petrak-f9) in the same scene, its
stretch stiffnesses times ``--stretch-factor`` (a larger stable substep), fitted to its measured Cusick drape
coefficient by one factor on its KES bending (``bending_scale``); then a forward run at the fitted factor gives
the drape coefficient again, soft and rasterised (:func:`warpnet.cloth.measure.projected_area`), and its folds.

``compare``: the soft drape coefficient (the fit's defaults) against the rasterised one and the nodes' convex hull,
on drapes of a preset (or the scene's own material, ``--fabric scene``, with its implicit integrator:
``--implicit``) at the mesh sizes ``--spacing``.

Each prints and writes (``--json``) what it measured: the start, the fitted value, the drape coefficients, the
rollouts and the time.

    python benchmarks/fit_drape.py known --target dc --start 1.4
    python benchmarks/fit_drape.py known --target silhouette --start 0.6
    python benchmarks/fit_drape.py measured --spacing 10 --duration 1.5 --damping 15
    python benchmarks/fit_drape.py compare --fabric petrak-f9 --spacing 15 10 7.5 5 --duration 1.5 --damping 6
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import warp as wp

wp.config.quiet = True
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import warpnet  # noqa: E402
from warpnet.cloth import fabrics  # noqa: E402
from warpnet.cloth.measure import fold_count, projected_area  # noqa: E402
from warpnet.diff import fit_material  # noqa: E402
from warpnet.diff.targets import DrapeCoefficient, SilhouetteTarget  # noqa: E402


def scene(spacing_mm: float, duration: float, damping: float, material: dict, fps: float = 30.0, implicit=False):
    """The cusick scene at ``spacing_mm``, explicit (or its own implicit integrator), ``damping`` [1/s],
    ``duration`` [s], ``material``."""
    over = {
        "network.spacing": spacing_mm * 1e-3,
        "run.duration": duration,
        "run.fps": fps,
        "integrator.damping": damping,
        "material": material,
    }
    if not implicit:
        over.update({"integrator.kind": "explicit", "integrator.dt": "auto"})
    return warpnet.load_scene("cusick", over)


def fabric_material(name: str, stretch_factor: float) -> dict:
    """The cusick scene's [material] of a preset fabric (KES bending), its stretch stiffnesses times
    ``stretch_factor``; "scene": the scene's own material."""
    if name == "scene":
        return {}
    m = fabrics.preset(name, "kes")
    d11, _, d22, _ = m.bending_rigidity()
    s = stretch_factor
    return dict(
        areal_density=m.areal_density,
        stretch_stiffness=s * math.sqrt(m.warp * m.weft),
        stretch_warp=s * m.warp,
        stretch_weft=s * m.weft,
        shear_stiffness=m.shear,
        bending_stiffness=math.sqrt(d11 * d22),
        bending_warp=d11,
        bending_weft=d22,
    )


def compare(args) -> list:
    """The soft drape coefficient (the fit's defaults) against the rasterised one, drape by drape."""
    from warpnet.cloth.measure import hull_area

    rows = []
    for h in args.spacing:
        sc = scene(
            h, args.duration, args.damping, fabric_material(args.fabric, args.stretch_factor), 30.0, args.implicit
        )
        model, x, ke, seconds = last_frame(sc, args.device)
        dc_raster, _ = raster(model, x)
        probe = DrapeCoefficient(0.5)
        probe.bind(model)
        soft = probe.drape_coefficient(x)
        tris = warpnet.cloth.mesh.triangles(model.faces, model.node_count)
        x0 = model.initial_positions
        a_spec, a_disk = (projected_area(x0, t, 5e-4)[0] for t in (tris, tris[model.fixed[tris].all(axis=1)]))
        _, img, lo = projected_area(x, tris, 5e-4)
        row = dict(fabric=args.fabric, spacing_mm=h, nodes=model.node_count, duration=args.duration, ke=ke)
        row.update(implicit=args.implicit, bins=probe.outline.bins, temperature_m=probe.outline.temperature)
        row.update(soft=soft, raster=dc_raster, hull=(hull_area(x[:, :2]) - a_disk) / (a_spec - a_disk))
        row.update(folds=fold_count(img, lo, 5e-4), run_s=seconds)
        rows.append(row)
        print(
            f"{args.fabric} h = {h:g} mm ({model.node_count} nodes, {row['folds']} folds, KE {ke:.2g} J): DC soft "
            f"{soft:.4f}, raster {dc_raster:.4f} ({100 * (soft / dc_raster - 1):+.1f} %), hull {row['hull']:.4f}; "
            f"K = {probe.outline.bins}, T = {1e3 * probe.outline.temperature:.2f} mm",
            flush=True,
        )
    return rows


def last_frame(sc, device):
    """(model, last positions (n, 3) float64, kinetic energy at the end [J], seconds) of the default Simulator."""
    model, _, sim = sc.build(device)
    t0 = time.perf_counter()
    sim.run(sc.frames)
    seconds = time.perf_counter() - t0
    x = sim.state.positions.numpy().astype(np.float64)
    v = sim.state.velocities.numpy().astype(np.float64)
    return model, x, 0.5 * float(np.sum(model.node_mass_np * np.sum(v * v, axis=1))), seconds


def raster(model, x, pixel: float = 5e-4) -> tuple[float, np.ndarray]:
    """(the rasterised drape coefficient, the shadow's boundary pixel centres (m, 2) [m]); A_specimen and A_disk
    the same measure of the flat mesh and of its held triangles (benchmarks/cusick_convergence.py)."""
    tris = warpnet.cloth.mesh.triangles(model.faces, model.node_count)
    x0 = model.initial_positions
    held = model.fixed[tris].all(axis=1)
    a_spec, a_disk = projected_area(x0, tris, pixel)[0], projected_area(x0, tris[held], pixel)[0]
    area, img, lo = projected_area(x, tris, pixel)
    pad = np.pad(img, 1)
    inner = pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    ix, iy = np.nonzero(img & ~inner)
    edge = np.column_stack([lo[0] + (ix + 0.5) * pixel, lo[1] + (iy + 0.5) * pixel])
    return (area - a_disk) / (a_spec - a_disk), edge


def known(args) -> dict:
    mat = dict(
        areal_density=args.density,
        stretch_stiffness=args.stretch,
        shear_stiffness=args.shear,
        bending_stiffness=args.bending,
    )
    sc = scene(args.spacing, args.duration, args.damping, mat)
    model, x, ke, forward_s = last_frame(sc, args.device)
    dc_raster, edge = raster(model, x)
    probe = DrapeCoefficient(0.5)
    probe.bind(model)
    dc = probe.drape_coefficient(x)
    if args.target == "dc":
        target = DrapeCoefficient(dc)
    elif args.outline == "samples":
        a, b, t = probe.samples
        target = SilhouetteTarget((x[a] + t[:, None] * (x[b] - x[a]))[:, :2], turn=args.turn)
    else:
        target = SilhouetteTarget(edge, turn=args.turn)
    start = sc.material.bending_stiffness * args.start
    out = dict(case="known", target=args.target, outline=args.outline if args.target != "dc" else None)
    out["turn"] = args.turn if args.target != "dc" else None
    out.update(spacing_mm=args.spacing, nodes=model.node_count, duration=args.duration, damping=args.damping)
    out.update(material=mat, true=args.bending, start=start, target_dc=dc, target_dc_raster=dc_raster, target_ke=ke)
    out["forward_s"] = forward_s
    res = _fit(sc, target, "bending_stiffness", start, args)
    out.update(res)
    out["fitted"] = res["values"]["bending_stiffness"]
    out["relative_error"] = out["fitted"] / args.bending - 1.0
    print(
        f"{args.target}{'' if args.target == 'dc' else ' (' + args.outline + ', turn' * args.turn + ')'}: "
        f"h = {args.spacing:g} mm, "
        f"{model.node_count} nodes; D true {args.bending:.4g}, start {start:.4g}, fitted {out['fitted']:.4g} N m "
        f"({100 * out['relative_error']:+.2f} %); target DC {dc:.4f} soft / {dc_raster:.4f} raster; "
        f"{res['evaluations']} rollouts, {res['fit_s']:.1f} s: {res['message']}",
        flush=True,
    )
    return out


def measured(args) -> dict:
    mat = fabric_material(args.fabric, args.stretch_factor)
    s = args.stretch_factor
    goal = fabrics.measured(args.fabric).drape_coefficient
    sc = scene(args.spacing, args.duration, args.damping, mat)
    out = dict(case="measured", fabric=args.fabric, measured_dc=goal, spacing_mm=args.spacing)
    out.update(duration=args.duration, damping=args.damping, stretch_factor=s, material=mat)
    res = _fit(sc, DrapeCoefficient(goal), "bending_scale", args.start, args, bounds=(args.low, args.high))
    out.update(res)
    f = res["values"]["bending_scale"]
    again = scene(args.spacing, args.duration, args.damping, {**mat, **_scaled(mat, f)})
    model, x, ke, forward_s = last_frame(again, args.device)
    probe = DrapeCoefficient(goal)
    probe.bind(model)
    out.update(nodes=model.node_count, fitted_factor=f, forward_dc=probe.drape_coefficient(x), forward_ke=ke)
    out["forward_dc_raster"] = raster(model, x)[0]
    tris = warpnet.cloth.mesh.triangles(model.faces, model.node_count)
    out["forward_folds"] = fold_count(*projected_area(x, tris, 5e-4)[1:], 5e-4)
    print(
        f"{args.fabric}: h = {args.spacing:g} mm, {model.node_count} nodes; measured DC {goal}; KES bending factor "
        f"start {args.start:g}, fitted {f:.4g}; forward run at the fitted factor: DC {out['forward_dc']:.4f} soft, "
        f"{out['forward_dc_raster']:.4f} raster, {out['forward_folds']} folds (KE {ke:.2g} J); "
        f"{res['evaluations']} rollouts, "
        f"{res['fit_s']:.0f} s: {res['message']}",
        flush=True,
    )
    return out


def _scaled(mat: dict, f: float) -> dict:
    return {k: f * mat[k] for k in ("bending_stiffness", "bending_warp", "bending_weft") if mat.get(k) is not None}


def _fit(sc, target, name: str, start: float, args, bounds=None) -> dict:
    import dataclasses

    if name == "bending_scale":
        material = dataclasses.replace(sc.material, **_scaled(dataclasses.asdict(sc.material), start))
        start_value = 1.0
    else:
        material, start_value = dataclasses.replace(sc.material, **{name: start}), start
    low, high = bounds if bounds is not None else (start_value / 10.0, start_value * 10.0)
    t0 = time.perf_counter()
    res = fit_material(
        sc,
        target,
        [name],
        material=material,
        bounds={name: (low, high)},
        max_evaluations=args.max_evaluations,
        progress=False,
        device=args.device,
    )
    values = dict(res.values)
    if name == "bending_scale":
        values["bending_scale"] *= start  # the factor on the scene's (KES) bending, not on the start
    return dict(
        values=values,
        loss=res.loss,
        initial_loss=res.initial_loss,
        evaluations=res.evaluations,
        message=res.message,
        success=res.success,
        fit_s=time.perf_counter() - t0,
        history=[dict(values=v, loss=loss, **m) for (v, loss), m in zip(res.history, res.measured, strict=True)],
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="case", required=True)
    k = sub.add_parser("known", help="recover a known bending from its own drape's DC or silhouette")
    k.add_argument("--target", choices=("dc", "silhouette"), default="dc")
    k.add_argument("--outline", choices=("samples", "raster"), default="samples")
    k.add_argument("--turn", action="store_true", help="the silhouette compared at its best turn about the axis")
    k.add_argument("--spacing", type=float, default=25.0, help="[mm]")
    k.add_argument("--duration", type=float, default=1.5, help="[s]")
    k.add_argument("--damping", type=float, default=10.0, help="[1/s]")
    k.add_argument("--density", type=float, default=0.2, help="[kg/m^2]")
    k.add_argument("--stretch", type=float, default=200.0, help="[N/m]")
    k.add_argument("--shear", type=float, default=20.0, help="[N/m]")
    k.add_argument("--bending", type=float, default=4e-5, help="the true D [N m]")
    k.add_argument("--start", type=float, default=1.4, help="the start as a factor on the true D")
    m = sub.add_parser("measured", help="fit a preset's KES bending factor to its measured DC")
    m.add_argument("--fabric", default="petrak-f9", choices=list(fabrics.PRESETS))
    m.add_argument("--spacing", type=float, default=10.0, help="[mm]")
    m.add_argument("--duration", type=float, default=1.5, help="[s]")
    m.add_argument("--damping", type=float, default=15.0, help="[1/s] (settles the drape within the duration)")
    m.add_argument("--stretch-factor", type=float, default=0.05, help="a factor on the stretch stiffnesses")
    m.add_argument("--start", type=float, default=1.0, help="the starting factor on the KES bending")
    m.add_argument("--low", type=float, default=0.3, help="the factor's lower bound (relative to the start)")
    m.add_argument("--high", type=float, default=4.0, help="the factor's upper bound (relative to the start)")
    c = sub.add_parser("compare", help="the soft drape coefficient against the rasterised one")
    c.add_argument("--fabric", default="petrak-f9", choices=["scene", *fabrics.PRESETS])
    c.add_argument("--spacing", type=float, nargs="+", default=[15.0], help="[mm]")
    c.add_argument("--duration", type=float, default=1.5, help="[s]")
    c.add_argument("--damping", type=float, default=6.0, help="[1/s]")
    c.add_argument("--stretch-factor", type=float, default=0.05, help="a factor on the stretch stiffnesses")
    c.add_argument("--implicit", action="store_true", help="the scene's implicit integrator")
    for p in (k, m, c):
        p.add_argument("--max-evaluations", type=int, default=20)
        p.add_argument("--device", default="cpu")
        p.add_argument("--json", default=None, help="results file")
    args = ap.parse_args(argv)
    with warnings.catch_warnings():  # the coarse mesh's warning: these drapes are coarse on purpose
        warnings.filterwarnings("ignore", "cusick.toml: the mesh is coarser", UserWarning)
        out = {"known": known, "measured": measured, "compare": compare}[args.case](args)
    if args.json:
        from warpnet.io.files import write_json

        write_json(args.json, out, overwrite=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The Cusick drape coefficient against the mesh size h, for fabrics of different bending lengths.

Each case is the built-in ``cusick`` scene (warpnet/scenes/cusick.toml: a 30 cm specimen held between 18 cm disks,
BS 5058 / ISO 9073-9) at ``[network].spacing = h``, its material replaced by one of :data:`FABRICS`, run for
``--duration`` s by the scene's implicit integrator (backward Euler, 5 steps a 1/30 s frame) or, with
``--integrator explicit``, by symplectic Euler at half the sheet's explicit limit. The drape coefficient
DC = (A_shadow - A_disk) / (A_specimen - A_disk) (:func:`warpnet.cloth.measure.drape_coefficient`) takes A_shadow
as the union of the projected triangles rasterised at ``--pixel``, and A_specimen, A_disk as the same measure of the
flat mesh and of its held triangles (so that the flat mesh gives exactly 1 and a sheet hanging straight down from
the disk 0, whatever the polygon the mesh makes of the circles). DC, the fold count and the kinetic energy are
recorded every ``--every`` s, so that the table says whether the sheet had settled.

    python benchmarks/cusick_convergence.py --fabrics drape stiff --spacing 15 10 7.5 5 --json r.json
    python benchmarks/cusick_convergence.py --fabrics drape --spacing 7.5 --integrator explicit --json e.json
    python benchmarks/cusick_convergence.py --report r.json e.json --doc docs/cloth_validation.md

``--report`` writes (or rewrites) the section "5. Cusick drape" of ``--doc`` from result files, with the machine
and command given by ``--machine`` / ``--command``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from warpnet.cloth.measure import fold_count, projected_area  # noqa: E402
from warpnet.cloth.refine import bending_length  # noqa: E402

FABRICS = {
    "drape": {},  # the scene's own: rho_A 0.2 kg/m^2, k_s 2000 N/m, G t 20 N/m, D 2e-5 N m
    "stiff": {"bending_stiffness": 5e-5},  # 2.5 times stiffer in bending (c 1.36 times longer), the rest the same
}
"""Material overrides of the cusick scene, by name."""
SECTION = "## 5. Cusick drape: convergence with the mesh size"
NOISE = 1e-4
"""[m], the largest initial lift of a node in a perturbed drop."""


def cusick_scene(fabric: str, spacing_mm: float, duration: float, integrator: str):
    """The cusick scene at mesh size ``spacing_mm`` [mm] in ``fabric`` for ``duration`` s."""
    import warpnet

    over = {"network.spacing": spacing_mm * 1e-3, "run.duration": duration, "material": dict(FABRICS[fabric])}
    if integrator == "explicit":
        over.update({"integrator.kind": "explicit", "integrator.dt": "auto"})
    return warpnet.load_scene("cusick", over)


def run_case(fabric, spacing_mm, duration, every, device, integrator="implicit", pixel=5e-4, seed=0, sink=None):
    """One drape (module docstring): its history and what it cost. A ``seed`` > 0 lifts the free nodes of the flat
    specimen by up to ``NOISE`` (uniform, seeded): another drop, another fold pattern."""
    import warp as wp

    import warpnet

    sc = cusick_scene(fabric, spacing_mm, duration, integrator)
    t_build = time.perf_counter()
    model, solver, sim = sc.build(device)
    build_s = time.perf_counter() - t_build
    tris = warpnet.cloth.mesh.triangles(model.faces, model.node_count)
    x0 = model.initial_positions
    held = model.fixed[tris].all(axis=1)
    a_spec = projected_area(x0, tris, pixel)[0]
    a_disk = projected_area(x0, tris[held], pixel)[0]
    if seed:
        lift = np.random.default_rng(seed).uniform(-NOISE, NOISE, model.node_count) * ~model.fixed
        sim.state.positions.assign((x0 + np.outer(lift, [0.0, 0.0, 1.0])).astype(np.float32))
    mass = model.node_mass_np.astype(np.float64)
    c = bending_length(sc.material)
    out = dict(fabric=fabric, spacing_mm=spacing_mm, integrator=integrator, seed=seed)
    out["device"] = str(wp.get_device(device))
    out.update(bending_length_mm=1e3 * c, h_over_c=spacing_mm * 1e-3 / c, nodes=model.node_count)
    out.update(triangles=len(tris), held=int(model.fixed.sum()), substeps=sim.substeps, dt=sim.dt)
    out.update(damping=model.damping, duration=duration, pixel=pixel, build_s=build_s)
    out.update(material={k: getattr(sc.material, k) for k in ("areal_density", "stretch_stiffness", "shear")})
    out["material"]["bending"] = list(sc.material.bending_rigidity())
    out.update(specimen_area=a_spec, disk_area=a_disk, history=[])
    fps, step = sc.run["fps"], max(1, round(every * sc.run["fps"]))
    t0 = time.perf_counter()

    def measure(s):
        x = s.state.positions.numpy().astype(np.float64)
        v = s.state.velocities.numpy().astype(np.float64)
        area, img, lo = projected_area(x, tris, pixel)
        v2 = np.sum(v * v, axis=1)
        out["history"].append(
            dict(
                t=s.frame / fps,
                dc=(area - a_disk) / (a_spec - a_disk),
                folds=fold_count(img, lo, pixel, center=sc.network["origin"][:2]),
                ke=0.5 * float(np.sum(mass * v2)),
                vmax=float(np.sqrt(v2.max())),
                run_s=time.perf_counter() - t0,
            )
        )
        if sink is not None:
            sink(out)

    sim.run(sc.frames, on_frame=lambda s: s.frame % step or measure(s))
    out["run_s"] = time.perf_counter() - t0
    out["dc"] = out["history"][-1]["dc"]
    out["folds"] = out["history"][-1]["folds"]
    if hasattr(solver, "cg_stats"):
        out["cg"] = solver.cg_stats()
    if sink is not None:
        sink(out)
    return out


# -- the report ------------------------------------------------------------------------------------------------------
FINDINGS = """**Reading.** Both fabrics converge, the stiffer one sooner, and both need about the same mesh size in
bending lengths. The stiff fabric's coefficient rises by +2.6, +1.7, +1.2 and +0.2 % per refinement and holds 4
folds from h = 7.5 mm on: within 2 % between successive meshes from 10 -> 7.5 mm (h = c / 4), within 0.2 % from 5 mm
(c / 6). The drape fabric's rises far more (0.33 at 15 mm, 0.50 at 10 mm: meshes of h > c / 3 hang far below the
converged drape) and at every h the drop decides the fold pattern, which moves the coefficient by more than the mesh
does once h <= c / 3: at 7.5 mm 5, 7 and 8 folds gave 0.620, 0.677 and 0.697; at 3.5 mm 7 folds 0.711, 8 folds 0.724
twice. Its mean changes by +3.1 % from 7.5 to 5 mm and +5.0 % from 5 to 3.5 mm (where the 8-fold pattern takes
over), then -0.3 % to 2.5 mm (two drops: 8 folds 0.727, 7 folds 0.709): within 2 % from h = 3.5 mm, c / 6.

In bending lengths: a median edge of c / 6 (the disk mesh's longest edge is 1.42 h, so c / 4.2) puts both fabrics'
coefficients within 0.3 % of the finest mesh's, and c / 4.3 (longest c / 3) leaves the drape fabric about 5 % low.
The longest-edge rule of `warpnet.cloth.refine.warn_if_coarse` (no edge longer than c / 4, from cantilevers)
separates the two for both fabrics (drape: 3.5 mm passes with 5.1 mm < 5.4 mm, 5 mm warns; stiff: 5 mm passes with
7.1 mm < 7.4 mm, 7.5 mm warns), so a scene's warning is that rule, for grid and disk networks too. By it the
built-in `drape` grid (h = 15.9 mm for c = 21.7 mm) is three times too coarse; on the Cusick disk its h gives a
coefficient near 0.33 against 0.72-0.73.

Explicit against implicit, drape fabric at 7.5 mm from the flat specimen: symplectic Euler lands on 7 folds and
0.677 after 12 s (it swung between 0.59 and 0.75 over its first 3 s and settled to 0.1 % by 7.5 s); the implicit
drop that found 7 folds there gave 0.677 too (within 0.1 %), settled in 3 s. The implicit integrator's numerical
damping does not move the static drape; it reaches it faster, and the drop's fold pattern, not the integrator,
decides the coefficient at a given h. No published Cusick coefficient exists for this material, so these are
convergence numbers, not a validation against a measured fabric."""


def table(results: list) -> list[str]:
    """One Markdown table per fabric: DC against h (the mean over the drops, their range), and the change of the mean
    from the next coarser mesh."""
    lines = []
    for fabric in dict.fromkeys(r["fabric"] for r in results):
        mine = [r for r in results if r["fabric"] == fabric]
        r0 = mine[0]
        lines += [
            f"**{fabric}**: D = {r0['material']['bending'][0]:g} N m, bending length c = "
            f"{r0['bending_length_mm']:.1f} mm.",
            "",
            "| integrator | h [mm] | h / c | nodes | drops | DC (mean) | range | change of the mean from the coarser h "
            "| DC 1 s before the end (mean) | folds | KE at the end [J] | run [s] per drop | CG iterations per solve "
            "(mean) |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        groups = {}
        for r in sorted(mine, key=lambda r: (r["integrator"] != "implicit", r["integrator"], -r["spacing_mm"])):
            groups.setdefault((r["integrator"], r["spacing_mm"]), []).append(r)
        prev = None
        for (integrator, h), rows in groups.items():
            dc = np.array([r["dc"] for r in rows])
            before = np.mean([_dc_before(r, 1.0) for r in rows])
            same = prev is not None and prev[0] == integrator
            change = f"{100.0 * (dc.mean() / prev[1] - 1.0):+.1f} %" if same else "-"
            span = f"{dc.min():.3f}-{dc.max():.3f}" if len(dc) > 1 else "-"
            folds = ", ".join(str(r["folds"]) for r in rows)
            ke = max(r["history"][-1]["ke"] for r in rows)
            cg = [r["cg"]["iterations_mean"] for r in rows if r.get("cg")]
            lines.append(
                f"| {integrator} | {h:g} | {rows[0]['h_over_c']:.2f} | {rows[0]['nodes']} | {len(rows)} "
                f"| {dc.mean():.3f} | {span} | {change} | {before:.3f} | {folds} | {ke:.1e} "
                f"| {np.mean([r['run_s'] for r in rows]):.0f} | {f'{np.mean(cg):.0f}' if cg else '-'} |"
            )
            prev = (integrator, dc.mean())
        lines.append("")
    return lines


def _dc_before(r: dict, dt: float) -> float:
    """DC of run ``r`` ``dt`` s before its last measurement."""
    hist = r["history"]
    return next((h["dc"] for h in reversed(hist) if h["t"] <= hist[-1]["t"] - dt + 1e-9), float("nan"))


def section(results: list, machine: str, command: str) -> list[str]:
    """The section's Markdown lines."""
    r0 = next((r for r in results if r["integrator"] == "implicit"), results[0])
    m = r0["material"]
    longer = sorted({r["duration"] for r in results if r["duration"] != r0["duration"]})
    runs = f"{r0['duration']:g} s from flat"
    if longer:
        runs += f" ({', '.join(f'{d:g}' for d in longer)} s for the explicit run, which had not settled by then)"
    text = (
        "The built-in `cusick` scene (`warpnet/scenes/cusick.toml`: a 30 cm specimen held between 18 cm disks, BS 5058"
        " / ISO 9073-9) at mesh size h (`[network].spacing`: concentric rings of nodes, one on the disk's rim, "
        f"Delaunay), rho_A = {m['areal_density']} kg/m^2, k_s = {m['stretch_stiffness']:g} N/m, G t = {m['shear']:g} "
        "N/m, the bending rigidity D of each fabric below; air damping "
        f"{r0['damping']:g} /s, {runs}. Implicit: backward Euler, 5 steps a 1/30 s frame, one Newton step each, "
        "CG to 1e-2 (the scene's defaults); "
        "explicit: symplectic Euler at half the explicit limit. Drops: seed 0 from the flat specimen, seeds 1 and 2 "
        f"with its free nodes lifted by up to {1e3 * NOISE:g} mm (uniform, seeded), each a fold pattern of its own. "
        "DC = (A_shadow - A_disk) / (A_specimen - A_disk), A_shadow the union of the projected triangles rasterised at "
        f"{1e3 * r0['pixel']:g} mm, A_specimen and A_disk the same measure of the flat mesh and of its held triangles; "
        "the change is that from the next coarser h. Folds: lobes of the shadow's outline (prominence >= 1 cm). "
        f"`benchmarks/cusick_convergence.py`; machine: {machine}; command: `{command}`."
    )
    return [SECTION, "", text, "", *table(results), FINDINGS, ""]


def write_section(doc: Path, lines: list[str]) -> None:
    """Replace the section (to the next '## ' heading or the end) in ``doc``, or append it."""
    from warpnet.io.files import write_text

    old = doc.read_text().splitlines()
    start = next((i for i, line in enumerate(old) if line.startswith(SECTION[:20])), None)
    if start is None:
        new = old + [""] + lines
    else:
        end = next((i for i in range(start + 1, len(old)) if old[i].startswith("## ")), len(old))
        new = old[:start] + lines + old[end:]
    while new and not new[-1]:
        new.pop()
    write_text(doc, "\n".join(new) + "\n", overwrite=True)
    print(f"wrote {doc}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fabrics", nargs="+", default=list(FABRICS), choices=list(FABRICS))
    ap.add_argument("--spacing", nargs="+", type=float, default=[15.0, 10.0, 7.5, 5.0], help="mesh sizes h [mm]")
    ap.add_argument("--integrator", choices=("implicit", "explicit"), default="implicit")
    ap.add_argument("--duration", type=float, default=4.0, help="[s] from flat")
    ap.add_argument("--every", type=float, default=0.5, help="[s] between measurements")
    ap.add_argument("--pixel", type=float, default=5e-4, help="[m] of the shadow's raster")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0], help="drops: 0 flat, s > 0 perturbed (seeded)")
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None, help="results file, rewritten after every measurement")
    ap.add_argument("--report", nargs="+", default=None, help="result files: write the section of --doc instead")
    ap.add_argument("--doc", default=str(ROOT / "docs" / "cloth_validation.md"))
    ap.add_argument("--machine", default="?")
    ap.add_argument("--command", default="python benchmarks/cusick_convergence.py")
    args = ap.parse_args(argv)
    if args.report:
        results = [r for path in args.report for r in json.loads(Path(path).read_text())]
        write_section(Path(args.doc), section(results, args.machine, args.command))
        return 0
    import warp as wp

    from warpnet.io.files import write_json

    wp.config.quiet = True
    done = []

    def sink(partial):
        if args.json:
            write_json(args.json, done + [partial], overwrite=True)

    for fabric in args.fabrics:
        for h in args.spacing:
            for seed in args.seeds:
                r = run_case(fabric, h, args.duration, args.every, args.device, args.integrator, args.pixel, seed, sink)
                done.append(r)
                rows = " ".join(f"{x['t']:.1f}:{x['dc']:.4f}" for x in r["history"])
                print(
                    f"{fabric} h={h:g} mm seed={seed} nodes={r['nodes']} DC={r['dc']:.4f} folds={r['folds']} "
                    f"run={r['run_s']:.0f}s cg={r.get('cg')} | {rows}",
                    flush=True,
                )
    if args.json:
        write_json(args.json, done, overwrite=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

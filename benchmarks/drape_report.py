"""The drape study's report: the text and table of docs/cloth_validation.md section 4 from the results of
benchmarks/cloth_drape.py (its JSON records), written by benchmarks/cloth_validation.py."""

from __future__ import annotations

import numpy as np

DRAPE_TEXT = (
    "The drape scene (`warpnet/scenes/drape.toml`: a 1 m square, rho_A = 0.2 kg/m^2, k_s = 2000 N/m, shear "
    "20 N/m, D = 2e-5 N m, dropped over a 0.3 m sphere on the ground, self-contact on) with its network replaced "
    "by benchmarks/cloth_drape.py: the scene's grid at n x n nodes; `irregular-S`, the grid's nodes jittered by up "
    "to 0.3 h (seed S, outline kept) and Delaunay-triangulated (the same node and triangle counts); "
    "`lattice-A`, a square lattice of the same spacing turned by A degrees inside the same outline. Each with the "
    "membrane per triangle (a = 0) and with its warp and weft energy on node-smoothed strains (the default, "
    'a = 1 - G / (2 sqrt(C11 C22)) = 0.995 for this law; docs/cloth_model.md, "Node-smoothed yarn strain"), a few '
    "with node strains alone (a = 1). Warp along x (0 degrees) unless the warp column says otherwise. The "
    "self-contact thickness is 0.85 h for every mesh (h = sqrt(2 A / triangles), the grid's spacing; the scene's "
    '`"auto"` rule, 0.85 x the median edge length, would give a Delaunay mesh one 11 % thicker). The substeps '
    "follow the scene's (400 per frame at n = 64, scaled with h) or, where a mesh's explicit limit is lower, half "
    "of `warpnet.critical_time_step`. The sheet runs the scene's 3 s (air damping 0.1 /s), then settles 3 s more "
    "with the air damping raised to 2 /s (a viscous damping does not move a static equilibrium); "
    "DC = (A_shadow - pi r^2) / (1 m^2 - pi r^2), r = 0.3 m, A_shadow the union of the projected triangles "
    "rasterized at 1 mm; folds = peaks (prominence >= 1 cm) of the shadow's outer radius over the azimuth; the yarn "
    "/ shear columns are the settled sheet's warp + weft and shear energies of the membrane's own law. At the end of "
    "the scene's own 3 s the sheet is not at rest (KE 6e-5-8e-4 J, its fastest node at 0.2-3.7 m/s, against "
    "4e-8-2e-6 J settled), so a coefficient taken then is a snapshot of a moving sheet."
)


DRAPE_FINDINGS = (
    "**Reading.** At the built-in drape's own resolution (n = 64) the node-smoothed membrane meets the 5 %: the "
    "four irregular seeds lie -4.0 %, -2.7 %, -2.6 % and +2.8 % from the grid, and hold 0.86-0.95 times the grid's "
    "yarn energy; the lattice turned by 30 degrees lies at -6.9 %. Per triangle (a = 0) the one seed run at n = 64 "
    "lies +13.1 % from its grid and holds 2.7 times its yarn energy. At lower resolutions, a mesh whose edges do "
    "not follow warp and weft drapes stiffer than the grid per triangle, "
    "and its settled sheet holds 3.5-14 times the grid's yarn (warp + weft) strain energy: membrane locking (the "
    "sphere cap below). With the node-smoothed yarn strain the irregular and turned meshes hold 1.0-1.7 times the "
    "grid's yarn energy at n >= 24, the turned lattice (the worst mesh per triangle, +25 % to +86 %) comes within "
    "-3 % to +8 % of the grid, and at n = 24 every mesh is within 5 % of the grid (against 1 of 3 per triangle). The "
    "5 % is not met at 32 and 48 nodes per side: the five irregular seeds lie -4 % to +14 % (n = 32) and +4 % to "
    "+20 % (n = 48) from the grid (means +6 % and +11 %; per triangle the two seeds run lay +5 % to +20 %), all "
    "above it at n = 48. That excess is not in the yarn energy (the irregular meshes' within 12 % of the "
    "grid's at n = 48) and its source is not identified by these runs. Part of it is the scatter of the measurement "
    "itself: the seeds spread among themselves by 19 % (n = 32), 15 % (n = 48) and 7 % (n = 64), and two "
    "yarn-aligned meshes "
    "that do not lock (the grid with the warp along x, the lattice turned by 30 degrees with the warp turned with "
    "it) differ by +2 % and +7 % per triangle and by +10 % and -4 % smoothed at n = 24 and 32. With the warp at "
    "30 degrees the grid is the mesh across the yarns: per triangle it holds 5-6 times the lattice's yarn energy yet "
    "drapes within 1-6 % of it, smoothed 1.5 times and 5-12 %, so at these resolutions the fold pattern moves the "
    "coefficient by as much as the locking does. Node strains alone (a = 1) do not change the picture "
    "(irregular-7 +8 % and +10 % at n = 24 and 48). At n = 16 (h = 6.7 cm, 4-5 elements per fold) no variant is "
    "within 5 %. The n = 128 drape (a GPU run) has not been made.\n\n"
    "**Drops off the axis.** One drop is one realisation of a fold pattern that a symmetric drop leaves to "
    "chance. The grid and irregular-7 dropped again 1-2 mm off the sphere's axis (three offsets, "
    "`--shift DX DY` [mm]; a drop on the axis rerun on the second machine gave the same coefficient to the last "
    "digit) spread by 1.6 % and 6.2 % (n = 32), 5.4 % and 17.5 % (n = 48), 8.9 % and 5.9 % (n = 64) over their four "
    "drops; at n = 64 the grid's drop on the axis is the highest of its four, 5.6 % above their mean. Averaged over "
    "four drops irregular-7 lies +9.7 %, +8.1 % and +5.1 % above the grid at n = 32, 48 and 64: the irregular "
    "meshes' excess at 32 and 48 nodes per side is a bias and not only the scatter, and it is about 5 % at the "
    "built-in resolution. Against the grid's mean over its drops the meshes dropped on the axis at n = 64 lie "
    "-1.7 % to +8.6 % (4 of 5 within 5 %; irregular-1 at +8.6 %). The bias is not the self-contact: with it off "
    "(`--contact off`, n = 32, the same four drops; docs/data/drape_off/) the sheets settle lower (the grid's mean "
    "DC 0.0696) and irregular-7's mean still lies +7.0 % above the grid's (spreads 6.4 % and 17.1 %). Nor is it the "
    "plate: on a free square a bend of 10 nodes per wavelength, along x or at 45 degrees, takes 0.94-0.97 of the "
    "continuum's energy on the grid and on an irregular mesh, the two within 3 % of each other and the irregular "
    "one the softer (tests/test_sheet.py), and quadratic shapes are exact on any mesh."
)


def _energies(r: dict) -> str:
    if "energy_yarns" not in r or not r.get("complete", True):
        return ""
    return f"{1e3 * r['energy_yarns']:.2f} / {1e3 * r['energy_shear']:.2f}"


def _shifted(r: dict) -> bool:
    return any(r.get("shift", (0.0, 0.0)))


def table_drape(results: list[dict], machine: str, command: str) -> list[str]:
    """The drape coefficients of ``results`` (benchmarks/cloth_drape.py) per resolution, warp direction and membrane
    smoothing a, against the grid's."""
    rows = [
        f"Measured on {machine} by `{command}`.",
        "",
        "| n | membrane a | network | warp [deg] | contact h [mm] | nodes | triangles | substeps | DC at 3 s "
        "| KE at 3 s [J] | DC settled | KE settled [J] | folds | yarn / shear energy [mJ] | DC / grid DC - 1 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary = []
    key = lambda r: (r["n"], r.get("smoothing") or 0.0, r.get("warp_angle", 0.0))  # noqa: E731
    for n, smooth, warp in sorted({key(r) for r in results}):
        group = [r for r in results if key(r) == (n, smooth, warp) and r["history"]]
        grid = [r for r in group if r["case"] == "grid" and r["contact"] == "h" and not _shifted(r)]
        g = grid[0]["history"][-1]["dc"] if grid else None
        order = lambda r: (r["case"] != "grid", r["contact"] != "h", r["case"], r.get("shift") or [0.0, 0.0])  # noqa: E731
        for r in sorted(group, key=order):
            h3 = min(r["history"], key=lambda e: abs(e["t"] - 3.0))
            last = r["history"][-1]
            rel = "" if g is None or r is grid[0] else f"{100 * (last['dc'] / g - 1):+.1f} %"
            cut = "" if r.get("complete", True) else f" (cut at {last['t']:.0f} s)"
            label = r["case"] + ("" if r["contact"] == "h" else ' (contact "auto")')
            label += f" dropped ({1e3 * r['shift'][0]:g}, {1e3 * r['shift'][1]:g}) mm off" if _shifted(r) else ""
            rows.append(
                f"| {n} | {smooth:.3g} | {label}{cut} | {warp:.0f} | {1e3 * r['contact_thickness']:.1f} | "
                f"{r['nodes']} | {r['triangles']} | {r['substeps']} | {h3['dc']:.4f} | {h3['ke']:.1e} | "
                f"{last['dc']:.4f} | {last['ke']:.1e} | {last['folds']} | {_energies(r)} | {rel} |"
            )
        done = [r for r in group if r["contact"] == "h" and r.get("complete", True)]
        others = [r for r in done if r["case"] != "grid" and not _shifted(r)]
        if g is not None and others:
            dev = [r["history"][-1]["dc"] / g - 1 for r in others]
            irr = [d for d, r in zip(dev, others, strict=True) if r["case"].startswith("irregular")]
            summary.append(
                f"- n = {n}, a = {smooth:.3g}, warp {warp:.0f} deg: grid DC {g:.4f}; the other meshes "
                f"{100 * min(dev):+.1f} % to {100 * max(dev):+.1f} % from it"
                + (f" (irregular seeds {100 * min(irr):+.1f} % to {100 * max(irr):+.1f} %)" if irr else "")
                + f"; within 5 %: {sum(abs(d) <= 0.05 for d in dev)} of {len(dev)}."
            )
        drops = {c: [r["history"][-1]["dc"] for r in done if r["case"] == c] for c in {r["case"] for r in done}}
        drops = {c: d for c, d in drops.items() if any(_shifted(r) for r in done if r["case"] == c)}
        ref = float(np.mean(drops["grid"])) if "grid" in drops else None
        for case, dcs in sorted(drops.items(), key=lambda kv: kv[0] != "grid"):
            mean = float(np.mean(dcs))
            summary.append(
                f"- n = {n}, a = {smooth:.3g}, warp {warp:.0f} deg, {case} dropped on and off the axis "
                f"({len(dcs)} drops): DC {min(dcs):.4f} to {max(dcs):.4f}, mean {mean:.4f}, spread "
                f"{100 * (max(dcs) - min(dcs)) / mean:.1f} % of it"
                + (f"; mean {100 * (mean / ref - 1):+.1f} % from the grid's" if ref and case != "grid" else "")
                + "."
            )
        if ref and others:
            dev = {r["case"]: r["history"][-1]["dc"] / ref - 1 for r in others}
            summary.append(
                f"- n = {n}, a = {smooth:.3g}, warp {warp:.0f} deg, the other meshes on the axis against the grid's "
                "mean over its drops: "
                + ", ".join(f"{c} {100 * d:+.1f} %" for c, d in sorted(dev.items()))
                + f"; within 5 %: {sum(abs(d) <= 0.05 for d in dev.values())} of {len(dev)}."
            )
    return rows + [""] + summary

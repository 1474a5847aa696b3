"""Validation of the cloth material's mapping (membrane triangles + plate bending) on grids at several angles and on
irregular Delaunay meshes; writes docs/cloth_validation.md.

Tables (every static case by warpnet.solve_static, float64 Newton):
  1. cantilever strips under their own weight, small deflection (tip ~2 % of L), against plate theory q L^4 / (8 D);
  2. large deflection (tip drop ~40 % of L) against a float64 elastica (tests/sheet_reference.py);
  3. uniaxial stretch, picture-frame shear and their isotropy (0 vs 45 degrees) against the membrane's closed forms,
     by imposed uniform strain and by a static tension test;
  4. the built-in drape scene from a grid and from irregular meshes and turned lattices of the same resolution:
     drape coefficients, from the results of benchmarks/cloth_drape.py (a GPU run: 64^2 and 128^2 take hours on a
     CPU).

    python benchmarks/cloth_validation.py --drape-json drape.json --drape-machine "..."   # -> docs/cloth_validation.md
    python benchmarks/cloth_validation.py --quick         # coarser meshes, no drape (a minute or two)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

wp.config.quiet = True
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402
import sheet_reference as ref  # noqa: E402
from drape_report import DRAPE_FINDINGS, DRAPE_TEXT, table_drape  # noqa: E402

import warpnet  # noqa: E402
from warpnet.core.equilibrium import residual_forces  # noqa: E402

L, W, RHO, KS = 0.2, 0.05, 0.2, 1e5  # strip [m], [m], [kg/m^2], nearly inextensible [N/m]
CLAMP = 0.02  # [m] of held sheet behind the clamp line x = 0


def strip_network(kind: str, angle: float, h: float, seed: int = 0):
    """(network, along-strip axis) of a strip [-CLAMP, L] x [0, W]: "grid" = warpnet's grid (quads split along a
    diagonal) with the strip along its first (0 deg) or second (90 deg) axis; "lattice" = a square lattice turned by
    ``angle`` (Delaunay); "irregular" = jittered random nodes (Delaunay)."""
    if kind == "grid":
        nl, nw = round((L + CLAMP) / h) + 1, round(W / h) + 1
        if angle == 0:
            return warpnet.cloth_grid(nl, nw, (L + CLAMP, W), origin=(-CLAMP, 0.0, 0.0)), 0
        return warpnet.cloth_grid(nw, nl, (W, L + CLAMP), origin=(0.0, -CLAMP, 0.0)), 1
    mesh_kind = "grid" if kind == "lattice" else "irregular"
    return ref.strip_mesh(L, W, CLAMP, h, mesh_kind, angle_deg=angle, seed=seed), 0


def cantilever(net, axis: int, D: float, load_steps: int = 1):
    """(tip drop [m], tip reach [m], seconds): mean over the nodes of the free end."""
    mat = warpnet.ClothMaterial(RHO, KS, D)
    along = net.positions[:, axis]
    model = net.model(mat, "cpu", pinned=np.flatnonzero(along <= 1e-9), gravity=(0.0, 0.0, -ref.G))
    t0 = time.perf_counter()
    state = warpnet.solve_static(model, load_steps=load_steps, max_iterations=400)
    dt = time.perf_counter() - t0
    x = state.positions.numpy().astype(np.float64)
    tip = np.abs(along - L) < 1e-9
    return -float(np.mean(x[tip, 2])), float(np.mean(x[tip, axis])), dt, model.node_count


def table_small(hs) -> list[str]:
    D = RHO * ref.G * L**3 / (8 * 0.02)  # q L^4 / (8 D) = 2 % of L
    w_ref = RHO * ref.G * L**4 / (8 * D)
    rows = ["| mesh | h [mm] | nodes | tip deflection [mm] | / q L^4 (8 D) | solve [s] |", "|---|---|---|---|---|---|"]
    cases = [
        ("grid", 0, "grid 0 deg (warpnet grid, split quads)"),
        ("grid", 90, "grid 90 deg"),
        ("lattice", 30, "square lattice at 30 deg"),
        ("lattice", 45, "square lattice at 45 deg"),
        ("irregular", 0, "irregular Delaunay"),
    ]
    for kind, angle, label in cases:
        for h in hs:
            net, axis = strip_network(kind, angle, h)
            w, _, dt, n = cantilever(net, axis, D)
            rows.append(f"| {label} | {1e3 * h:.2f} | {n} | {1e3 * w:.4f} | {w / w_ref:.4f} | {dt:.1f} |")
            print(rows[-1], flush=True)
    return rows


def table_large(hs) -> list[str]:
    alpha = 3.2  # q L^3 / D: tip drop ~40 % of L
    D = RHO * ref.G * L**3 / alpha
    reach, drop = ref.elastica_tip(alpha)
    rows = [
        f"Elastica (float64 shooting, q L^3 / D = {alpha}): tip drop {drop:.5f} L, reach {reach:.5f} L "
        f"(small-deflection theory would give a drop of {alpha / 8:.3f} L).",
        "",
        "| mesh | h [mm] | nodes | tip drop / L | / elastica | reach / L | / elastica | solve [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for kind, angle, label in (
        ("grid", 0, "grid 0 deg"),
        ("lattice", 45, "square lattice at 45 deg"),
        ("irregular", 0, "irregular Delaunay"),
    ):
        for h in hs:
            net, axis = strip_network(kind, angle, h)
            w, r, dt, n = cantilever(net, axis, D, load_steps=8)
            rows.append(
                f"| {label} | {1e3 * h:.2f} | {n} | {w / L:.5f} | {w / L / drop:.4f} | {r / L:.5f} | "
                f"{r / L / reach:.4f} | {dt:.1f} |"
            )
            print(rows[-1], flush=True)
    return rows


def patch(kind: str, n: int = 11, a: float = 0.1):
    """A square a x a sheet: warpnet grid (n x n) or an irregular Delaunay mesh of about n^2 nodes."""
    if kind == "grid":
        return warpnet.cloth_grid(n, n, (a, a))
    pts = ref.strip_points(a, a, 0.0, a / (n - 1), "irregular", seed=3)
    pts = pts[pts[:, 0] >= -1e-12]
    x, tri = ref.delaunay(np.unique(np.round(pts, 12), axis=0))
    return warpnet.from_mesh((x, tri), reorder=False, weld=False)


def boundary_reaction(model, x, nodes) -> np.ndarray:
    """Sum of the internal forces on ``nodes`` [N] at positions x: minus the load that holds them there."""
    f = residual_forces(model, x) - residual_forces(model, model.initial_positions)
    return f[nodes].sum(axis=0)


def imposed(net, mat, grad: np.ndarray):
    """Internal forces under the uniform deformation x = X + grad X (in the plane) and the model."""
    model = net.model(mat, "cpu")
    x0 = net.positions
    x = x0.copy()
    x[:, :2] = x0[:, :2] + x0[:, :2] @ grad.T
    return model, x


def table_membrane() -> list[str]:
    a, eps, nu = 0.1, 1e-5, 0.3
    rows = ["| mesh | test | measured | closed form | ratio |", "|---|---|---|---|---|"]
    iso = warpnet.ClothMaterial(RHO, KS, 1e-5, poisson=nu)  # shear k_s / (2 (1 + nu))
    g_ref = KS / (2 * (1 + nu))
    for kind in ("grid", "irregular"):
        net = patch(kind)
        model = net.model(iso, "cpu")
        membrane, plate = model.terms
        x0 = net.positions
        area = net.total_area
        for angle in (0.0, 30.0, 45.0):
            c, s = math.cos(math.radians(angle)), math.sin(math.radians(angle))
            rot = np.array([[c, -s], [s, c]])
            # uniaxial stress along `angle`: strain (eps, -nu eps) there; energy 1/2 k_s eps^2 per unit area
            _, x = imposed(net, iso, rot @ np.diag([eps, -nu * eps]) @ rot.T)
            k = 2.0 * membrane.energy_np(x) / (area * eps**2)
            rows.append(
                f"| {kind} | stretch stiffness at {angle:.0f} deg (energy of uniaxial stress) [N/m] | "
                f"{k:.2f} | {KS:.2f} (k_s) | {k / KS:.6f} |"
            )
            # cylindrical bending along `angle`: curvature kappa, energy 1/2 D kappa^2 per unit area
            kap = 1e-3
            xb = x0.copy()
            xb[:, 2] = 0.5 * kap * (x0[:, :2] @ np.array([c, s])) ** 2
            kb = 2.0 * plate.energy_np(xb) / (area * kap**2)
            rows.append(
                f"| {kind} | bending stiffness at {angle:.0f} deg (energy of a cylinder) [N m] | {kb:.4e} | "
                f"{1e-5:.4e} (D) | {kb / 1e-5:.6f} |"
            )
        # picture frame: pure shear gamma; the shear force per unit length on the right side
        gam = 1e-5
        _, x = imposed(net, iso, np.array([[0.0, 0.5 * gam], [0.5 * gam, 0.0]]))
        f = residual_forces(model, x)
        right = np.flatnonzero(x0[:, 0] > 0.5 * a + 1e-9)
        tau = -f[right].sum(axis=0)[1] / a
        rows.append(
            f"| {kind} | picture-frame shear: force per length / gamma [N/m] | {tau / gam:.2f} | "
            f"{g_ref:.2f} (G t) | {tau / gam / g_ref:.6f} |"
        )
        # a static tension test: left side held, a force F on the right side, Poisson 0
        mat0 = warpnet.ClothMaterial(RHO, KS, 1e-5)
        left, right = np.flatnonzero(x0[:, 0] < 1e-9), np.flatnonzero(x0[:, 0] > a - 1e-9)
        force = np.zeros_like(x0)
        F = 1e-3 * KS * a  # strain 1e-3
        force[right, 0] = F * _edge_lumps(x0[right, 1])
        st = warpnet.solve_static(net.model(mat0, "cpu", pinned=left, node_forces=force))
        strain = float(np.mean(st.positions.numpy().astype(np.float64)[right, 0] - a)) / a
        rows.append(
            f"| {kind} | static tension (solve_static, nu = 0): F / (W strain) [N/m] | {F / a / strain:.1f} "
            f"| {KS:.1f} (k_s) | {F / a / strain / KS:.5f} |"
        )
        print("\n".join(rows[-9:]), flush=True)
    return rows


def _boundary_mask(net) -> np.ndarray:
    x = net.positions
    lo, hi = x.min(axis=0), x.max(axis=0)
    tol = 1e-9
    return (
        (np.abs(x[:, 0] - lo[0]) < tol)
        | (np.abs(x[:, 0] - hi[0]) < tol)
        | (np.abs(x[:, 1] - lo[1]) < tol)
        | (np.abs(x[:, 1] - hi[1]) < tol)
    )


def _edge_lumps(y: np.ndarray) -> np.ndarray:
    """Tributary lengths (fractions of the side) of the nodes of a straight side at coordinates y."""
    order = np.argsort(y)
    ys = y[order]
    w = np.zeros(len(y))
    seg = np.diff(ys)
    w[order[:-1]] += 0.5 * seg
    w[order[1:]] += 0.5 * seg
    return w / w.sum()


CAP_TEXT = (
    "A sheet that drapes over a sphere must take Gaussian curvature in its plane. A woven cloth does it by shear "
    "(here G = k_s / 100): warp and weft keep their lengths and the yarn net turns (a Chebyshev net). On a curved "
    "shape the flat facets' warp and weft strains pick up the chord errors of their edges; on the grid, whose edges "
    "lie along warp and weft, they are the strains of those edges and the net relieves them edge by edge, while on a "
    "mesh whose edges do not follow the yarns each facet mixes its three edges and the strains cannot all be "
    "relieved: per triangle, the sheet stretches its yarns instead of shearing (membrane locking, two stiff "
    "constraints per triangle, about four per node against three degrees of freedom). The static case below "
    "isolates it: a 0.2 m square of the drape's membrane (k_s = 2000 N/m, G = 20 N/m) with its heights set on a "
    "sphere of R = 1 m and its in-plane positions free; the least membrane energy against the fishnet energy "
    "G a^6 / (288 R^4) (yarns inextensible, all the curvature taken by shear), per triangle (a = 0) and with the "
    'warp and weft energy on node-smoothed strains (the default; docs/cloth_model.md, "Node-smoothed yarn strain"). '
    "Per triangle every mesh converges slowly towards the same energy, the aligned grid from closest; smoothed, "
    "every mesh is at that energy already at 10 cells per side, and the meshes agree within 1.2 %."
)


def table_cap(ns=(11, 21, 41), variants=(("per triangle", 0.0), ("smoothed", "auto"))) -> list[str]:
    """A 0.2 m square of the drape's material laid on a sphere of radius 1 m (heights z = r^2 / (2 R) imposed), its
    in-plane positions free: the least membrane energy (float64 L-BFGS) over the fishnet energy G a^6 / (288 R^4)
    (warp and weft inextensible, all the Gaussian curvature taken by the shear gamma = x y / R^2), for each
    (label, membrane smoothing) of ``variants``."""
    from scipy.optimize import minimize

    a, radius, ks, g = 0.2, 1.0, 2000.0, 20.0
    e_fish = g * a**6 / (288 * radius**4)
    found = {}
    for kind in ("grid", "irregular", "lattice 30 deg"):
        for n in ns:
            h = a / (n - 1)
            if kind == "grid":
                net = warpnet.cloth_grid(n, n, (a, a))
                x0, tri = net.positions.copy(), warpnet.cloth.mesh.triangles(net.faces, net.node_count)
            else:
                pts = (
                    ref.strip_points(a, a, 0.0, h, "irregular", seed=3)
                    if kind == "irregular"
                    else ref.strip_points(a, a, 0.0, h, "grid", angle_deg=30.0)
                )
                x0, tri = ref.delaunay(np.unique(np.round(pts, 12), axis=0))
            x0[:, :2] -= a / 2
            z = (x0[:, 0] ** 2 + x0[:, 1] ** 2) / (2 * radius)
            for label, smoothing in variants:
                mem = warpnet.Membrane(x0, tri, (ks, 0.0, ks, g), (1.0, 0.0, 0.0), smoothing=smoothing)

                def energy(p, mem=mem, z=z):
                    x = np.column_stack([p.reshape(-1, 2), z])
                    return mem.energy_np(x), -mem.forces_np(x)[:, :2].ravel()

                p0 = (x0[:, :2] - x0[:, :2] ** 3 / (6 * radius**2)).ravel()  # the fishnet's map at leading order
                g0 = np.linalg.norm(energy(p0)[1])
                opts = dict(maxiter=20000, maxcor=50, gtol=1e-12 * g0, ftol=1e-15)
                res = minimize(energy, p0, jac=True, method="L-BFGS-B", options=opts)
                found[kind, n, label] = (res.fun / e_fish, mem.smoothing)
                print(kind, n, label, found[kind, n, label], flush=True)
    head = "| mesh | nodes per side |" + "".join(
        f" {lab} (a = {found['grid', ns[0], lab][1]:.3g}): E / E_fishnet | / the grid's |" for lab, _ in variants
    )
    rows = [head, "|---|---|" + "---|---|" * len(variants)]
    for kind in ("grid", "irregular", "lattice 30 deg"):
        for n in ns:
            cells = [(found[kind, n, lab][0], found["grid", n, lab][0]) for lab, _ in variants]
            rows.append(f"| {kind} | {n} |" + "".join(f" {e:.4f} | {e / eg:.4f} |" for e, eg in cells))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="coarser meshes, no drape")
    ap.add_argument("--drape-json", nargs="+", default=None, help="results of benchmarks/cloth_drape.py (table 4)")
    ap.add_argument("--drape-machine", default="?", help="the machine that gave --drape-json")
    ap.add_argument("--drape-command", default="python benchmarks/cloth_drape.py", help="the command that did")
    ap.add_argument("--out", default=str(ROOT / "docs" / "cloth_validation.md"))
    ap.add_argument(
        "--drape-only", action="store_true", help="rewrite table 4 only, keeping tables 1-3 of the existing --out"
    )
    args = ap.parse_args(argv)
    if args.drape_only and not args.drape_json:
        ap.error("--drape-only needs --drape-json")
    t_start = time.perf_counter()
    sections = _drape_only_head(args.out) if args.drape_only else static_sections(args.quick)
    if args.drape_json and not args.quick:
        results = []
        for path in args.drape_json:
            with open(path) as fh:
                results += json.load(fh)
        sections += [
            "## 4. Drape coefficient: the built-in drape from a grid and from other meshes of the same resolution",
            "",
            DRAPE_TEXT,
            "",
            *table_drape(results, args.drape_machine, args.drape_command),
            "",
            DRAPE_FINDINGS,
            "",
            "### Why the meshes differ: the membrane on a doubly curved shape",
            "",
            CAP_TEXT,
            "",
            *table_cap(),
            "",
        ]
    if not args.drape_only:
        sections += [f"Total run time of tables 1-3 {time.perf_counter() - t_start:.0f} s."]
    tmp = args.out + ".tmp"
    with open(tmp, "w") as fh:
        fh.write("\n".join(sections) + "\n")
    os.replace(tmp, args.out)
    print(f"wrote {args.out}")
    return 0


def _drape_only_head(path: str) -> list[str]:
    """Tables 1-3 of an existing output with their run-time line, without its table 4."""
    with open(path) as fh:
        lines = fh.read().splitlines()
    cut = next((i for i, line in enumerate(lines) if line.startswith("## 4.")), len(lines))
    total = [line for line in lines if line.startswith("Total run time")]
    head = [line for line in lines[:cut] if not line.startswith("Total run time")]
    while head and not head[-1]:
        head.pop()
    return head + [""] + total[-1:] + [""]


def static_sections(quick: bool) -> list[str]:
    """Tables 1-3 (the statics), as Markdown lines."""
    hs = (L / 10, L / 20) if quick else (L / 10, L / 20, L / 40)
    info = common.machine_info(wp.get_device("cpu"))
    return [
        "# Cloth material validation",
        "",
        "Written by `python benchmarks/cloth_validation.py` (the mapping: [cloth_model.md](cloth_model.md)). Machine: "
        f"{info.get('cpu', 'CPU')} (2 cores shared with other jobs: the solve and run times are indicative only); "
        f"float64 statics by `warpnet.solve_static`. Strips {L} m x {W} m, "
        f"rho_A = {RHO} kg/m^2, k_s = {KS:g} N/m (nearly inextensible), Poisson 0, clamped along x = 0 by holding "
        f"the sheet behind it ({CLAMP} m).",
        "",
        "## 1. Cantilever strips, small deflection (tip about 2 % of L), against q L^4 / (8 D)",
        "",
        *table_small(hs),
        "",
        "## 2. Large deflection against the elastica",
        "",
        *table_large(hs[1:2]),
        "",
        "## 3. Membrane: stretch, shear, isotropy",
        "",
        "Imposed uniform states on a 0.1 m square (isotropic, Poisson 0.3, shear k_s / (2 (1 + nu)), D = 1e-5 N m):"
        " the stiffness along 0, 30 and 45 degrees from the float64 energy of a uniaxial stress (strain 1e-5) and of a"
        " cylindrical bend (curvature 1e-3 /m); the picture-frame shear from the forces on the right half"
        " (`warpnet.core.equilibrium.residual_forces`); the static tension test holds the left side and pulls the right"
        " one by a force F (strain 1e-3, Poisson 0) with `solve_static` (Green strain and the first Piola stress give"
        " F / (W strain) = k_s (1 + 3 strain / 2) at first order: the 1.0015 is the law, not an error).",
        "",
        *table_membrane(),
        "",
    ]


if __name__ == "__main__":
    raise SystemExit(main())

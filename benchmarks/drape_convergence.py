"""The built-in scenes' drape against the mesh size: which resolution is within 5 % of converged.

Each case is a built-in scene (``drape``: the 1 m sheet over a 0.3 m sphere; ``hanging-cloth``, ``curtain``) at
n x n nodes, run for the scene's duration by the implicit integrator (backward Euler, ``--steps`` steps a 1/30 s
frame, CG tolerance ``--tol``), or with ``--integrator explicit`` by symplectic Euler at half the sheet's explicit
limit. Recorded per size: the mesh size h, h over the fabric's bending length c = (D / (rho_A g))^(1/3) of its
softer yarn direction, and for the drape its coefficient (``drape_common.drape_coefficient``: the convex hull of the
nodes; 1 flat, 0 hanging straight down), for the others the lowest node's height z and the RMS distance of the sheet,
interpolated to the coarsest grid's nodes, from the finest run's. The change between successive sizes says where the
result has converged; ``--drops K`` repeats each size with the nodes lifted by up to ``NOISE`` (K - 1 seeds), which
shows the spread of a chaotic drape's coefficient at one size (a fold falls one way or the other).

    python benchmarks/drape_convergence.py --device cuda:0 --integrator explicit --sizes 64 128 256 --drops 3 \
        --json o.json                                                                                  # GPU
    python benchmarks/drape_convergence.py --sizes 8 12 --duration 0.1 --json o.json                      # seconds
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
from drape_common import drape_coefficient  # noqa: E402

from warpnet.cloth.refine import bending_length  # noqa: E402
from warpnet.io.files import write_text  # noqa: E402
from warpnet.scenes import builtin_scene  # noqa: E402

NOISE = 1e-4
"""[m], the largest initial lift of a node in a perturbed drop (drop 0 is the scene's flat sheet)."""


def run(scene: str, n: int, args, drop: int = 0) -> dict:
    """One scene at n x n, drop ``drop``: its final positions' measures (module docstring) and the run's cost."""
    over = {"network.nx": n, "network.ny": n}
    if args.self_contact == "off":
        over["self_contact.enabled"] = False
    if args.duration is not None:
        over["run.duration"] = args.duration
    if args.integrator == "implicit":
        over.update({"integrator.kind": "implicit", "integrator.substeps": args.steps, "integrator.tol": args.tol})
    else:
        over.update({"integrator.kind": "explicit", "integrator.dt": "auto"})
    sc = builtin_scene(scene, over)
    t0 = time.perf_counter()
    model, solver, sim = sc.build(args.device)
    build_s = time.perf_counter() - t0
    frames = round(sc.run["duration"] * sc.run["fps"])
    if drop:  # each node lifted by up to NOISE: the same sheet, folds free to fall otherwise
        x0 = sim.state.positions.numpy()
        x0[:, 2] += np.random.default_rng(drop).uniform(0.0, NOISE, len(x0)).astype(x0.dtype)
        sim.state.positions.assign(x0)
    t0 = time.perf_counter()
    sim.run(frames)
    wp.synchronize_device(model.device)
    run_s = time.perf_counter() - t0
    x = sim.state.positions.numpy().astype(np.float64)
    width = float(sc.network["size"][0])
    h = width / (n - 1)
    r = dict(
        scene=scene,
        self_contact=args.self_contact,
        drop=drop,
        n=n,
        nodes=model.node_count,
        h_mm=1e3 * h,
        h_over_c=h / bending_length(sc.material),
    )
    r.update(integrator=args.integrator, substeps_per_frame=sim.substeps, frames=frames, build_s=build_s, run_s=run_s)
    r.update(finite=bool(np.isfinite(x).all()), z_min=float(x[:, 2].min()))
    if scene == "drape":
        r["drape_coefficient"] = drape_coefficient(x)
    if hasattr(solver, "cg_stats"):
        r["cg"] = solver.cg_stats()
    r["_grid"] = x.reshape(n, n, 3)
    return r


def on_grid(x: np.ndarray, m: int) -> np.ndarray:
    """Positions of an (n, n, 3) grid bilinearly interpolated at the nodes of an m x m grid of the same sheet."""
    n = x.shape[0]
    t = np.linspace(0.0, n - 1.0, m)
    i0 = np.minimum(np.floor(t).astype(int), n - 2)
    w = (t - i0)[:, None]
    rows = x[i0] * (1 - w[:, :, None]) + x[i0 + 1] * w[:, :, None]  # (m, n, 3)
    cols = rows[:, i0] * (1 - w.T[:, :, None]) + rows[:, i0 + 1] * w.T[:, :, None]
    return cols


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--scenes", nargs="*", default=["drape"], choices=["drape", "hanging-cloth", "curtain"])
    p.add_argument("--sizes", type=int, nargs="*", default=[32, 48, 64])
    p.add_argument("--integrator", default="implicit", choices=["implicit", "explicit"])
    p.add_argument("--steps", type=int, default=10, help="implicit steps a 1/30 s frame")
    p.add_argument("--tol", type=float, default=1e-2, help="implicit CG tolerance")
    p.add_argument("--self-contact", default="scene", choices=["scene", "off"], help="off: without self-contact")
    p.add_argument("--drops", type=int, default=1, help="drops per size: 0 flat, then perturbed (NOISE)")
    p.add_argument("--duration", type=float, default=None, help="seconds simulated (default: the scene's)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    doc = dict(machine=common.machine_info(args.device), source=common.source_info(), argv=sys.argv[1:], rows=[])
    for scene in args.scenes:
        rows = []
        for n, drop in ((n, k) for n in sorted(args.sizes) for k in range(args.drops)):
            r = run(scene, n, args, drop)
            rows.append(r)
            dc = f" DC {r['drape_coefficient']:.4f}" if "drape_coefficient" in r else ""
            print(
                f"{scene:13s} {n:4d}^2 drop {drop} h {r['h_mm']:5.2f} mm h/c {r['h_over_c']:.3f}{dc} "
                f"z_min {r['z_min']:.4f} m build {r['build_s']:.1f} s run {r['run_s']:.1f} s",
                flush=True,
            )
            coarse, fine = rows[0]["_grid"].shape[0], r["_grid"]
            for q in rows:  # against the latest (finest so far) run
                q["rms_vs_finest_mm"] = 1e3 * float(
                    np.sqrt(np.mean(np.sum((on_grid(q["_grid"], coarse) - on_grid(fine, coarse)) ** 2, axis=-1)))
                )
            doc["rows"] = [{k: v for k, v in q.items() if k != "_grid"} for q in doc["rows"] if q["scene"] != scene]
            doc["rows"] += [{k: v for k, v in q.items() if k != "_grid"} for q in rows]
            if args.json:  # after every run: a long study keeps what it has done
                write_text(args.json, json.dumps(doc, indent=1), overwrite=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

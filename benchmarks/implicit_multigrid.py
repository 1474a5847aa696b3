"""Which preconditioner keeps the implicit step's CG iterations flat as the sheet is refined: smoothed-aggregation
multigrid with the rigid modes, measured with PyAMG on the step's own matrix.

The implicit step (``warpnet.integrators.ImplicitSolver``) solves A dV = r, A = m (1 + alpha h) + h D + h^2 K, by
block-Jacobi CG, whose iterations grow with the resolution (``implicit_spectrum.py``: the slow modes are the
membrane's nearly inextensible motions at every wavelength). This study takes A at a state of the built-in drape in
motion (no self-contact), recovers it as a sparse matrix from matrix-free products (a distance colouring of the grid:
``--colours`` squared times 3 products, checked against a product with a random vector) and counts the iterations of
preconditioned CG (PyAMG's, on a random right-hand side) to a relative residual of 1e-2 (the solver's default) and
1e-5, with:

* block Jacobi (what the solver uses);
* one V-cycle of smoothed aggregation (PyAMG ``smoothed_aggregation_solver`` on the 3 x 3 block matrix): the first
  level's aggregates ``--aggregate`` x ``--aggregate`` grid cells of nodes, coarser ones PyAMG's standard
  aggregation; the near-null space either the three translations or translations and the three infinitesimal
  rotations about the sheet's centre (the rigid modes, which carry bending without stretching); the prolongation
  smoothed by one damped Jacobi step; smoothers ``NU`` damped block-Jacobi sweeps each side (the GPU's kind) or one
  symmetric block Gauss-Seidel sweep (the best case, serial).

It tells whether a multigrid preconditioner would make the step's cost independent of the mesh, before one is
written for the device. docs/integrators.md gives the measured table.

    python benchmarks/implicit_multigrid.py --sizes 24 32 48 64 96 --json out.json      # pip install pyamg
    python benchmarks/implicit_multigrid.py --sizes 6 --frames 1 --json out.json         # seconds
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
from implicit_spectrum import drape_in_motion  # noqa: E402

from warpnet.io.files import write_text  # noqa: E402


def grid_indices(model) -> np.ndarray:
    """(i, j) of every node of a grid sheet, from its rest positions (any node order)."""
    x0 = np.asarray(model.initial_positions, dtype=np.float64)
    d = x0 - x0.min(axis=0)
    h = np.sort(np.linalg.norm(np.diff(x0[np.argsort(d[:, 0] + 1e3 * d[:, 1])], axis=0), axis=1))
    h = h[h > 1e-9][0]
    return np.rint(d[:, :2] / h).astype(np.int64)


def probe(apply, ij: np.ndarray, device, k: int):
    """The sparse (3n, 3n) matrix of ``apply`` from 3 k^2 products: nodes of one colour are k grid cells apart,
    each row's entry of a product belongs to the colour's nearest node (A's reach must stay below k / 2 cells)."""
    import scipy.sparse as sp

    n = len(ij)
    at = {tuple(p): q for q, p in enumerate(ij)}
    x = wp.zeros(n, dtype=wp.vec3, device=device)
    out = wp.zeros(n, dtype=wp.vec3, device=device)
    rows, cols, vals = [], [], []
    for ci in range(k):
        for cj in range(k):
            members = np.flatnonzero((ij[:, 0] % k == ci) & (ij[:, 1] % k == cj))
            si = np.rint((ij[:, 0] - ci) / k).astype(np.int64) * k + ci
            sj = np.rint((ij[:, 1] - cj) / k).astype(np.int64) * k + cj
            owner = np.array([at.get((a, b), -1) for a, b in zip(si, sj, strict=True)])
            for c in range(3):
                e = np.zeros((n, 3), dtype=np.float32)
                e[members, c] = 1.0
                x.assign(e)
                apply(x, out)
                col = out.numpy().astype(np.float64)
                for r in range(3):
                    nz = (owner >= 0) & (col[:, r] != 0.0)
                    rows.append(3 * np.flatnonzero(nz) + r)
                    cols.append(3 * owner[nz] + c)
                    vals.append(col[nz, r])
    rows, cols, vals = (np.concatenate(a) for a in (rows, cols, vals))
    return sp.csr_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n))


def study(n: int, frames: int, steps: int, aggregate: int, smoothing: tuple, colours: int) -> dict:
    """The iteration counts of the module docstring on the n x n drape after ``frames`` frames."""
    import pyamg
    import scipy.sparse as sp

    model, sim, apply, _, _ = drape_in_motion(n, frames, steps)
    ij = grid_indices(model)
    t0 = time.perf_counter()
    a = probe(apply, ij, model.device, colours)
    probe_s = time.perf_counter() - t0
    free = np.flatnonzero(model.node_inv_mass.numpy() > 0.0)
    dof = (3 * free[:, None] + np.arange(3)[None, :]).reshape(-1)
    rng = np.random.default_rng(0)
    v = np.zeros((model.node_count, 3), dtype=np.float32)
    v[free] = rng.standard_normal((len(free), 3))
    xv, ov = wp.array(v, dtype=wp.vec3), wp.zeros(model.node_count, dtype=wp.vec3)
    apply(xv, ov)
    ref = ov.numpy()[free].reshape(-1).astype(np.float64)
    a = a[dof][:, dof].tocsr()
    probe_err = float(np.abs(a @ v[free].reshape(-1).astype(np.float64) - ref).max() / np.abs(ref).max())
    asym = float(abs(a - a.T).max() / abs(a).max())
    a = (0.5 * (a + a.T)).tocsr()
    xc = sim.state.positions.numpy()[free].astype(np.float64)
    xc -= xc.mean(axis=0)
    rigid = np.zeros((len(dof), 6))
    for k in range(3):
        rigid[k::3, k] = 1.0
        rigid[:, 3 + k] = np.cross(np.eye(3)[k][None, :], xc).reshape(-1)
    b = rng.standard_normal(len(dof))
    blocks = [np.linalg.inv(a[3 * i : 3 * i + 3, 3 * i : 3 * i + 3].toarray()) for i in range(len(free))]
    jacobi = sp.block_diag(blocks).tocsr()
    cell = ij[free] // aggregate
    _, agg = np.unique(cell[:, 0] * (n + 1) + cell[:, 1], return_inverse=True)
    agg_op = sp.csr_matrix((np.ones(len(free)), (np.arange(len(free)), agg)))

    def iterations(m, tol: float) -> int:
        count = []
        pyamg.krylov.cg(a, b, tol=tol, M=m, maxiter=5000, callback=lambda _x: count.append(1))
        return len(count)

    out = dict(n=n, frames=frames, steps_per_frame=steps, unknowns=len(dof), nnz_per_row=a.nnz / len(dof))
    out.update(probe_s=probe_s, probe_error=probe_err, asymmetry=asym, aggregate=aggregate, configs=[])
    out["configs"].append(dict(name="block Jacobi", tol_1e2=iterations(jacobi, 1e-2), tol_1e5=iterations(jacobi, 1e-5)))
    smoothers = [(f"{nu} block-Jacobi sweeps", ("block_jacobi", {"omega": 0.6, "iterations": nu})) for nu in smoothing]
    smoothers.append(("symmetric block Gauss-Seidel", ("block_gauss_seidel", {"sweep": "symmetric"})))
    for modes, near_null in (("translations", rigid[:, :3]), ("rigid modes", rigid)):
        for label, smoother in smoothers:
            if modes == "translations" and "Gauss" in label:
                continue
            t0 = time.perf_counter()
            ml = pyamg.smoothed_aggregation_solver(
                a.tobsr(blocksize=(3, 3)),
                B=near_null,
                aggregate=[("predefined", {"AggOp": agg_op}), "standard"],
                strength=("symmetric", {"theta": 0.1}),
                smooth=("jacobi", {"omega": 4.0 / 3.0}),
                presmoother=smoother,
                postsmoother=smoother,
                max_coarse=300,
            )
            setup_s = time.perf_counter() - t0
            m = ml.aspreconditioner(cycle="V")
            row = dict(
                name=f"SA, {modes}, {label}", levels=len(ml.levels), operator_complexity=ml.operator_complexity()
            )
            row.update(setup_s=setup_s, tol_1e2=iterations(m, 1e-2), tol_1e5=iterations(m, 1e-5))
            out["configs"].append(row)
    return out


def table(results: list) -> str:
    """Iterations at 1e-2 (1e-5) per configuration and size, as a markdown table."""
    names = [c["name"] for c in results[0]["configs"]]
    head = "| preconditioner | " + " | ".join(f"{r['n']}^2 ({r['unknowns']})" for r in results) + " | complexity |"
    lines = [head, "| --- |" + " ---: |" * (len(results) + 1)]
    for k, name in enumerate(names):
        cells = [f"{r['configs'][k]['tol_1e2']} ({r['configs'][k]['tol_1e5']})" for r in results]
        oc = results[-1]["configs"][k].get("operator_complexity", 1.0)  # block Jacobi: the matrix alone
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {oc:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="*", default=[24, 32, 48, 64])
    p.add_argument("--frames", type=int, default=24, help="frames of the drape before the system is taken")
    p.add_argument("--steps", type=int, default=5, help="implicit steps a 1/30 s frame")
    p.add_argument("--aggregate", type=int, default=3, help="grid cells per side of a first-level aggregate")
    p.add_argument("--smoothing", type=int, nargs="*", default=[1, 2], help="block-Jacobi sweeps each side")
    p.add_argument("--colours", type=int, default=11, help="grid distance between nodes probed together")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    try:
        import pyamg  # noqa: F401
    except ImportError:
        print("implicit_multigrid: needs PyAMG (pip install pyamg)")
        return 0
    wp.config.quiet = True
    doc = dict(machine=common.machine_info("cpu"), source=common.source_info(), argv=sys.argv[1:], results=[])
    for n in args.sizes:
        doc["results"].append(study(n, args.frames, args.steps, args.aggregate, tuple(args.smoothing), args.colours))
        r = doc["results"][-1]
        print(f"{n}^2: " + ", ".join(f"{c['name']}: {c['tol_1e2']} ({c['tol_1e5']})" for c in r["configs"]), flush=True)
        if args.json:
            write_text(args.json, json.dumps(doc, indent=1), overwrite=True)
    print(table(doc["results"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())

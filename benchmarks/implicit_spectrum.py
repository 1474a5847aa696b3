"""Why the implicit step's CG needs many iterations: the spectrum of its preconditioned system on the drape.

The implicit step (``warpnet.integrators.ImplicitSolver``) solves A dV = r with A = m (1 + alpha h) + h D + h^2 K by
block-Jacobi CG, whose iteration count grows like the square root of the condition number of B^-1 A (B: A's 3 x 3
node blocks). This study assembles A densely (one product per unknown: small sheets only) at a state of the
built-in drape in motion and prints the condition number, and the spread of the spectrum, of:

* block Jacobi (what the solver uses);
* two-level additive Schwarz, M^-1 = B^-1 + P (P^T A P)^-1 P^T, with P the trilinear interpolation from a coarse
  grid of cells over the rest positions (about ``--coarse`` coarse nodes), of translations alone and of
  translations plus the coarse nodes' infinitesimal rotations (the near-null space of elasticity);
* the symmetric two-grid cycle of the same coarse spaces (``--smoothing NU``: NU damped block-Jacobi steps, omega =
  1 / lambda_max(B^-1 A), before and after an exact coarse correction): one preconditioner application of a
  multigrid V-cycle with a direct solve below, which costs 2 NU products with A (the first pre-smoothing step is
  free) besides CG's own;
* overlapping additive Schwarz on every node's 1-ring and 2-ring patch (exact patch inverses of A).

It answers which preconditioner would cut the iterations: a coarse space helps only if the small eigenvalues
belong to smooth modes. docs/integrators.md gives the measured table.

    python benchmarks/implicit_spectrum.py --n 24 --frames 20 --coarse 16 36 64 --smoothing 1 2 --json out.json
"""

from __future__ import annotations

import argparse
import json
import platform

import numpy as np
import warp as wp


def trilinear(x0: np.ndarray, target: int) -> np.ndarray:
    """Interpolation weights (n, coarse) from the corners of cubic cells over ``x0`` (n, 3), about ``target``
    corners of non-zero weight, by bisection on the cell size."""
    lo_x = x0.min(axis=0)
    extent = float(np.max(x0.max(axis=0) - lo_x)) or 1.0
    corners = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)])
    lo, hi = extent / (2.0 * np.sqrt(len(x0)) + 1.0), extent * 1.0001
    for _ in range(40):
        size = np.sqrt(lo * hi)
        u = (x0 - lo_x) / size
        cell = np.floor(u).astype(np.int64)
        t = u - cell
        w = np.ones((len(x0), 8))
        for q, corner in enumerate(corners):
            for axis in range(3):
                w[:, q] *= np.where(corner[axis] == 1, t[:, axis], 1.0 - t[:, axis])
        used = w > 1e-12
        ids, inverse = np.unique((cell[:, None, :] + corners[None, :, :])[used], axis=0, return_inverse=True)
        if abs(len(ids) - target) <= max(1, target // 20) or hi / lo < 1.0001:
            break
        lo, hi = (size, hi) if len(ids) > target else (lo, size)
    phi = np.zeros((len(x0), len(ids)))
    rows = np.repeat(np.arange(len(x0)), 8).reshape(len(x0), 8)[used]
    np.add.at(phi, (rows, inverse.reshape(-1)), w[used])
    return phi / phi.sum(axis=1, keepdims=True)


def spectrum(a: np.ndarray, m_inv: np.ndarray) -> dict:
    """Condition number and quantiles of the eigenvalues of M^-1 A (both symmetric, M^-1 positive definite)."""
    lower = np.linalg.cholesky(0.5 * (m_inv + m_inv.T))
    w = np.linalg.eigvalsh(lower.T @ a @ lower)
    q = np.quantile(w, [0.0, 0.1, 0.5, 1.0])
    names = ("min", "q10", "median", "max")
    return {"cond": float(w[-1] / w[0]), **{k: float(v) for k, v in zip(names, q, strict=True)}}


def two_grid(a: np.ndarray, b_inv: np.ndarray, p: np.ndarray, nu: int) -> dict:
    """Spectrum of M^-1 A = I - E for the symmetric two-grid cycle E = S^nu (I - P A_c^+ P^T A) S^nu, with
    S = I - omega B^-1 A: E is self-adjoint in the A inner product, so L^T (I - E) L^-T (A = L L^T) is symmetric."""
    lam = float(np.max(np.linalg.eigvalsh(np.linalg.cholesky(b_inv).T @ a @ np.linalg.cholesky(b_inv))))
    eye = np.eye(len(a))
    s = np.linalg.matrix_power(eye - (1.0 / lam) * b_inv @ a, nu)
    e = s @ (eye - p @ np.linalg.pinv(p.T @ a @ p, hermitian=True) @ p.T @ a) @ s
    low = np.linalg.cholesky(a)
    m = low.T @ (eye - e) @ np.linalg.inv(low.T)
    w = np.linalg.eigvalsh(0.5 * (m + m.T))
    q = np.quantile(w, [0.0, 0.1, 0.5, 1.0])
    names = ("min", "q10", "median", "max")
    return {"cond": float(w[-1] / w[0]), **{k: float(v) for k, v in zip(names, q, strict=True)}}


def assemble(apply, n: int, device) -> np.ndarray:
    """A as a dense (3n, 3n) float64 matrix, one product per unit vector."""
    x = wp.zeros(n, dtype=wp.vec3, device=device)
    out = wp.zeros(n, dtype=wp.vec3, device=device)
    a = np.zeros((3 * n, 3 * n))
    e = np.zeros((n, 3), dtype=np.float32)
    for col in range(3 * n):
        e[:] = 0.0
        e[col // 3, col % 3] = 1.0
        x.assign(e)
        apply(x, out)
        a[:, col] = out.numpy().reshape(-1)
    return a


def patch_schwarz(a: np.ndarray, patches: list[np.ndarray]) -> np.ndarray:
    m_inv = np.zeros_like(a)
    for p in patches:
        d = (3 * p[:, None] + np.arange(3)[None, :]).reshape(-1)
        m_inv[np.ix_(d, d)] += np.linalg.inv(a[np.ix_(d, d)])
    return m_inv


def drape_in_motion(n: int, frames: int, steps: int):
    """The n x n drape (no self-contact) after ``frames`` frames of ``steps`` implicit steps a frame, and the next
    step's system there: ``(model, sim, apply, blocks, dt)`` (``ImplicitSolver.linear_system``)."""
    from warpnet.core.sim import Simulator
    from warpnet.integrators import ImplicitSolver
    from warpnet.scenes import builtin_scene

    scene = builtin_scene("drape", {"network.nx": n, "network.ny": n, "integrator.dt": "auto"})
    model, explicit, _ = scene.build("cpu")
    keep = lambda t: "SelfContact" not in type(getattr(t, "__self__", t)).__name__  # noqa: E731
    solver = ImplicitSolver(
        model,
        force_terms=[t for t in explicit.force_terms if keep(t)],
        post_step=[t for t in explicit.post_step if keep(t)],
    )
    dt = 1.0 / 30.0 / steps
    sim = Simulator(model, dt=dt, substeps=steps, solver=solver)
    sim.run(frames)
    apply, blocks = solver.linear_system(sim.state, dt)
    return model, sim, apply, blocks, dt


def study(
    n: int = 24, frames: int = 20, steps: int = 5, coarse=(16, 36, 64), patches: bool = True, smoothing=()
) -> dict:
    """The table of the module docstring for an n x n drape after ``frames`` frames of ``steps`` implicit steps."""
    model, sim, apply, blocks, dt = drape_in_motion(n, frames, steps)
    free = np.flatnonzero(model.node_inv_mass.numpy() > 0.0)
    dof = (3 * free[:, None] + np.arange(3)[None, :]).reshape(-1)
    a_full = assemble(apply, model.node_count, model.device)
    a = a_full[np.ix_(dof, dof)]
    asym = float(np.abs(a - a.T).max() / np.abs(a).max())
    a = 0.5 * (a + a.T)
    b = blocks.numpy()[free]
    b_inv = np.zeros_like(a)
    for k in range(len(free)):
        b_inv[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = b[k]
    mass = model.node_mass.numpy()[free] * (1.0 + model.damping * dt)
    out = {
        "n": n,
        "frames": frames,
        "steps_per_frame": steps,
        "unknowns": len(dof),
        "asymmetry": asym,
        "lambda_min_A_over_min_mass": float(np.linalg.eigvalsh(a)[0] / mass.min()),
        "block_jacobi": spectrum(a, b_inv),
        "two_level": [],
    }
    x = sim.state.positions.numpy()[free].astype(np.float64)
    x0 = np.asarray(model.initial_positions, dtype=np.float64)[free]
    for target in coarse:
        phi = trilinear(x0, target)
        nc = phi.shape[1]
        trans = np.zeros((len(dof), 3 * nc))
        rot = np.zeros((len(dof), 3 * nc))
        centre = (phi.T @ x) / phi.sum(axis=0)[:, None]
        for c in range(nc):
            for k in range(3):
                trans[k::3, 3 * c + k] = phi[:, c]
                axis = np.eye(3)[k]
                rot[:, 3 * c + k] = (phi[:, c, None] * np.cross(axis[None, :], x - centre[c])).reshape(-1)
        row = {"coarse_nodes": nc}
        for name, p in (("translations", trans), ("translations_rotations", np.hstack([trans, rot]))):
            row[name] = spectrum(a, b_inv + p @ np.linalg.pinv(p.T @ a @ p, hermitian=True) @ p.T)
            for nu in smoothing:
                row[f"{name}_two_grid_{nu}"] = two_grid(a, b_inv, p, nu)
        out["two_level"].append(row)
    if patches:
        local = {int(v): k for k, v in enumerate(free)}
        ring = [{k} for k in range(len(free))]
        for i, j in np.asarray(model.edges).reshape(-1, 2):
            if int(i) in local and int(j) in local:
                ring[local[int(i)]].add(local[int(j)])
                ring[local[int(j)]].add(local[int(i)])
        ring2 = [set().union(*(ring[j] for j in r)) for r in ring]
        for name, sets in (("patch_1ring", ring), ("patch_2ring", ring2)):
            out[name] = spectrum(a, patch_schwarz(a, [np.array(sorted(s)) for s in sets]))
    return out


def table(r: dict) -> str:
    lines = [
        f"drape {r['n']}^2 after {r['frames']} frames, {r['steps_per_frame']} steps a frame: {r['unknowns']} unknowns",
        "| preconditioner | cond(M^-1 A) | min | 10 % | median | max |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]

    def row(name, s):
        lines.append(
            f"| {name} | {s['cond']:.0f} | {s['min']:.4f} | {s['q10']:.4f} | {s['median']:.3f} | {s['max']:.2f} |"
        )

    row("block Jacobi", r["block_jacobi"])
    for t in r["two_level"]:
        row(f"+ coarse, {t['coarse_nodes']} nodes, translations", t["translations"])
        row(f"+ coarse, {t['coarse_nodes']} nodes, translations + rotations", t["translations_rotations"])
        for key in sorted(k for k in t if "_two_grid_" in k):
            what = "translations + rotations" if key.startswith("translations_rotations") else "translations"
            nu = key.rsplit("_", 1)[1]
            row(f"two-grid, {nu} Jacobi steps each side, {t['coarse_nodes']} nodes, {what}", t[key])
    for name in ("patch_1ring", "patch_2ring"):
        if name in r:
            row(f"overlapping Schwarz, {name[6:]} patches", r[name])
    return "\n".join(lines)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=24)
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--coarse", type=int, nargs="*", default=[16, 36, 64])
    p.add_argument("--no-patches", action="store_true")
    p.add_argument("--smoothing", type=int, nargs="*", default=[], help="two-grid cycles with these Jacobi steps")
    p.add_argument("--json")
    a = p.parse_args(argv)
    wp.config.quiet = True
    r = study(a.n, a.frames, a.steps, tuple(a.coarse), not a.no_patches, tuple(a.smoothing))
    r["machine"] = f"{platform.processor() or platform.machine()}, cpu, warp {wp.__version__}"
    print(table(r))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(r, f, indent=1)


if __name__ == "__main__":
    main()

"""Static equilibrium of a network (Payre (2004), eq. (51)): the positions where the internal forces of the edges,
elbows and sheet terms balance gravity and the constant nodal forces, the held nodes staying where they are.

:func:`solve_static` runs Newton-Raphson in float64 on the host: the residual is the float64 force law of every
term (:func:`residual_forces`, the same laws as the kernels), the tangent stiffness is assembled from central finite
differences of it, column groups at a time (a distance-2 colouring of the node graph, so that one batched force
evaluation gives many columns), and each Newton step is solved with ``warp.optim.linear.cg`` on a block-sparse
matrix with a block-Jacobi preconditioner. Steps are full Newton steps within a trust radius (0.1 of the network's
size, shrunk when a step makes the residual blow up); the tangent is kept while |R| falls by 4x per step (modified
Newton) and rebuilt otherwise; the load is applied in ``load_steps`` equal increments, an increment halved when it
does not converge in 40 iterations (large deflections need several).

Float64 matters: a nearly inextensible sheet has stretch stiffness k_s ~ 1e4-1e6 N/m and strains ~1e-7 at
equilibrium, below what float32 positions resolve.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .checks import count, real
from .statics import internal_forces


class StaticSolveError(RuntimeError):
    """solve_static did not converge; the message names the iterations, the residual and the load reached."""


def residual_forces(model, x: np.ndarray, tension_offset=None) -> np.ndarray:
    """Internal plus external forces [N] at positions ``x`` (n, 3) or (b, n, 3), float64, every node.

    Edges (eq. 15, T = T_off + K (l - l0)), elbows (eqs. 17-22, M = J (phi - phi0)), the sheet terms of
    ``model.terms``, gravity m g and the constant nodal forces; no damping (a static state has V = 0).
    """
    x = np.asarray(x, dtype=np.float64)
    f = internal_forces(
        x,
        model.edges,
        model.edge_stiffness_np,
        model.edge_rest_length_np,
        model.elbow_nodes_np,
        model.elbow_stiffness_np,
        model.elbow_rest_bend_np,
    )
    if tension_offset is not None and np.any(tension_offset):
        e = model.edges
        d = x[..., e[:, 1], :] - x[..., e[:, 0], :]
        ft = (tension_offset / np.linalg.norm(d, axis=-1))[..., None] * d
        batch = f.reshape(-1, *f.shape[-2:])
        ftb = ft.reshape(-1, *ft.shape[-2:])
        for bi in range(len(batch)):
            np.add.at(batch[bi], e[:, 0], ftb[bi])
            np.add.at(batch[bi], e[:, 1], -ftb[bi])
    for term in model.terms:
        f = f + term.forces_np(x)
    return f + external_forces(model)


def potential_energy(model, x: np.ndarray, tension_offset=None) -> float:
    """Stored energy [J] of the force law of :func:`residual_forces` at positions ``x`` (n, 3), no load term."""
    from . import topology as topo

    ell = topo.edge_lengths(x, model.edges)
    e = float(np.sum(0.5 * model.edge_stiffness_np * (ell - model.edge_rest_length_np) ** 2))
    if tension_offset is not None:
        e += float(np.sum(tension_offset * ell))
    if model.elbow_count:
        phi = np.pi - topo.elbow_angles(x, model.edges, model.elbows)
        e += float(np.sum(0.5 * model.elbow_stiffness_np * (phi - model.elbow_rest_bend_np) ** 2))
    return e + sum(term.energy_np(x) for term in model.terms)


def external_forces(model) -> np.ndarray:
    """m g + F^e [N], (n, 3) float64."""
    g = np.array([model.gravity[0], model.gravity[1], model.gravity[2]], dtype=np.float64)
    f = model.node_mass_np[:, None] * g[None, :]
    if model.node_forces is not None:
        f = f + model.node_forces.numpy().astype(np.float64)
    return f


def node_graph(model) -> list[np.ndarray]:
    """For every node, the nodes it shares an element with (itself included): the sparsity of the tangent."""
    n = model.node_count
    groups = [model.edges, model.elbow_nodes_np]
    pairs = []
    for g in groups:
        if len(g):
            k = g.shape[1]
            pairs.append(np.stack([np.repeat(g, k, axis=1).reshape(-1), np.tile(g, (1, k)).reshape(-1)], axis=1))
    for term in model.terms:
        for nodes in term.element_nodes():
            k = len(nodes)
            pairs.append(np.stack([np.repeat(nodes, k), np.tile(nodes, k)], axis=1))
    pairs.append(np.stack([np.arange(n), np.arange(n)], axis=1))
    allp = np.unique(np.concatenate(pairs), axis=0)
    split = np.searchsorted(allp[:, 0], np.arange(n + 1))
    return [allp[split[i] : split[i + 1], 1] for i in range(n)]


def color_nodes(adjacency: list[np.ndarray], nodes: np.ndarray) -> np.ndarray:
    """A greedy distance-2 colouring of ``nodes`` (no two of a colour share a neighbour): color per node, -1 else."""
    n = len(adjacency)
    color = np.full(n, -1, dtype=np.int64)
    active = np.zeros(n, dtype=bool)
    active[nodes] = True
    for i in nodes:
        near = np.unique(np.concatenate([adjacency[j] for j in adjacency[i]]))
        used = color[near[active[near]]]
        used = np.unique(used[used >= 0])
        c = 0
        for u in used:  # smallest colour not used within distance 2
            if u != c:
                break
            c += 1
        color[i] = c
    return color


def tangent_stiffness(
    model, x: np.ndarray, free: np.ndarray, adjacency, color, *, tension_offset=None, batch: int = 24
):
    """K = -dR/dx on the free nodes by central differences (float64, step 1e-6 of the network's size), as
    (block rows, block columns, 3x3 blocks) in the free-node numbering; symmetrised."""
    n = model.node_count
    span = float(np.ptp(model.initial_positions, axis=0).max()) or 1.0
    h = 1e-6 * span
    index = np.full(n, -1)
    index[free] = np.arange(len(free))
    rows, cols, blocks = [], [], []
    jobs = [(c, a) for c in range(int(color[free].max()) + 1) for a in range(3)]
    groups = {c: free[color[free] == c] for c in range(int(color[free].max()) + 1)}
    for start in range(0, len(jobs), batch):
        chunk = jobs[start : start + batch]
        xp = np.repeat(x[None], 2 * len(chunk), axis=0)
        for k, (c, a) in enumerate(chunk):
            xp[2 * k, groups[c], a] += h
            xp[2 * k + 1, groups[c], a] -= h
        fr = residual_forces(model, xp, tension_offset)
        for k, (c, a) in enumerate(chunk):
            df = -(fr[2 * k] - fr[2 * k + 1]) / (2 * h)  # column a of the blocks (k_row, j) for j of colour c
            for j in groups[c]:
                nb = adjacency[j]
                nb = nb[index[nb] >= 0]
                rows.append(index[nb])
                cols.append(np.full(len(nb), index[j]))
                blocks.append((a, df[nb]))
    # gather the columns into 3x3 blocks
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    a_col = np.concatenate([np.full(len(v), a) for a, v in blocks])
    vals = np.concatenate([v for _, v in blocks])
    key = r * len(free) + c
    uniq, where = np.unique(key, return_inverse=True)
    out = np.zeros((len(uniq), 3, 3))
    np.add.at(out, (where, slice(None), a_col), vals)
    br, bc = uniq // len(free), uniq % len(free)
    # symmetrise: K = (K + K^T) / 2
    tkey = bc * len(free) + br
    pos = np.searchsorted(uniq, tkey)
    pos = np.minimum(pos, len(uniq) - 1)
    has = uniq[pos] == tkey
    sym = out.copy()
    sym[has] = 0.5 * (out[has] + np.transpose(out[pos[has]], (0, 2, 1)))
    return br, bc, sym


def _solve_linear(br, bc, blocks, rhs: np.ndarray, tol: float) -> tuple[np.ndarray, int, float]:
    """Solve K u = rhs (free-node blocks) with warp.optim.linear CG, block-Jacobi preconditioned, float64."""
    from warp.optim.linear import cg
    from warp.sparse import bsr_from_triplets

    dev = "cpu"
    nf = len(rhs)
    mat = bsr_from_triplets(
        nf,
        nf,
        wp.array(br.astype(np.int32), dtype=wp.int32, device=dev),
        wp.array(bc.astype(np.int32), dtype=wp.int32, device=dev),
        wp.array(blocks, dtype=wp.mat33d, device=dev),
        prune_numerical_zeros=False,
    )
    diag = blocks[br == bc]
    order = np.argsort(br[br == bc])
    try:
        inv = np.linalg.inv(diag[order])
    except np.linalg.LinAlgError:
        raise SingularTangent(_singular_block(diag[order])) from None
    pre = bsr_from_triplets(
        nf,
        nf,
        wp.array(np.arange(nf, dtype=np.int32), dtype=wp.int32, device=dev),
        wp.array(np.arange(nf, dtype=np.int32), dtype=wp.int32, device=dev),
        wp.array(inv, dtype=wp.mat33d, device=dev),
        prune_numerical_zeros=False,
    )
    b = wp.array(rhs, dtype=wp.vec3d, device=dev)
    u = wp.zeros(nf, dtype=wp.vec3d, device=dev)
    iters, res, _ = cg(mat, b, u, tol=tol, maxiter=20 * 3 * nf + 1000, M=pre, check_every=50, use_graph=True)
    return u.numpy().astype(np.float64), int(iters), float(res)


def solve_static(
    model, state=None, *, tol: float = 1e-6, max_iterations: int = 60, load_steps: int = 1, verbose: bool = False
):
    """The static equilibrium of ``model`` (eq. 51 with the elbow moments and the sheet terms) as a new State.

    Args:
        model: the network; its pinned and driven nodes stay at their positions in ``state``.
        state: the starting point (default: ``model.state()``, the rest positions); its tension offsets
            (prestress) are kept.
        tol: convergence when |R| <= tol |F_ext| on the free nodes (2-norms; |F_ext| = |m g + F^e|).
        max_iterations: Newton iterations allowed in all.
        load_steps: initial number of load increments (halved again whenever an increment fails).
        verbose: print |R| at every iteration.

    Returns a State at the equilibrium positions, V = 0, its T, M and sheet-term states belonging to them.
    Raises ``ValueError`` before iterating for bad arguments and for a part of the network that holds no pinned
    or driven node while its loads do not balance (a free body under gravity has no static equilibrium);
    :class:`StaticSolveError` naming the iterations and the residual if it does not converge, or the free node
    whose tangent block is singular (no stiffness in some direction: a zero-stiffness edge, a straight chain
    without bending loaded across it).
    """
    tol = real("solve_static: tol", tol, minimum=0.0, strict=True, device=False)
    max_iterations = count("solve_static: max_iterations", max_iterations, minimum=1)
    load_steps = count("solve_static: load_steps", load_steps, minimum=1)
    if not isinstance(verbose, (bool, np.bool_)):
        raise ValueError(f"solve_static: verbose = {verbose!r}: expected True or False")
    given = state
    state = state if state is not None else model.state()
    model.check_state(state)
    # float64 rest positions when no state is given (float32 ones would prestrain a stiff membrane)
    x = model.initial_positions.copy() if given is None else state.positions.numpy().astype(np.float64)
    t_off = state.tension_offset.numpy().astype(np.float64)
    free = np.flatnonzero(~model.fixed)
    f_ext = external_forces(model)
    scale = float(np.linalg.norm(f_ext[free]))
    target = tol * scale if scale > 0 else tol
    span = float(np.ptp(x, axis=0).max()) or 1.0
    adjacency = node_graph(model)
    _check_held(model, adjacency, f_ext)
    color = color_nodes(adjacency, free)

    def resid(xx, lam):
        return (residual_forces(model, xx, t_off) - (1.0 - lam) * f_ext)[free]

    lam, dlam, it = 0.0, 1.0 / int(load_steps), 0
    per_step = 40  # Newton iterations allowed per load increment before it is halved
    while True:
        goal = min(1.0, lam + dlam)
        xs, ok, trust = x.copy(), False, 0.1 * span
        r = resid(xs, goal)
        tangent, k = None, 0
        while it < max_iterations and k < per_step:
            norm = float(np.linalg.norm(r))
            if verbose:
                print(f"solve_static: load {goal:.3g}, iteration {it}, |R| = {norm:.3e} N")
            if norm <= target:
                ok = True
                break
            it, k = it + 1, k + 1
            if tangent is None:  # modified Newton: the tangent is kept while |R| falls fast enough
                tangent = tangent_stiffness(model, xs, free, adjacency, color, tension_offset=t_off)
            try:
                du = _solve_linear(*tangent, r, 1e-10)[0]
            except SingularTangent as exc:
                raise StaticSolveError(
                    f"solve_static: the tangent stiffness is singular at iteration {it} (load factor {goal:.4g}): "
                    f"free node {free[exc.block]} {exc.why}; hold it, give it stiffness (edges, elbows, bending) "
                    "or start from a deflected state"
                ) from None
            # Full Newton steps within a trust radius (a rotation taken along its tangent stretches the membrane at
            # second order, so |R| may grow for a step before it falls quadratically); the radius shrinks when a
            # step makes |R| blow up or not finite.
            big = float(np.abs(du).max())
            if big > trust:
                du *= trust / big
            for _ in range(20):
                trial = xs.copy()
                trial[free] += du
                rt = resid(trial, goal)
                nt = float(np.linalg.norm(rt))
                if np.isfinite(nt) and nt < 1e3 * max(norm, target):
                    break
                trust = 0.25 * min(trust, float(np.abs(du).max()))
                du *= 0.25
            xs, r = trial, rt
            if nt > 0.25 * norm:
                tangent = None
        if ok:
            x, lam = xs, goal
            if lam >= 1.0:
                break
            dlam = min(dlam, 1.0 - lam)
            continue
        if it >= max_iterations or dlam < 1e-3:
            raise StaticSolveError(
                f"solve_static: no convergence after {it} Newton iterations: |R| = {float(np.linalg.norm(r)):.3e} N "
                f"on the free nodes (tolerance {target:.3e} N = tol {tol:g} x |F_ext| {scale:.3e} N) at load "
                f"factor {goal:.4g} (equilibrium reached up to {lam:.4g}); raise max_iterations or load_steps"
            )
        dlam *= 0.5
    return _state_at(model, state, x)


class SingularTangent(ArithmeticError):
    """A diagonal block of the tangent has no inverse; ``block`` is its free-node index."""

    def __init__(self, found: tuple[int, str]):
        super().__init__(found[1])
        self.block, self.why = found


def _singular_block(diag: np.ndarray) -> tuple[int, str]:
    """(index, description) of the first 3x3 diagonal block of the tangent that cannot be inverted."""
    eig = np.linalg.eigvalsh(0.5 * (diag + np.transpose(diag, (0, 2, 1))))
    top = max(float(np.abs(eig).max(initial=0.0)), np.finfo(float).tiny)
    rank = (np.abs(eig) > 1e-12 * top).sum(axis=1)
    k = int(np.argmin(rank)) if rank.min() < 3 else int(np.argmin(np.abs(eig).min(axis=1)))
    return k, f"has stiffness in {int(rank[k])} of 3 directions"


def _check_held(model, adjacency: list[np.ndarray], f_ext: np.ndarray) -> None:
    """``ValueError`` if a connected part of the network holds no pinned or driven node while its loads do not
    balance: a free body under a net force has no static equilibrium (it accelerates)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = model.node_count
    rows = np.repeat(np.arange(n), [len(a) for a in adjacency])
    graph = coo_matrix((np.ones(len(rows)), (rows, np.concatenate(adjacency))), shape=(n, n))
    parts, label = connected_components(graph, directed=False)
    held = np.bincount(label, weights=model.fixed.astype(float), minlength=parts) > 0
    net = np.stack([np.bincount(label, weights=f_ext[:, c], minlength=parts) for c in range(3)], axis=1)
    size = np.bincount(label, weights=np.linalg.norm(f_ext, axis=1), minlength=parts)
    loose = np.flatnonzero(~held & (np.linalg.norm(net, axis=1) > 1e-9 * np.maximum(size, 1e-300)))
    if not len(loose):
        return
    k = loose[0]
    load = f"a net load of {np.round(net[k], 6).tolist()} N (gravity and nodal forces)"
    if parts == 1:
        raise ValueError(
            f"solve_static: no node is pinned or driven: under {load} the network is free and has no static "
            "equilibrium (it falls); pin or drive at least one node"
        )
    nodes = np.flatnonzero(label == k)
    raise ValueError(
        f"solve_static: nodes {nodes[:5].tolist()}{' ...' if len(nodes) > 5 else ''} ({len(nodes)} of them) form a "
        f"part of the network that holds no pinned or driven node; under {load} it has no static equilibrium (it "
        "falls); pin or drive a node of it"
    )


def _state_at(model, state, x: np.ndarray):
    from . import topology as topo

    t_off = state.tension_offset.numpy().astype(np.float64)
    m_off = state.moment_offset.numpy().astype(np.float64)
    t = t_off + model.edge_stiffness_np * (topo.edge_lengths(x, model.edges) - model.edge_rest_length_np)
    phi = np.pi - topo.elbow_angles(x, model.edges, model.elbows)
    m = m_off + model.elbow_stiffness_np * (phi - model.elbow_rest_bend_np)
    return model.state(positions=x, velocities=np.zeros_like(x), tensions=t, moments=m, time=state.t)

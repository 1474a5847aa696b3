"""Prototypes of faster warpnet substep kernels, measured against the shipped ones (nothing in warpnet/ changes).

1. ``elbow_alg`` / ``elbow_fast``: the elbow kernel of warpnet/elbow.py (``elbow_v0``: as of b79bba6) rewritten
   on the unnormalised arms a = X_j - X_i, b = X_k - X_i: with |a|^2, |b|^2, d = a.b, c = |a ^ b|, eq. (17) becomes
   F_j = (M / c) (d a / |a|^2 - b), F_k = (M / c) (d b / |b|^2 - a), and the bend is phi = atan2(c, -d) (both
   scale-free), so one sqrt and three divisions replace three sqrt, nine divisions and two normalisations. The
   collinear limit (g = J) keeps its form: F_j = (J / (|a| |b|)) (d a / |a|^2 - b). ``elbow_fast`` also replaces
   libm's atan2f (``wp.atan2`` on the CPU; ~35 ns of the ~70 ns an elbow costs) by ``atan2_upper``, an inline
   polynomial good to 3 float32 ulp for y >= 0 (the bend's y = |a ^ b| is never negative).
2. ``truss_fused``: for elbows="none", one node-centric kernel per substep instead of zero-fill + edge kernel
   (atomics) + integrate: each node gathers the tensions of its incident edges through a CSR adjacency (each edge
   evaluated from both ends, T written once by its B end), then integrates itself. F never goes to memory.
3. ``integrate_zero``: the integrator resets F after reading it (F <- F^e or 0), so the next substep needs no
   separate zero-fill launch.
4. Launch overhead: ``wp.launch`` against a recorded ``wp.Launch`` (``record_cmd=True``) re-launched with
   ``launch()``, the way a solver could cache its per-substep launches for the two ping-pong states.
5. Memory order: the edge kernel on the grid's (B, E)-sorted edges against the same edges in random order (what
   an unsorted mesh import gives), to size what node / edge reordering is worth.

Elbows are compared with the fixed baseline ``elbow_v0`` and with whatever warpnet/elbow.py ships when this runs
(the polynomial atan2 since ca9f158). Each is checked against the shipped kernels (same forces /
same trajectory to float32 round-off) and timed with kernel-only (graph replay) and plain-launch timings, best of
``--repeats`` by the thread's CPU time on the CPU (the wall clock on CUDA).

    python benchmarks/proto_kernels.py --device cpu --sizes 64 256
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import warp as wp

wp.config.quiet = True

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import common  # noqa: E402
from proto_kernels_defs import (  # noqa: E402
    check_atan2,
    csr,
    elbow_alg,
    elbow_fast,
    elbow_v0,
    integrate_zero,
    truss_fused,
)

import warpnet  # noqa: E402
from warpnet.core.elbow import elbow_moment_forces  # noqa: E402
from warpnet.core.tension import edge_tension_forces  # noqa: E402


def best_time(fn, device, reps: int, repeats: int, graph: bool) -> float:
    """Best-of-``repeats`` time per call [us] of ``fn`` (``reps`` calls per timing), replayed from a graph if
    ``graph``."""
    fn()
    wp.synchronize_device(device)
    if graph:
        with wp.ScopedCapture(device=device) as cap:
            for _ in range(reps):
                fn()
        call = lambda: wp.capture_launch(cap.graph)  # noqa: E731
    else:

        def call():
            for _ in range(reps):
                fn()

    clock = common.work_clock(device)  # thread CPU time on the CPU: robust to other processes on a shared machine
    best = float("inf")
    for _ in range(repeats):
        t0 = clock()
        call()
        wp.synchronize_device(device)
        best = min(best, (clock() - t0) / reps * 1e6)
    return best


def bench_size(n: int, args, device) -> None:
    x, edges, _, top = common.cloth_grid(n, 0.01)
    reps = max(5, min(200, int(4e5 // (n * n))))
    print(f"\n=== n = {n} ({n * n} nodes, {len(edges)} edges), {reps} calls per timing, best of {args.repeats}")

    # --- 1. elbow kernel: baseline b79bba6 / shipped now / unnormalised (libm) / unnormalised + poly atan2 ----
    for policy in ("straight", "all"):
        model = warpnet.Model.from_arrays(
            x,
            edges,
            1e-3,
            1e3,
            1e-3,
            warpnet.enumerate_elbows(x, edges, policy),
            device,
            pinned=top,
            gravity=(0, 0, -9.81),
        )
        rng = np.random.default_rng(0)
        # a bent, stretched state (as the cloth is once it moves): libm's atan2f takes its general path here;
        # on the exactly flat initial grid it takes a fast path
        state = model.state(positions=x + rng.normal(scale=0.002, size=x.shape))
        k = model.elbow_count
        results = {}
        for name, kern in (
            ("b79bba6", elbow_v0),
            ("unnormalised", elbow_alg),
            ("unnormalised + poly atan2", elbow_fast),
        ):
            f_new = wp.zeros(model.node_count, dtype=wp.vec3, device=device)
            m_new = wp.zeros_like(state.moments)
            a_new = [
                model.elbow_nodes,
                model.elbow_stiffness,
                model.elbow_rest_bend,
                state.positions,
                state.moment_offset,
                m_new,
                f_new,
            ]
            wp.launch(kern, dim=k, inputs=a_new, device=device)
            results[name] = (f_new.numpy().copy(), m_new.numpy().copy())  # (numpy() is a view on the CPU)
            results[name] += (
                best_time(
                    lambda a=a_new, kk=kern, k=k: wp.launch(kk, dim=k, inputs=a, device=device),
                    device,
                    reps,
                    args.repeats,
                    True,
                ),
            )
        f_cur = wp.zeros(model.node_count, dtype=wp.vec3, device=device)
        elbow_moment_forces(model, state, f_cur)  # the working tree's public elbow term (no cached directors)
        results["shipped now"] = (
            f_cur.numpy().copy(),
            state.moments.numpy().copy(),
            best_time(lambda m=model, s=state, f=f_cur: elbow_moment_forces(m, s, f), device, reps, args.repeats, True),
        )
        fr, mr, t0 = results["b79bba6"]
        line = f"  elbows {policy:<8} ({k:>7}): b79bba6 (libm atan2f) {1e3 * t0 / k:5.1f} ns/elbow"
        for name in ("shipped now", "unnormalised", "unnormalised + poly atan2"):
            f1, m1, t1 = results[name]
            df = np.abs(fr - f1).max() / np.abs(fr).max()
            dm = np.abs(mr - m1).max() / np.abs(mr).max()
            line += f" | {name} {1e3 * t1 / k:5.1f} (x{t0 / t1:.2f}; dF {df:.0e}, dM {dm:.0e})"
        print(line)
        # the whole force pass as the solver runs it now (on the CPU: edge kernel writing cached directors, the
        # elbow kernel reading them) vs the plain edge kernel + elbow_fast
        solver = warpnet.SemiImplicitSolver(model)
        f_s = wp.zeros(model.node_count, dtype=wp.vec3, device=device)
        f_p = wp.zeros_like(f_s)
        m_p = wp.zeros_like(state.moments)

        def proto_pass(model=model, state=state, f=f_p, m=m_p):
            f.zero_()
            edge_tension_forces(model, state, f)
            wp.launch(
                elbow_fast,
                dim=model.elbow_count,
                device=device,
                inputs=[
                    model.elbow_nodes,
                    model.elbow_stiffness,
                    model.elbow_rest_bend,
                    state.positions,
                    state.moment_offset,
                    m,
                    f,
                ],
            )

        solver.internal_forces(state, f_s)
        proto_pass()
        d = np.abs(f_s.numpy() - f_p.numpy()).max() / np.abs(f_s.numpy()).max()
        t_s = best_time(lambda sv=solver, st=state, f=f_s: sv.internal_forces(st, f), device, reps, args.repeats, True)
        t_p = best_time(proto_pass, device, reps, args.repeats, True)
        print(
            f"    force pass (edges + elbows): solver.internal_forces now {t_s:9.1f} us, edges + elbow_fast "
            f"{t_p:9.1f} us (x{t_s / t_p:.2f}; max |dF|/max|F| {d:.0e})"
        )

    # --- 2. + 3. truss substep: shipped (zero + edges + integrate) vs fused CSR vs integrate-zeroes ---------
    model = warpnet.Model.from_arrays(x, edges, 1e-3, 1e3, 0.0, "none", device, pinned=top, gravity=(0, 0, -9.81))
    solver = warpnet.SemiImplicitSolver(model)
    s_ref = [model.state(), model.state()]
    s_new = [model.state(), model.state()]
    s_z = [model.state(), model.state()]
    off, nbr, eid = (wp.array(a, dtype=wp.int32, device=device) for a in csr(model.edges, model.node_count))
    fz = wp.zeros(model.node_count, dtype=wp.vec3, device=device)
    dt = args.dt

    def fused(a, b):
        wp.launch(
            truss_fused,
            dim=model.node_count,
            inputs=[
                off,
                nbr,
                eid,
                model.edge_stiffness,
                model.edge_rest_length,
                a.tension_offset,
                model.node_inv_mass,
                model.gravity,
                model.damping,
                a.positions,
                a.velocities,
                a.time,
                dt,
                wp.float64(dt),
            ],
            outputs=[b.positions, b.velocities, a.tensions, b.time],
            device=device,
        )

    def zeroing(a, b):
        edge_tension_forces(model, a, fz)
        wp.launch(
            integrate_zero,
            dim=model.node_count,
            inputs=[
                model.node_inv_mass,
                model.gravity,
                model.damping,
                a.positions,
                a.velocities,
                fz,
                a.time,
                dt,
                wp.float64(dt),
            ],
            outputs=[b.positions, b.velocities, b.time],
            device=device,
        )

    steps = 200
    for k in range(steps):
        solver.step(s_ref[k % 2], s_ref[(k + 1) % 2], dt)
        fused(s_new[k % 2], s_new[(k + 1) % 2])
        zeroing(s_z[k % 2], s_z[(k + 1) % 2])
    xr = s_ref[steps % 2].positions.numpy().copy()
    drop = -xr[:, 2].min()
    e_f = np.abs(s_new[steps % 2].positions.numpy() - xr).max()
    e_z = np.abs(s_z[steps % 2].positions.numpy() - xr).max()
    e_t = np.abs(s_new[(steps - 1) % 2].tensions.numpy() - s_ref[(steps - 1) % 2].tensions.numpy()).max()
    a, b = s_ref
    t_ref_k = best_time(lambda: solver.step(a, b, dt), device, reps, args.repeats, True)
    t_ref_p = best_time(lambda: solver.step(a, b, dt), device, reps, args.repeats, False)
    a2, b2 = s_new
    t_f_k = best_time(lambda: fused(a2, b2), device, reps, args.repeats, True)
    t_f_p = best_time(lambda: fused(a2, b2), device, reps, args.repeats, False)
    a3, b3 = s_z
    t_z_k = best_time(lambda: zeroing(a3, b3), device, reps, args.repeats, True)
    t_z_p = best_time(lambda: zeroing(a3, b3), device, reps, args.repeats, False)
    print(
        f"  truss substep ({model.edge_count} edges), after {steps} substeps max |dX| vs shipped: fused {e_f:.1e} m,"
        f" integrate-zeroes {e_z:.1e} m (cloth fell {drop:.1e} m), max |dT| fused {e_t:.1e} N"
    )
    print(f"    shipped  (zero + edges + integrate, 3 launches): graph {t_ref_k:9.1f} us   plain {t_ref_p:9.1f} us")
    print(
        f"    integrate zeroes F (edges + integrate, 2 launches): graph {t_z_k:9.1f} us   plain {t_z_p:9.1f} us"
        f"   x{t_ref_k / t_z_k:.2f} / x{t_ref_p / t_z_p:.2f}"
    )
    print(
        f"    fused CSR node kernel (1 launch, no atomics):       graph {t_f_k:9.1f} us   plain {t_f_p:9.1f} us"
        f"   x{t_ref_k / t_f_k:.2f} / x{t_ref_p / t_f_p:.2f}"
    )

    # --- 5. edge order: the cloth's (B, E)-sorted edges vs the same edges in random order ------------------
    perm = np.random.default_rng(3).permutation(model.edge_count)
    shuffled = warpnet.Model.from_arrays(x, model.edges[perm], 1e-3, 1e3, 0.0, "none", device, pinned=top)
    st_sorted, st_shuf = model.state(), shuffled.state()
    f1 = wp.zeros(model.node_count, dtype=wp.vec3, device=device)
    t_sorted = best_time(lambda: edge_tension_forces(model, st_sorted, f1), device, reps, args.repeats, True)
    t_shuf = best_time(lambda: edge_tension_forces(shuffled, st_shuf, f1), device, reps, args.repeats, True)
    print(
        f"  edge kernel, edges sorted by (B, E) {1e3 * t_sorted / model.edge_count:5.1f} ns/edge, same edges "
        f"shuffled {1e3 * t_shuf / model.edge_count:5.1f} ns/edge (x{t_shuf / t_sorted:.2f} slower)"
    )

    # --- 4. launch overhead: wp.launch vs a recorded Launch --------------------------------------------------
    if n == args.sizes[0]:
        launches = []
        original = wp.launch

        def spy(*a, **kw):
            launches.append((a, kw))
            return original(*a, **kw)

        wp.launch = spy  # capture the exact launch warpnet makes, whatever its kernel's signature
        try:
            edge_tension_forces(model, s_ref[0], fz)
        finally:
            wp.launch = original
        la, lkw = launches[0]
        cmd = original(*la, **lkw, record_cmd=True)
        t_plain = best_time(lambda: original(*la, **lkw), device, 200, args.repeats, False)
        t_cmd = best_time(cmd.launch, device, 200, args.repeats, False)
        t_graph = best_time(lambda: original(*la, **lkw), device, 200, args.repeats, True)
        print(
            f"  one edge-kernel launch at n = {n}: wp.launch {t_plain:.1f} us, recorded Launch.launch() "
            f"{t_cmd:.1f} us, graph replay {t_graph:.1f} us (kernel only)"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--dt", type=float, default=1e-4)
    args = ap.parse_args(argv)
    wp.init()
    device = wp.get_device(args.device)
    print(f"{common.cpu_model_name()} ({common.machine_info(device)['cpu_count']} cores), device {device}")
    print(f"warpnet source: {common.source_info()}")
    print(f"atan2_upper: max error {check_atan2(device):.2f} float32 ulp over 10^6 samples (y >= 0)")
    for n in args.sizes:
        bench_size(n, args, device)
    return 0


if __name__ == "__main__":
    sys.exit(main())

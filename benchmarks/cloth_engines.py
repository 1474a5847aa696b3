"""The two engines of ``bench_cloth.py`` on its cloth grid: warpnet's model and runner, Newton's (springs, or its
full cloth), and Newton's element count and byte floor."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import warp as wp

wp.config.quiet = True

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import common  # noqa: E402

import warpnet  # noqa: E402

# warpnet side
# ---------------------------------------------------------------------------------------------------------------


def build_warpnet(grid, policy: str, args, device):
    x, edges, _, top = grid
    elbows = warpnet.enumerate_elbows(x, edges, policy)
    return warpnet.Model.from_arrays(
        x,
        edges,
        args.mass,
        args.K,
        args.J,
        elbows if policy != "none" else "none",
        device,
        pinned=top,
        gravity=(0.0, 0.0, -args.gravity),
    )


class WarpnetRunner:
    """``run_plain`` / ``run_graph`` advance ``substeps`` substeps from the initial state that ``reset`` restores."""

    def __init__(self, model, dt: float, substeps: int, accumulate: str = "scatter"):
        self.model, self.dt, self.substeps = model, dt, substeps
        self.initial = model.state()
        # plain: the solver's step in a Python loop, two states swapped
        self.solver = warpnet.SemiImplicitSolver(model, accumulate=accumulate)
        self.s = [self.initial.clone(), self.initial.clone()]
        # graph: warpnet's own Simulator, which records the frame's substep loop as a (CUDA or CPU) graph
        self.sim = warpnet.Simulator(
            model,
            dt=dt,
            substeps=substeps,
            state=self.initial.clone(),
            solver=self.solver,
            use_graph=True,
            check_finite=False,
        )

    def reset_plain(self):
        self.s[0].assign(self.initial)
        self.s[1].assign(self.initial)

    def run_plain(self):
        a, b = self.s
        for _ in range(self.substeps):
            self.solver.step(a, b, self.dt)
            a, b = b, a
        self._plain_out = a

    def reset_graph(self):
        self.sim.state.assign(self.initial)  # the graph reads sim.state; its second buffer is written before read

    def run_graph(self):
        self.sim.advance()  # frame 0 runs plain (loads the modules); from frame 1 on, the captured graph

    def warm(self):
        self.reset_plain()
        self.run_plain()
        for _ in range(2):  # frame 0 plain, frame 1 records the graph and launches it
            self.reset_graph()
            self.run_graph()
        wp.synchronize_device(self.model.device)
        if getattr(self.sim, "_graph", True) is None:
            raise RuntimeError("warpnet's Simulator did not record a graph")

    def positions(self, mode: str) -> np.ndarray:
        st = self._plain_out if mode == "plain" else self.sim.state
        return st.positions.numpy().copy()  # numpy() is a view on the CPU


# ---------------------------------------------------------------------------------------------------------------
# Newton side
# ---------------------------------------------------------------------------------------------------------------


def build_newton(grid, kind: str, args, device):
    """Newton's model of the same cloth: ``kind`` "springs" (the warpnet edges as springs) or "cloth" (the same
    springs + add_cloth_grid's FEM triangles and bending edges). Built with the bulk ModelBuilder calls
    (add_particles / add_triangles / add_edges, and the documented spring lists) instead of add_cloth_grid, whose
    per-vertex and per-spring Python loops take minutes at 2048^2; ``--self-check`` verifies the triangles and
    bending edges equal add_cloth_grid's."""
    import newton

    x, edges, tris, top = grid
    n = len(x)
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -args.gravity))
    pinned = np.zeros(n, dtype=bool)
    pinned[top] = True
    active = int(newton.ParticleFlags.ACTIVE)
    # pinned: mass 0 and not ACTIVE (kinematic), as add_cloth_grid's fix_top does; radius 0: no particle hash grid
    builder.add_particles(
        x.tolist(),
        np.zeros_like(x).tolist(),
        np.where(pinned, 0.0, args.mass).tolist(),
        radius=[0.0] * n,
        flags=np.where(pinned, 0, active).astype(int).tolist(),
    )
    # springs: what add_spring(i, j, ke=K, kd=0, control=0) appends, in bulk (rest length from float32 positions)
    x32 = x.astype(np.float32)
    rest = np.linalg.norm(x32[edges[:, 0]] - x32[edges[:, 1]], axis=1)
    m = len(edges)
    builder.spring_indices.extend(edges.astype(np.int64).ravel().tolist())
    builder.spring_rest_length.extend(rest.tolist())
    builder.spring_stiffness.extend([float(args.K)] * m)
    builder.spring_damping.extend([0.0] * m)
    builder.spring_control.extend([0.0] * m)
    if kind == "cloth":
        t = len(tris)
        builder.add_triangles(
            tris[:, 0],
            tris[:, 1],
            tris[:, 2],
            tri_ke=[float(args.K)] * t,
            tri_ka=[float(args.K)] * t,
            tri_kd=[0.0] * t,
            tri_drag=[0.0] * t,
            tri_lift=[0.0] * t,
        )
        bend = common.mesh_bending_edges(tris)  # == MeshAdjacency(tris).edge_indices (add_cloth_mesh's)
        b = len(bend)
        builder.add_edges(
            bend[:, 0], bend[:, 1], bend[:, 2], bend[:, 3], edge_ke=[float(args.J)] * b, edge_kd=[0.0] * b
        )
    model = builder.finalize(device=device)
    model.particle_grid = None  # already None with radius 0; explicit: no particle-particle contact
    return model


class NewtonRunner:
    def __init__(self, model, dt: float, substeps: int):
        import newton

        self.model, self.dt, self.substeps = model, dt, substeps
        self.solver = newton.solvers.SolverSemiImplicit(model, enable_tri_contact=False)
        self.control = model.control()
        self.s = [model.state(), model.state()]
        self.q0 = wp.clone(self.s[0].particle_q)
        self.qd0 = wp.clone(self.s[0].particle_qd)
        self.graph = None
        self.graph_error = None

    def reset(self):
        for s in self.s:
            wp.copy(s.particle_q, self.q0)
            wp.copy(s.particle_qd, self.qd0)

    def _loop(self):
        a, b = self.s
        for _ in range(self.substeps):
            a.clear_forces()
            self.solver.step(a, b, self.control, None, self.dt)
            a, b = b, a
        self._out = a

    def run_plain(self):
        self._loop()

    def run_graph(self):
        wp.capture_launch(self.graph)

    def warm(self, want_graph: bool):
        self.reset()
        self._loop()
        wp.synchronize_device(self.model.device)
        if want_graph:
            try:
                with wp.ScopedCapture(device=self.model.device) as cap:
                    self._loop()
                self.graph = cap.graph
                self.reset()
                self.run_graph()
                wp.synchronize_device(self.model.device)
            except Exception as exc:  # report, don't die: the plain numbers are still meaningful
                self.graph, self.graph_error = None, f"{type(exc).__name__}: {exc}"

    def positions(self, mode: str) -> np.ndarray:
        return self._out.particle_q.numpy().copy()


def newton_elements(model) -> int:
    return int(model.spring_count + model.tri_count + model.edge_count)


def newton_bytes_floor(model) -> int:
    """Newton's analogue of ``common.substep_bytes_floor``: per particle x, v, f(w), f(r), inv_mass, flags, world,
    x', v'; per spring 2 idx + rest + ke + kd; per triangle 3 idx + 2x2 pose + activation + 5 materials; per
    bending edge 4 idx + rest + 2 properties (float32 / int32, every input read once, every output written once)."""
    return (
        model.particle_count * (12 * 6 + 4 * 3)
        + model.spring_count * (8 + 12)
        + model.tri_count * (12 + 16 + 4 + 20)
        + model.edge_count * (16 + 4 + 8)
    )

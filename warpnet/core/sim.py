"""Frames of substeps: graph replay, the non-finite guard and progress, around :class:`SemiImplicitSolver`."""

from __future__ import annotations

from collections.abc import Callable

import warp as wp

from .checks import MAX_SUBSTEPS_PER_FRAME, count, positive
from .guard import describe_node, first_nonfinite_node, watched_arrays
from .solver import SemiImplicitSolver, Solver


class NonFiniteStateError(FloatingPointError):
    """Raised when the state stops being finite (a node's X, V or force, an edge's T, an elbow's M or a term's
    watched array; the message names the substep and the node first), or when a run finds it beyond the bounds of
    its motion (a clamped beam's tip past the beam's length)."""


class Simulator:
    """Advance a model frame by frame, ``substeps`` solver substeps of ``dt`` [s] per frame.

    On CUDA (and on the CPU, where Warp >= 1.19 records launches too) the substep loop of one frame is captured
    once as a graph and replayed, unless a driver is a Python callable evaluated on the host. After each frame
    the state's T and M are brought up to date with its positions and the state is checked for non-finite values;
    on failure the frame is replayed substep by substep from a saved copy to name the first bad substep and node.
    """

    def __init__(
        self,
        model,
        *,
        dt: float,
        substeps: int = 1,
        state=None,
        solver: Solver | None = None,
        use_graph: bool | None = None,
        check_finite: bool = True,
    ):
        self.dt = positive("dt", dt)
        self.substeps = count("substeps", substeps, minimum=1, maximum=MAX_SUBSTEPS_PER_FRAME)
        self.model = model
        self.solver = solver or SemiImplicitSolver(model)
        if self.solver.model is not model:
            raise ValueError("solver: built for another Model than the Simulator's")
        if state is not None:
            model.check_state(state)
        self.state = state if state is not None else model.state()
        self._other = self.state.clone()
        self._backup = self.state.clone() if check_finite else None
        self._scratch = wp.zeros(3, dtype=wp.int32, device=model.device)
        self.check_finite = check_finite
        self.frame = 0
        """Frames advanced so far."""
        self.time = self.state.t
        """Simulated time [s] (host copy)."""
        if use_graph is None:
            use_graph = self.solver.graph_capturable
        if use_graph and not self.solver.graph_capturable:
            raise ValueError("use_graph=True needs every driver and term evaluated in kernels (no Python callables)")
        self.use_graph = use_graph
        self._graph = None

    @property
    def frame_dt(self) -> float:
        """Simulated time per frame [s]."""
        return self.dt * self.substeps

    def _substeps(self) -> None:
        a, b = self.state, self._other
        for _ in range(self.substeps):
            self.solver.advance(a, b, self.dt)
            a, b = b, a
        if a is not self.state:
            self.state.assign(a)
        self.solver.refresh(self.state)  # the solver's contract: T and M belong to X at every frame

    def advance(self) -> None:
        """Advance one frame."""
        if self._backup is not None:
            self._backup.assign(self.state)
        if self.use_graph and self.frame > 0:
            # Captured on the second frame, once the first has loaded every kernel module; a capture records
            # without running (on CUDA and on the CPU alike), so it is launched right after.
            if self._graph is None:
                with wp.ScopedCapture(device=self.model.device) as cap:
                    self._substeps()
                self._graph = cap.graph
            wp.capture_launch(self._graph)
        else:
            self._substeps()
        if self._backup is not None:
            self._check(self.frame)
            report = getattr(self.solver, "frame_report", None)  # a solver's own checks (an implicit step's solves)
            if report is not None:
                report(self.frame)
        self.frame += 1
        self.time += self.frame_dt

    def run(self, frames: int, on_frame: Callable[[Simulator], None] | None = None, *, progress: bool = False):
        """Advance ``frames`` frames, calling ``on_frame(self)`` after each; a tqdm bar if ``progress``."""
        it = range(count("frames", frames))
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc="simulating", unit="frame", dynamic_ncols=True)
        for _ in it:
            self.advance()
            if on_frame is not None:
                on_frame(self)

    def _check(self, frame: int) -> None:
        forces = getattr(
            self.solver, "last_forces", None
        )  # the last substep's node forces, where the solver keeps them
        terms = list(getattr(self.solver, "force_terms", ())) + list(getattr(self.solver, "post_step", ()))
        extra = watched_arrays(terms)
        bad = first_nonfinite_node(self.model, self.state, self._scratch, forces, extra)
        if bad < 0:
            return
        # Replay the frame one substep at a time from the copy taken before it, to name the substep (and its time,
        # read from the replayed state's clock: a run may start at any t).
        a, b = self._backup, self._other
        for k in range(self.substeps):
            self.solver.step(a, b, self.dt)
            node = first_nonfinite_node(self.model, b, self._scratch, forces, extra)
            if node >= 0:
                step = frame * self.substeps + k
                raise NonFiniteStateError(
                    f"substep {step}, node {node}: the state became non-finite (frame {frame}, "
                    f"t = {b.t:.6g} s): {describe_node(self.model, b, node, forces, extra)}; "
                    f"reduce dt (now {self.dt:.4g} s) or check the input"
                )
            a, b = b, a
        raise NonFiniteStateError(
            f"frame {frame}, node {bad}: the state became non-finite (not reproduced substep by substep): "
            f"{describe_node(self.model, self.state, bad, forces, extra)}"
        )

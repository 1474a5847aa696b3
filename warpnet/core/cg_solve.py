"""One matrix-free CG solve as the implicit steps run it (``warp.optim.linear.cg``), and its statistics.

The solve is made once and run many times: on the device without host checks (``check_every=0``), so that it can
be captured with a frame's graph (on CUDA through conditional graph nodes, where supported), and on CUDA outside a
capture with host checks every 10 iterations, which stop it as soon as it converges. Every run is counted on the
device: solves, iterations, the largest count and the solves that stopped at ``maxiter`` above the tolerance.
"""

from __future__ import annotations

import inspect

import warp as wp
import warp.optim.linear as wla


@wp.kernel
def _count_iterations(
    iterations: wp.array(dtype=int), r2: wp.array(dtype=float), atol2: wp.array(dtype=float), stats: wp.array(dtype=int)
):
    stats[0] = stats[0] + 1
    stats[1] = stats[1] + iterations[0]
    stats[2] = wp.max(stats[2], iterations[0])
    if r2[0] > atol2[0]:
        stats[3] = stats[3] + 1


class CgSolve:
    """CG on ``op`` (a :class:`warp.optim.linear.LinearOperator`) with the preconditioner ``pre``: ``rhs`` and the
    initial guess and solution ``x`` are fixed arrays; ``tol`` relative, ``atol`` absolute (None: ``tol``)."""

    def __init__(self, op, pre, rhs: wp.array, x: wp.array, *, tol: float, maxiter: int, atol: float | None = None):
        dev = op.device
        self.maxiter = int(maxiter)
        self.device = dev
        kw = dict(tol=tol, atol=atol, maxiter=self.maxiter, M=pre, run=False)
        params = inspect.signature(wla.cg).parameters
        graph = "use_graph" if "use_graph" in params else "use_cuda_graph"  # the option's name before Warp 1.20
        on, off = {graph: dev.is_cuda}, {graph: False}  # the host-checked solve is never one graph: its terms change
        self._device_solve = wla.cg(op, rhs, x, check_every=0, **on, **kw)
        self._host_solve = wla.cg(op, rhs, x, check_every=10, **off, **kw) if dev.is_cuda else None
        self.stats = wp.zeros(4, dtype=int, device=dev)
        """(solves, iterations, largest count, solves stopped at maxiter), int, on the device."""
        self.capturable = dev.is_cpu or wp.is_conditional_graph_supported()
        """Whether the on-device solve can be captured (always on the CPU; with conditional graph nodes on CUDA)."""
        if dev.is_cuda and self.capturable:
            self._device_solve()  # loads the loop-condition kernel now rather than inside a graph capture

    def __call__(self) -> None:
        if self._host_solve is not None and not self.device.is_capturing:
            it, _, _ = self._host_solve()
            s = self.stats.numpy()
            s[0] += 1
            s[1] += it
            s[2] = max(s[2], it)
            s[3] += int(it >= self.maxiter)
            self.stats.assign(s)
        else:
            it, r2, atol2 = self._device_solve()
            wp.launch(_count_iterations, dim=1, inputs=[it, r2, atol2], outputs=[self.stats], device=self.device)

    def summary(self) -> dict:
        """Solves so far, mean and largest iteration count, solves that stopped at ``maxiter``."""
        s = self.stats.numpy()
        solves = int(s[0])
        return {
            "solves": solves,
            "iterations_mean": float(s[1]) / max(solves, 1),
            "iterations_max": int(s[2]),
            "unconverged": int(s[3]),
        }

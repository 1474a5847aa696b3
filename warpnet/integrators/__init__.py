"""Integrators beyond the default symplectic Euler (:class:`~warpnet.SemiImplicitSolver`): backward Euler for
large steps on every term (:class:`ImplicitSolver`)."""

from .implicit import ImplicitSolver

__all__ = ["ImplicitSolver"]

"""Integrators beyond the default symplectic Euler (:class:`~warpnet.SemiImplicitSolver`): backward Euler for
large steps on every term (:class:`ImplicitEulerSolver`)."""

from .implicit import ImplicitEulerSolver

__all__ = ["ImplicitEulerSolver"]

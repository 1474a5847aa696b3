"""Differentiable rollouts on request (docs/differentiable.md): :class:`DifferentiableSimulator` gives the gradient
of a loss on a rollout with respect to the initial state and the model's parameters, and :func:`fit_material` fits
fields of a :class:`~warpnet.ClothMaterial` to a target drape with it: node positions, a drape coefficient or a
silhouette (:mod:`warpnet.diff.targets`). The fast path (:class:`~warpnet.Simulator`)
is not changed by any of it."""

from .fit import FitResult, fit_material
from .params import enable_gradients
from .rollout import DifferentiableSimulator, Gradients
from .targets import DrapeCoefficient, Positions, SilhouetteTarget, read_target

__all__ = [
    "DifferentiableSimulator",
    "DrapeCoefficient",
    "FitResult",
    "Gradients",
    "Positions",
    "SilhouetteTarget",
    "enable_gradients",
    "fit_material",
    "read_target",
]

"""warpnet: mechanical networks (G. Payre, On the motion of mechanical networks) on NVIDIA Warp."""

from .builder import NetworkBuilder
from .constraints import ConstantRate, PrescribedMotion, RigidRotation, SpinUp
from .energy import elastic_energy, kinetic_energy, potential_energy, total_energy
from .material import section5_law
from .model import Model, State
from .sim import NonFiniteStateError, Simulator
from .solver import SemiImplicitSolver, eval_forces, eval_rates
from .topology import enumerate_elbows

__all__ = [
    "ConstantRate",
    "Model",
    "NetworkBuilder",
    "NonFiniteStateError",
    "PrescribedMotion",
    "RigidRotation",
    "SemiImplicitSolver",
    "Simulator",
    "SpinUp",
    "State",
    "elastic_energy",
    "enumerate_elbows",
    "eval_forces",
    "eval_rates",
    "kinetic_energy",
    "potential_energy",
    "section5_law",
    "total_energy",
]

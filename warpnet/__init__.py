"""warpnet: mechanical networks (G. Payre, On the motion of mechanical networks) on NVIDIA Warp."""

from .beams import BeamNetwork, box_beam, chain_beam
from .builder import NetworkBuilder
from .calibrate import calibrate_beam
from .cloth import ClothMaterial, ClothNetwork, from_mesh
from .cloth import grid as cloth_grid
from .colliders import Box, Capsule, Colliders, LinearPath, Oscillation, Plane, Sphere
from .constraints import ConstantRate, PrescribedMotion, RigidRotation, SpinUp
from .energy import elastic_energy, kinetic_energy, potential_energy, total_energy
from .material import section5_law
from .model import Model, State
from .scene import builtin_scene, load_scene, run_scene
from .self_contact import SelfContact
from .sim import NonFiniteStateError, Simulator
from .solver import SemiImplicitSolver, eval_forces, eval_rates
from .spinup import run_spin_up
from .topology import enumerate_elbows
from .usd import UsdExporter
from .wind import Gust, WindDrag

__all__ = [
    "BeamNetwork",
    "Box",
    "Capsule",
    "ClothMaterial",
    "ClothNetwork",
    "Colliders",
    "ConstantRate",
    "Gust",
    "LinearPath",
    "Model",
    "NetworkBuilder",
    "NonFiniteStateError",
    "Oscillation",
    "Plane",
    "PrescribedMotion",
    "RigidRotation",
    "SelfContact",
    "SemiImplicitSolver",
    "Simulator",
    "Sphere",
    "SpinUp",
    "State",
    "UsdExporter",
    "WindDrag",
    "box_beam",
    "builtin_scene",
    "calibrate_beam",
    "chain_beam",
    "cloth_grid",
    "elastic_energy",
    "enumerate_elbows",
    "eval_forces",
    "eval_rates",
    "from_mesh",
    "kinetic_energy",
    "load_scene",
    "potential_energy",
    "run_scene",
    "run_spin_up",
    "section5_law",
    "total_energy",
]

"""The parameters of a model that a differentiable rollout gives gradients for: its device arrays, made to carry
gradients, under stable names.

=========================  ========================================================  ==============
name                       array                                                     unit
=========================  ========================================================  ==============
``node_inv_mass``          1/m_i (0 on pinned and driven nodes; the integrator's)    1/kg
``node_forces``            constant nodal forces F^e (only where the model has them)  N
``edge_stiffness``         K_p                                                       N/m
``edge_rest_length``       l0_p                                                      m
``elbow_stiffness``        J                                                         N m/rad
``elbow_rest_bend``        phi0 = pi - theta0                                        rad
``membrane.stiffness``     (C11, C12, C22, G) per triangle                           N/m
``membrane.node_law``      (C11, C12, C22) per node (smoothed membrane only)         N/m
``plate.rigidity``         (D11, D12, D22, 4 D66) per bending triangle                N m
``plate.rest_curvature``   S0 per bending triangle                                   1/m
=========================  ========================================================  ==============

The masses enter the motion only through 1/m (gravity is an acceleration and the damping a rate), so the mass
gradient is the one of ``node_inv_mass``. Constants held in kernel structs (gravity, the damping rate alpha, the
smoothing weight, the damping times beta, wind and collider data) get no gradient.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..core.model import node_params
from ..core.terms.elbow import elbow_set
from ..core.terms.tension import edge_set


def _grad(a: wp.array | None) -> wp.array | None:
    """``a`` made to carry a gradient (in place: the array objects that kernels and structs hold stay the same)."""
    if a is not None and not a.requires_grad:
        a.requires_grad = True
    return a


def enable_gradients(model) -> dict[str, wp.array]:
    """Give the parameter arrays of ``model`` gradients (module docstring) and return them by name.

    A kernel struct keeps the array descriptors it was given, gradient pointer included, so every struct that holds
    one of them is given it again here; the model's forward results are unchanged (a gradient buffer costs memory,
    not time, outside a tape)."""
    arrays = {"node_inv_mass": _grad(model.node_inv_mass)}
    _grad(model.node_mass)
    if model.node_forces is not None:
        arrays["node_forces"] = _grad(model.node_forces)
    model.node_params = node_params(
        model.node_mass, model.node_inv_mass, model.node_forces, model.gravity, model.damping
    )
    if model.edge_count:
        es = edge_set(model)
        es.stiffness, es.rest_length = _grad(model.edge_stiffness), _grad(model.edge_rest_length)
        arrays["edge_stiffness"], arrays["edge_rest_length"] = es.stiffness, es.rest_length
    if model.elbow_count:
        el = elbow_set(model)
        el.stiffness, el.rest_bend = _grad(model.elbow_stiffness), _grad(model.elbow_rest_bend)
        arrays["elbow_stiffness"], arrays["elbow_rest_bend"] = el.stiffness, el.rest_bend
    for term in model.terms:
        if term.count == 0:
            continue
        a = term.arrays
        if term.name == "membrane":
            a.stiffness = arrays["membrane.stiffness"] = _grad(a.stiffness)
            if getattr(term, "nodes", None) is not None:
                term.nodal.node_law = arrays["membrane.node_law"] = _grad(term.nodal.node_law)
        elif term.name == "plate":
            a.rigidity = arrays["plate.rigidity"] = _grad(a.rigidity)
            a.rest_curvature = arrays["plate.rest_curvature"] = _grad(a.rest_curvature)
    return arrays


def term(model, name: str):
    """The sheet term ``name`` ("membrane", "plate") of ``model``, or None."""
    return next((t for t in model.terms if t.name == name), None)


def material_arrays(model, network, material) -> dict[str, np.ndarray]:
    """The host values (float64) of the parameter arrays that ``material`` (a :class:`~warpnet.ClothMaterial`) gives
    the sheet model ``model`` built from ``network`` (:mod:`warpnet.cloth.shell`): m_i and 1/m_i, the membrane law
    per triangle and per node, the plate rigidity per bending triangle."""
    mass = network.masses(material)
    out = {"node_mass": mass, "node_inv_mass": np.where(model.fixed, 0.0, 1.0 / np.where(mass > 0, mass, 1.0))}
    mem, plate = term(model, "membrane"), term(model, "plate")
    if mem is not None:
        law = np.broadcast_to(np.asarray(material.membrane_stiffness(), dtype=np.float64), (mem.count, 4))
        out["membrane.stiffness"] = law
        if mem.nodes is not None:
            out["membrane.node_law"] = mem.nodes.to_nodes(law[None, :, :3])[0]
    if plate is not None and plate.count:
        d11, d12, d22, d66 = material.bending_rigidity()
        out["plate.rigidity"] = np.broadcast_to(np.array([d11, d12, d22, 4.0 * d66]), (plate.count, 4))
    return out


def assign_arrays(model, values: dict[str, np.ndarray]) -> None:
    """Write host ``values`` (from :func:`material_arrays`) into the model's device arrays and the host copies the
    terms keep (``model.node_mass_np``, ``Membrane.stiffness``, ``PlateBending.voigt``), each a C-contiguous float64
    copy (the host kernels take them as views; a broadcast row would otherwise copy to another layout)."""
    mem, plate = term(model, "membrane"), term(model, "plate")
    for name, v in values.items():
        v = np.array(v, dtype=np.float64, order="C")
        if name == "node_mass":
            model.node_mass_np = v
            model.node_mass.assign(v.astype(np.float32))
        elif name == "node_inv_mass":
            model.node_inv_mass.assign(v.astype(np.float32))
        elif name == "membrane.stiffness":
            mem.stiffness = v
            mem.arrays.stiffness.assign(v.astype(np.float32))
        elif name == "membrane.node_law":
            mem.nodes.node_law = v
            mem.nodal.node_law.assign(v.astype(np.float32))
        elif name == "plate.rigidity":
            plate.voigt = v
            plate.arrays.rigidity.assign(v.astype(np.float32))
        else:
            raise ValueError(f"assign_arrays: {name!r} is not a material array")

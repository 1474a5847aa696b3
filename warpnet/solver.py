"""The substepped semi-implicit solver and the force / rate evaluations of eqs. (43)-(45).

One substep, in this order:

1. internal forces from X_n: each edge brings its tension up to date (eq. 44, exact form) and adds eq. (15);
   each elbow brings its moment up to date (eq. 45, exact form) and adds eqs. (17)-(22);
2. V_{n+1} = V_n + dt (F/m + g) with implicit linear damping, X_{n+1} = X_n + dt V_{n+1} (eqs. 42-43);
3. rheonomic nodes get their prescribed X, V at t_{n+1} (eq. 28);
Extra terms plug in at two places: ``force_terms`` add external forces to the node forces before step 2 (wind,
self-contact repulsion), ``post_step`` terms correct state_out after step 3 (colliders).

T and M in ``state_in`` are rewritten in step 1 from its own positions, so a state's T, M always belong to its X.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .elbow import elbow_moment_forces, elbow_moment_rates
from .integrate import add_external_forces, integrate_nodes
from .tension import edge_tension_forces, edge_tension_rates


class SemiImplicitSolver:
    """Symplectic Euler for a :class:`~warpnet.Model`: ``step(state_in, state_out, dt)`` advances one substep."""

    def __init__(
        self, model, *, force_terms=(), post_step=(), cache_directors: bool | None = None, accumulate: str = "scatter"
    ):
        if accumulate not in ("scatter", "gather"):
            raise ValueError(f"accumulate = {accumulate!r}: expected 'scatter' (atomic adds, default) or 'gather'")
        self.model = model
        self.accumulate = accumulate
        """"scatter": one thread per edge and per elbow with atomic adds (default); "gather": one thread per node
        summing its edges and elbows, fused with the integration (warpnet.gather)."""
        self._adjacency = None
        if accumulate == "gather":
            from .gather import Adjacency

            self._adjacency = Adjacency(model)
        if cache_directors is None:
            cache_directors = model.device.is_cpu
        self.edge_director = None
        """(S_p, 1/l_p) per edge, written by the edge kernel and read by the elbow kernel (CPU default: there the
        math, not memory, is the cost, and it saves ~25 % of a box-beam substep), or None."""
        if cache_directors and model.elbow_count:
            self.edge_director = wp.zeros(model.edge_count, dtype=wp.vec4, device=model.device)
        self.force_terms = list(force_terms)
        """Callables ``f(model, state, forces)`` that add external forces [N] (wind, contact...)."""
        self.forces = wp.zeros(model.node_count, dtype=wp.vec3, device=model.device)
        """Scratch node forces [N], shape [node_count], vec3 (the last substep's total force)."""
        self.post_step = list(post_step)
        """Callables ``f(model, state_in, state_out, dt)`` run after integration (colliders...)."""

    @property
    def in_kernel(self) -> bool:
        """False if the model or a term evaluates Python on the host each substep (no graph capture then)."""
        terms = self.force_terms + self.post_step
        return not self.model.uses_host_drivers and all(getattr(t, "in_kernel", True) for t in terms)

    def internal_forces(self, state, forces, *, from_geometry: bool = True) -> None:
        """forces <- F^e + tension forces + bending forces (no gravity or damping)."""
        model = self.model
        if model.node_force is not None:
            wp.copy(forces, model.node_force)
        else:
            forces.zero_()
        edge_tension_forces(model, state, forces, from_geometry=from_geometry, edge_director=self.edge_director)
        elbow_moment_forces(model, state, forces, from_geometry=from_geometry, edge_director=self.edge_director)

    def step(self, state_in, state_out, dt: float, t_host: float | None = None) -> None:
        """One substep of length ``dt`` [s] from ``state_in`` to ``state_out`` (distinct states)."""
        model = self.model
        if self._adjacency is not None:
            from .gather import gather_substep

            has_external = model.node_force is not None or bool(self.force_terms)
            if has_external:
                if model.node_force is not None:
                    wp.copy(self.forces, model.node_force)
                else:
                    self.forces.zero_()
                for term in self.force_terms:
                    term(model, state_in, self.forces)
            gather_substep(model, self._adjacency, state_in, self.forces, has_external, dt, state_out)
        else:
            self.internal_forces(state_in, self.forces)
            for term in self.force_terms:
                term(model, state_in, self.forces)
            integrate_nodes(model, state_in, self.forces, dt, state_out)
        for driver in model.drivers:
            driver.apply(state_out, None if t_host is None else t_host + dt)
        for term in self.post_step:
            term(model, state_in, state_out, dt)

    def update_internal(self, state) -> None:
        """Bring ``state``'s T and M up to date with its positions (no motion)."""
        self.internal_forces(state, self.forces)


def eval_forces(model, state, *, from_geometry: bool = False) -> np.ndarray:
    """m dV/dt of eq. (43) for every node, as NumPy (n, 3) float64: tensions, local and neighbouring moments,
    constant nodal forces, gravity m g and damping -alpha m V.

    By default the state's own T and M are used (as the paper's state vector); ``from_geometry`` first recomputes
    them from the positions.
    """
    forces = wp.zeros(model.node_count, dtype=wp.vec3, device=model.device)
    SemiImplicitSolver(model).internal_forces(state, forces, from_geometry=from_geometry)
    add_external_forces(model, state, forces)
    return forces.numpy().astype(np.float64)


def eval_rates(model, state) -> tuple[np.ndarray, np.ndarray]:
    """(dT/dt, dM/dt) of eqs. (44)-(45) at the state's X, V, as NumPy float64 arrays."""
    t_rate = wp.zeros(model.edge_count, dtype=float, device=model.device)
    m_rate = wp.zeros(model.elbow_count, dtype=float, device=model.device)
    edge_tension_rates(model, state, t_rate)
    elbow_moment_rates(model, state, m_rate)
    return t_rate.numpy().astype(np.float64), m_rate.numpy().astype(np.float64)

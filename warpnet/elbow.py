"""The elbow term: bending-moment forces (eqs. 16-22, summed in eq. 43) and the moment law (eqs. 31, 45).

One thread per elbow [i; (p, q)] scatters the forces of its moment onto its apex i and its far ends
j = a_i^p, k = a_i^q. Summed over all elbows this is exactly eq. (43)'s local sum (the forces on i) plus its
neighbouring sum (the forces on j and k); tests/reference.py checks the two forms agree.

With u = S_{i->j}, w = S_{i->k}, s = |u ^ w| = sin(theta), c = u . w = cos(theta) and B = u ^ w / s (eq. 48),
eq. (17) gives F_j = (M/l_p) u ^ B = (M/s)(c u - w)/l_p and F_k = -(M/l_q) w ^ B = (M/s)(c w - u)/l_q, and
F_i = -(F_j + F_k) (eq. 20). Written this way the director B never has to be normalised.

The collinear elbow (s = 0). The moment is M = M_off + J (phi - phi0) with the bend phi = pi - theta. For a
straight elbow at rest (phi0 = 0, M_off = 0, every straight elbow of a beam or cloth at rest) M/s = J phi/sin(phi)
-> J as phi -> 0, and (c u - w) -> 0 like s: the force tends to zero continuously, and we use the limit g = M/s = J
when s < EPS. When the moment at straight, M_off - J phi0, is not zero (a kinked rest angle or a prestress), its
force has no defined direction at s = 0 (the energy is not differentiable there): we drop that part, which is the
only choice that does not pick a side. A folded elbow (theta = 0) likewise gets no force.
"""

from __future__ import annotations

import warp as wp

EPS = 1.0e-6
"""Below this |S_p ^ S_q| an elbow is treated as collinear."""


@wp.func
def _elbow_frame(xi: wp.vec3, xj: wp.vec3, xk: wp.vec3):
    dj = xj - xi
    dk = xk - xi
    lp = wp.length(dj)
    lq = wp.length(dk)
    u = dj / lp
    w = dk / lq
    s = wp.length(wp.cross(u, w))
    c = wp.dot(u, w)
    return u, w, lp, lq, s, c


@wp.kernel
def _elbow_moment_forces(
    # Model:
    elbow_node: wp.array(dtype=wp.vec3i),
    elbow_stiffness: wp.array(dtype=float),
    elbow_rest_bend: wp.array(dtype=float),
    # State in:
    positions: wp.array(dtype=wp.vec3),
    moment_offset: wp.array(dtype=float),
    from_geometry: int,
    # State out:
    moments: wp.array(dtype=float),
    forces: wp.array(dtype=wp.vec3),
):
    e = wp.tid()
    i = elbow_node[e][0]
    j = elbow_node[e][1]
    k = elbow_node[e][2]
    u, w, lp, lq, s, c = _elbow_frame(positions[i], positions[j], positions[k])
    stiff = elbow_stiffness[e]
    if from_geometry != 0:
        # eq. (45) integrated exactly: M = -J (theta - theta0) + M_off, written with the bend phi = pi - theta,
        # which atan2 gives accurately near straight.
        phi = wp.atan2(s, -c)
        m = moment_offset[e] + stiff * (phi - elbow_rest_bend[e])
        moments[e] = m
    else:
        m = moments[e]
    g = 0.0
    if s > EPS:
        g = m / s
    elif c < 0.0:
        g = stiff  # the continuous limit of M / sin(theta) at straight (module docstring)
    fj = (g / lp) * (c * u - w)  # eq. (17), force on a_i^p
    fk = (g / lq) * (c * w - u)  # eq. (17), force on a_i^q
    wp.atomic_add(forces, j, fj)
    wp.atomic_add(forces, k, fk)
    wp.atomic_sub(forces, i, fj + fk)  # eq. (20)-(22), reaction on the apex


@wp.kernel
def _elbow_moment_rates(
    elbow_node: wp.array(dtype=wp.vec3i),
    elbow_stiffness: wp.array(dtype=float),
    positions: wp.array(dtype=wp.vec3),
    velocities: wp.array(dtype=wp.vec3),
    rates: wp.array(dtype=float),
):
    e = wp.tid()
    i = elbow_node[e][0]
    j = elbow_node[e][1]
    k = elbow_node[e][2]
    u, w, lp, lq, s, c = _elbow_frame(positions[i], positions[j], positions[k])
    r = 0.0
    if s > EPS:
        vi = velocities[i]
        # d(theta)/dt = grad_j theta . (V_j - V_i) + grad_k theta . (V_k - V_i); eq. (45): dM/dt = -J dtheta/dt.
        dtheta = wp.dot((c * u - w) / (s * lp), velocities[j] - vi) + wp.dot((c * w - u) / (s * lq), velocities[k] - vi)
        r = -elbow_stiffness[e] * dtheta
    rates[e] = r


def elbow_moment_forces(model, state, forces: wp.array, *, from_geometry: bool = True) -> None:
    """Accumulate the bending-moment forces of every elbow into ``forces`` (see the module docstring).

    With ``from_geometry`` the moments are first brought up to date with the positions (eq. 45, exact form) and
    written to ``state.moments``; otherwise the state's moments are used as they are.
    """
    if model.elbow_count == 0:
        return
    wp.launch(
        _elbow_moment_forces,
        dim=model.elbow_count,
        inputs=[model.elbow_node, model.elbow_stiffness, model.elbow_rest_bend,
                state.positions, state.moment_offset, int(from_geometry)],
        outputs=[state.moments, forces],
        device=model.device,
    )  # fmt: skip


def elbow_moment_rates(model, state, rates: wp.array) -> None:
    """dM/dt of eq. (45) for every elbow, into ``rates`` (0 on a collinear elbow, where it is undefined)."""
    if model.elbow_count == 0:
        return
    wp.launch(
        _elbow_moment_rates,
        dim=model.elbow_count,
        inputs=[model.elbow_node, model.elbow_stiffness, state.positions, state.velocities],
        outputs=[rates],
        device=model.device,
    )

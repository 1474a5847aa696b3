"""Float64 NumPy references for tests/test_diff.py: what one launch of each term computes, and whole rollouts,
written from the laws (docs/cloth_model.md, warpnet.cloth.wind, warpnet.cloth.colliders, eqs. (42)-(45)) with the
terms' float64 host laws (``forces_np``, ``stress``) and tests/reference.py, sharing nothing with the kernels."""

from __future__ import annotations

import numpy as np
import reference as ref


def central(f, x, d, h):
    """(f(x + h d) - f(x - h d)) / 2h."""
    return (f(x + h * d) - f(x - h * d)) / (2.0 * h)


def scatter3(n, idx, val):
    out = np.zeros((n, 3))
    np.add.at(out, idx, val)
    return out


# -- sheet terms ------------------------------------------------------------------------------------------------------
def plate_rate(plate, x, v):
    """The plate's damping rate per triangle: sum_k c_k (n . (v_k - v_0)), n the unit normal at ``x``."""
    tri = plate.triangles
    nn = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    n = nn / np.linalg.norm(nn, axis=1, keepdims=True)
    row = np.repeat(np.arange(plate.count), np.diff(plate.stencil_start))
    h = np.einsum("kj,kj->k", n[row], v[plate.stencil_node] - v[tri[row, 0]])
    return np.stack([np.bincount(row, h * plate.stencil_coef[:, c], minlength=plate.count) for c in range(3)], 1)


def plate_launch(plate, x, v, voigt, rest):
    """(forces [N], moment M = C (S - S0) [N]) of one plate launch with damping beta: the force of the moment
    M + beta C dS/dt, i.e. ``forces_np`` with the rest curvature moved by -beta dS/dt."""
    saved = plate.voigt, plate.rest_curvature
    try:
        plate.voigt = voigt
        plate.rest_curvature = rest - plate.damping * plate_rate(plate, x, v)
        f = plate.forces_np(x)
        plate.rest_curvature = rest
        m = plate.state_np(x)
    finally:
        plate.voigt, plate.rest_curvature = saved
    return f, m


def membrane_forces(mem, x, sigma):
    """-A P Dm^-T, P = F S, of every triangle with the stress ``sigma`` (f, 3), scattered on the nodes."""
    f1, f2 = mem._columns(x)
    p1 = sigma[:, 0:1] * f1 + sigma[:, 2:3] * f2
    p2 = sigma[:, 2:3] * f1 + sigma[:, 1:2] * f2
    di, a = mem.dm_inv, mem.area[:, None]
    h1 = -a * (p1 * di[:, 0, 0, None] + p2 * di[:, 0, 1, None])
    h2 = -a * (p1 * di[:, 1, 0, None] + p2 * di[:, 1, 1, None])
    tri = mem.triangles
    idx = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0]])
    return scatter3(len(x), idx, np.concatenate([h1, h2, -(h1 + h2)]))


def membrane_launch(mem, x, v, stiffness, node_law=None):
    """(forces, stress) of one membrane launch: the stress sigma(x) (smoothed where the term is) and the force of
    sigma + beta d(sigma)/dt; sigma is quadratic in x, so its rate along v is a central difference, exact for any
    step."""
    saved = mem.stiffness, None if mem.nodes is None else mem.nodes.node_law
    try:
        mem.stiffness = stiffness
        if node_law is not None:
            mem.nodes.node_law = node_law
        sigma = mem.stress(x)
        rate = 0.5 * (mem.stress(x + v) - mem.stress(x - v))
        f = membrane_forces(mem, x, sigma + mem.damping * rate)
    finally:
        mem.stiffness = saved[0]
        if saved[1] is not None:
            mem.nodes.node_law = saved[1]
    return f, sigma


# -- wind and contact ------------------------------------------------------------------------------------------------
def face_drag(faces, x, v, wind, half_rho_cd, half_rho_cf):
    """The pressure and skin-friction drag of every face (warpnet.cloth.wind), a third on each node."""
    a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
    cr = np.cross(x[b] - x[a], x[c] - x[a])
    twice = np.linalg.norm(cr, axis=1, keepdims=True)
    n = cr / twice
    vrel = (v[a] + v[b] + v[c]) / 3.0 - wind
    vn = np.einsum("ij,ij->i", vrel, n)[:, None]
    vt = vrel - vn * n
    f = -(half_rho_cd * 0.5 * twice * np.abs(vn) * vn) * n
    f -= (half_rho_cf * 0.5 * twice * np.linalg.norm(vt, axis=1, keepdims=True)) * vt
    return scatter3(len(x), np.concatenate([a, b, c]), np.concatenate([f, f, f]) / 3.0)


def shape_distance(shape, p):
    """(signed distance, outward unit normal) of point p to a Plane or a Sphere at rest."""
    if hasattr(shape, "radius"):
        d = p - np.asarray(shape.center, dtype=np.float64)
        r = np.linalg.norm(d)
        return r - shape.radius, d / r
    n = np.asarray(shape.normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    return p @ n - shape.offset, n


def collide(shapes, free, h, passes, x, v, dt):
    """The colliders' post-step (warpnet.cloth.colliders): every free node projected out of every static shape,
    its approaching normal velocity removed and its slip reduced by Coulomb friction, pass after pass."""
    x, v = x.copy(), v.copy()
    for i in np.flatnonzero(free):
        for _ in range(passes):
            touched = False
            for s in shapes:
                dn, n = shape_distance(s, x[i])
                if dn < h:
                    touched |= dn < 0.999999 * h
                    x[i] = x[i] + (h - dn) * n
                    vn = v[i] @ n
                    if vn < 0.0:
                        vt = v[i] - vn * n
                        speed, slip = np.linalg.norm(vt), s.friction * (-vn)
                        vt_new = vt * (1.0 - slip / speed) if speed > slip else np.zeros(3)
                        x[i] = x[i] + dt * (vt_new - vt)
                        v[i] = vt_new
            if not touched:
                break
    return x, v


# -- rollouts ---------------------------------------------------------------------------------------------------------
def network_forces(model, net, x, k, l0, j, rest_bend):
    """Edge and elbow forces of eqs. (15)-(22) with T = K (l - l0), M = J (phi - phi0) from the geometry."""
    ell, _ = ref.directors(net, x)
    moments = j * (np.pi - ref.angles(net, x) - rest_bend) if len(net.elbows) else np.zeros(0)
    return ref.rhs_scatter(net, x, k * (ell - l0), moments)


def rollout(model, x, v, steps, dt, *, forces, inv_mass=None, post=None):
    """Symplectic Euler of eqs. (42)-(43) in float64: V' = (V + dt (F/m + g)) / (1 + alpha dt) on free nodes,
    X' = X + dt V', then ``post(x, v)``; ``forces(x, v)`` the internal and external forces."""
    im = model.node_inv_mass.numpy().astype(np.float64) if inv_mass is None else inv_mass
    g = np.array(model.gravity, dtype=np.float64)
    free = (im > 0)[:, None]
    for _ in range(steps):
        v = np.where(free, (v + dt * (forces(x, v) * im[:, None] + g)) / (1.0 + model.damping * dt), 0.0)
        x = x + dt * v
        if post is not None:
            x, v = post(x, v)
    return x, v

"""Hostile inputs of the Simulator, the solver and its evaluations, and the non-finite guard."""

from __future__ import annotations

import numpy as np
from hostile_core import INF, NAN, Err, Ok, V, add, chain

# -- Simulator, solver and evaluations ----------------------------------------------------------------------------
G = "simulator and solver"


def _sim(m=None, **kw):
    import warpnet

    return warpnet.Simulator(m if m is not None else chain(), **{"dt": 1e-3, **kw})


def _solver(m):
    import warpnet

    return warpnet.SemiImplicitSolver(m)


def _evals(name, m, s):
    import warpnet

    return getattr(warpnet, name)(m, s)


add(
    G,
    "Simulator(a, state of a larger model)",
    lambda tmp: _sim(chain(3), state=chain(5).state()),
    Err((V,), r"state.positions has shape \(6,\), this model needs \(4,\)"),
)
add(
    G,
    "Simulator(a, state of a smaller model)",
    lambda tmp: _sim(chain(5), state=chain(3).state()),
    Err((V,), r"state.positions has shape \(4,\), this model needs \(6,\)"),
)
add(
    G,
    "Simulator(a, state with other elbows)",
    lambda tmp: _sim(chain(3), state=chain(3, elbows="none").state()),
    Err((V,), r"state.moments has shape \(0,\), this model needs \(2,\)"),
)
add(
    G,
    "Simulator(a, state = a dict)",
    lambda tmp: _sim(chain(3), state={"positions": 1}),
    Err((V,), r"state: expected a warpnet State"),
)
add(
    G,
    "Simulator(a, solver of b)",
    lambda tmp: _sim(chain(3), solver=_solver(chain(3))),
    Err((V,), r"solver: built for another Model"),
)
for label, v in [("nan", NAN), ("-1", -1.0), ("0", 0.0), ("inf", INF), ("1e-46", 1e-46), ("'fast'", "fast")]:
    add(G, f"Simulator dt = {label}", lambda tmp, v=v: _sim(dt=v), Err((V,), r"dt = "))
for label, v in [("0", 0), ("2.5", 2.5), ("True", True), ("10**12", 10**12)]:
    add(G, f"Simulator substeps = {label}", lambda tmp, v=v: _sim(substeps=v), Err((V,), r"substeps = "))
for label, v in [("-5", -5), ("2.5", 2.5), ("nan", NAN), ("'3'", "3")]:
    add(G, f"Simulator.run({label})", lambda tmp, v=v: _sim().run(v), Err((V,), r"frames = "))


def _step(ma, sa, sb, dt=1e-3):
    _solver(ma).step(sa, sb, dt)


add(
    G,
    "step(state of a larger model)",
    lambda tmp: _step(chain(3), chain(5).state(), chain(3).state()),
    Err((V,), r"state_in.positions has shape"),
)
add(
    G,
    "step(.., state_out of a smaller model)",
    lambda tmp: _step(chain(5), chain(5).state(), chain(3).state()),
    Err((V,), r"state_out.positions has shape"),
)


def _same(tmp):
    m = chain(3)
    s = m.state()
    _step(m, s, s)


add(G, "step(s, s)", _same, Err((V,), r"state_in and state_out are the same State"))


def _step_dt(v):
    m = chain(3)
    _step(m, m.state(), m.state(), v)


for label, v in [("nan", NAN), ("-1", -1.0), ("inf", INF)]:
    add(G, f"step dt = {label}", lambda tmp, v=v: _step_dt(v), Err((V,), r"dt = "))
add(
    G,
    "eval_forces(state of another model)",
    lambda tmp: _evals("eval_forces", chain(3), chain(6).state()),
    Err((V,), r"state.positions has shape"),
)
add(
    G,
    "eval_forces(larger model, smaller state)",
    lambda tmp: _evals("eval_forces", chain(6), chain(3).state()),
    Err((V,), r"state.positions has shape"),
)
add(
    G,
    "eval_rates(state of another model)",
    lambda tmp: _evals("eval_rates", chain(3), chain(6).state()),
    Err((V,), r"state.positions has shape"),
)
add(
    G,
    "refresh(state of another model)",
    lambda tmp: _solver(chain(3)).refresh(chain(6).state()),
    Err((V,), r"state.positions has shape"),
)
add(G, "Simulator.run(0)", lambda tmp: _sim().run(0), Ok(lambda r: r is None))


def _one_step(tmp):
    m = chain(3)
    a, b = m.state(), m.state()
    _step(m, a, b)
    return b.positions.numpy()


add(G, "one substep at rest stays at rest", _one_step, Ok(lambda x: np.allclose(x, chain(3).initial_positions)))

# -- the non-finite guard -----------------------------------------------------------------------------------------
G = "non-finite guard"
NF = r"^substep \d+, node \d+: "


def _nonfinite():
    from warpnet import NonFiniteStateError

    return (NonFiniteStateError,)


def _blowup(tmp, **kw):
    import warpnet

    m = warpnet.Model([[0.0, 0, 0], [1.0, 0, 0]], [[0, 1]], 1e-3, 1e9, device="cpu", pinned=[0], rest_lengths=[0.5])
    warpnet.Simulator(m, dt=1e-2, substeps=20, **kw).run(10)


class _NanForce:
    """A force term that writes nan at one node after a few calls."""

    def __init__(self, node, after=3):
        self.node, self.after, self.calls = node, after, 0

    def __call__(self, model, state, forces):
        import warp as wp

        self.calls += 1
        if self.calls > self.after:
            f = forces.numpy()
            f[self.node] = np.nan
            wp.copy(forces, wp.array(f, dtype=wp.vec3, device=forces.device))

    graph_capturable = False


def _term_blowup(tmp, node=2):
    import warpnet

    m = chain(4)
    s = warpnet.SemiImplicitSolver(m, force_terms=[_NanForce(node)])
    warpnet.Simulator(m, dt=1e-3, substeps=2, solver=s).run(5)


class _Watched:
    """A post-step term whose own per-node array turns nan at one node."""

    def __init__(self, model, node):
        import warp as wp

        self.arr = wp.zeros(model.node_count, dtype=wp.vec3, device=model.device)
        self.node, self.calls = node, 0
        self.watch = {"scratch": self.arr}

    graph_capturable = False

    def __call__(self, model, state_in, state_out, dt):
        import warp as wp

        self.calls += 1
        if self.calls > 2:
            a = np.zeros((model.node_count, 3))
            a[self.node] = np.inf
            wp.copy(self.arr, wp.array(a, dtype=wp.vec3, device=model.device))


def _watched_blowup(tmp):
    import warpnet

    m = chain(4)
    s = warpnet.SemiImplicitSolver(m, post_step=[_Watched(m, 3)])
    warpnet.Simulator(m, dt=1e-3, substeps=2, solver=s).run(5)


def _tension_overflow(tmp):
    import warpnet

    # T = K (l - l0) overflows float32 as the last node moves away at 1 km/s; every position stays finite
    v = [[0, 0, 0], [0, 0, 0], [1e3, 0, 0]]
    m = chain(2, edge_stiffness=2e38, rest_lengths=[1.0, 1.0], masses=1e30, velocities=v)
    warpnet.Simulator(m, dt=1e-3, substeps=4).run(2)


def _stable(tmp):
    import warpnet

    m = chain(4, gravity=(0, 0, -9.81), damping=1.0)
    sim = warpnet.Simulator(m, dt=1e-3, substeps=10)
    sim.run(5)
    return sim.state.positions.numpy()


add(G, "stiff spring, graph replay", lambda tmp: _blowup(tmp), Err(_nonfinite, NF + r".*reduce dt"))
add(G, "stiff spring, no graph", lambda tmp: _blowup(tmp, use_graph=False), Err(_nonfinite, NF))
add(G, "tension overflows float32 first", _tension_overflow, Err(_nonfinite, NF + r".*T of edges\[\d\]"))
add(G, "a force term writes nan at node 2", _term_blowup, Err(_nonfinite, r"^substep \d+, node 2: .*F = \[nan"))
add(
    G,
    "a term's watched array turns inf at node 3",
    _watched_blowup,
    Err(_nonfinite, r"^substep \d+, node 3: .*scratch"),
)


def _sheet(tmp):
    from warpnet.scenes import load_scene

    return load_scene("drape", {"network.nx": 5, "network.ny": 5}).build("cpu")


def _sheet_scan(tmp):
    """The guard's scan on a cloth whose membrane stress is nan at triangle 3, every position finite."""
    import warp as wp

    from warpnet.core.guard import describe_node, first_nonfinite_node

    model, _, sim = _sheet(tmp)
    a = sim.state.terms["membrane"].numpy()
    a[3] = np.nan
    sim.state.terms["membrane"].assign(a)
    node = first_nonfinite_node(model, sim.state, wp.zeros(3, dtype=wp.int32, device="cpu"))
    tri = model.terms[0].triangles[3].tolist()
    return node, tri, describe_node(model, sim.state, node)


def _sheet_state_without_terms(tmp):
    model, _, sim = _sheet(tmp)
    s = sim.state.clone()
    s.terms = {}
    return __import__("warpnet").eval_forces(model, s)


add(G, "a stable damped chain", _stable, Ok(lambda x: np.isfinite(x).all()))
add(
    G,
    "membrane stress nan at triangle 3 (scan)",
    _sheet_scan,
    Ok(lambda r: r[0] in r[1] and "membrane state of triangle 3" in r[2]),
)
add(
    G,
    "a cloth state without its sheet terms",
    _sheet_state_without_terms,
    Err((V,), r"state.terms\['membrane'\] missing, this model needs"),
)

# -- statics and stability ----------------------------------------------------------------------------------------
G = "statics and stability"


def _static(m=None, **kw):
    import warpnet

    return warpnet.solve_static(m if m is not None else chain(4, gravity=(0.0, 0.0, -9.81)), **kw)


def _limit(m, **kw):
    from warpnet.core.stability import critical_time_step

    return critical_time_step(m, **kw)


def _empty():
    import warpnet

    return warpnet.Model(np.zeros((0, 3)), np.zeros((0, 2), int), masses=1.0, edge_stiffness=1.0, device="cpu")


SS = r"^solve_static: "
for label, kw, pat in [
    ("max_iterations = 2.5", dict(max_iterations=2.5), SS + r"max_iterations = 2.5: expected an integer"),
    ("max_iterations = True", dict(max_iterations=True), SS + r"max_iterations = True: expected an integer"),
    ("max_iterations = 0", dict(max_iterations=0), SS + r"max_iterations = 0: must be >= 1"),
    ("load_steps = '3'", dict(load_steps="3"), SS + r"load_steps = '3': expected an integer"),
    ("tol = nan", dict(tol=NAN), SS + r"tol = nan: must be finite and > 0"),
    ("verbose = 'yes'", dict(verbose="yes"), SS + r"verbose = 'yes': expected True or False"),
]:
    add(G, f"solve_static({label})", lambda tmp, kw=kw: _static(**kw), Err((V,), pat))
add(
    G,
    "solve_static: no held node under gravity",
    lambda tmp: _static(chain(4, pinned=[], gravity=(0.0, 0.0, -9.81))),
    Err((V,), SS + r"no node is pinned or driven: under a net load of \[0.0, 0.0, -49.05.*\] N .* no static equil"),
)
add(
    G,
    "solve_static: a part with no held node",
    lambda tmp: _static(chain(4, edges=np.array([[0, 1], [2, 3], [3, 4]]), gravity=(0.0, 0.0, -9.81))),
    Err((V,), SS + r"nodes \[2, 3, 4\] \(3 of them\) form a part .* holds no pinned or driven node"),
)
add(
    G,
    "solve_static: singular tangent (zero stiffness)",
    lambda tmp: _static(chain(4, edge_stiffness=0.0, elbows="none", gravity=(0.0, 0.0, -9.81))),
    Err(
        (__import__("warpnet").core.equilibrium.StaticSolveError,),
        SS + r"the tangent stiffness is singular at iteration 1 .*: free node 1 has stiffness in 0 of 3 directions",
    ),
)
add(
    G,
    "solve_static: free and unloaded (legitimate)",
    lambda tmp: _static(chain(4, pinned=[], gravity=(0.0, 0.0, 0.0))).positions.numpy(),
    Ok(lambda x: np.allclose(x, chain(4).initial_positions)),
)
add(G, "critical_time_step: empty model", lambda tmp: _limit(_empty()), Ok(lambda r: r == INF))
add(G, "critical_time_step: empty model, exact", lambda tmp: _limit(_empty(), exact=True), Ok(lambda r: r == INF))
add(
    G,
    "critical_time_step: fully pinned, exact",
    lambda tmp: _limit(chain(3, pinned=[0, 1, 2, 3]), exact=True),
    Ok(lambda r: r == INF),
)
add(
    G,
    "critical_time_step: one edge, exact = closed form",
    lambda tmp: _limit(chain(1, edge_stiffness=4.0, masses=1.0), exact=True),
    Ok(lambda r: abs(r - 2.0 / np.sqrt(4.0)) < 1e-6),
)
add(
    G,
    "critical_time_step(exact='no')",
    lambda tmp: _limit(chain(3), exact="no"),
    Err((V,), r"^critical_time_step: exact = 'no': expected True or False"),
)

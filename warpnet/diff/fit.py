"""Fitting a cloth material to a target drape: :func:`fit_material`.

The loss is a function of the rollout's last frame (:mod:`warpnet.diff.targets`): the mean squared distance [m^2]
of the nodes to target positions, L = (1/n) sum_i |x_i - x_i*|^2 over the chosen nodes (default: the free ones);
the squared miss of a drape coefficient, L = (DC - DC*)^2; or the mean squared miss of a silhouette's radii [m^2].
Its gradient with respect to the positions seeds the adjoint of the rollout (:class:`~warpnet.diff.
DifferentiableSimulator`), which gives dL/d(device arrays); then the chain rule through the material's mapping onto
the arrays (:func:`~warpnet.diff.params.material_arrays`), differentiated by float64 central differences (it is
plain host arithmetic: products, square roots, 1/rho). The optimiser (scipy's L-BFGS-B) works on log(value), so
fields of different orders of magnitude move alike, within bounds.

What a drape can tell: at rest under gravity, a sheet is in balance between its internal forces and its weight,
so multiplying every stiffness and the areal density by one factor leaves the drape unchanged. Fit stiffnesses
with the density known, or the density with the stiffnesses known, not all of them at once.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from ..core.checks import count, positive
from ..core.stability import critical_time_step
from .params import assign_arrays, material_arrays, term
from .rollout import DifferentiableSimulator
from .targets import as_target

SCALE = "bending_scale"
"""A factor on every bending field of the starting material (bending_stiffness, bending_warp, bending_weft): one
number that keeps the ratio of the warp and weft rigidities, for a target of one number (a drape coefficient)."""
FIELDS = (
    "areal_density",
    "stretch_stiffness",
    "stretch_warp",
    "stretch_weft",
    "shear_stiffness",
    "bending_stiffness",
    "bending_warp",
    "bending_weft",
    SCALE,
)
"""What a fit can move: the :class:`~warpnet.ClothMaterial` fields, and :data:`SCALE`."""
ALIASES = {"density": "areal_density", "stretch": "stretch_stiffness", "shear": "shear_stiffness"}
ALIASES["bending"] = "bending_stiffness"
RESOLVED = {"stretch_warp": "warp", "stretch_weft": "weft", "shear_stiffness": "shear"}
"""Fields whose value, when not given, is a property of the material (the fit starts from it)."""


@dataclass
class FitResult:
    """What :func:`fit_material` found."""

    material: object
    """The fitted :class:`~warpnet.ClothMaterial` (its ``membrane_smoothing`` the number the fit used)."""
    values: dict
    """The fitted fields [SI] (``bending_scale``: the factor on the starting bending)."""
    loss: float
    """L at the fitted material [m^2; 1 for a drape coefficient]."""
    initial_loss: float
    """L at the starting material."""
    evaluations: int
    """Rollouts run (each a forward and a backward pass)."""
    success: bool
    message: str
    history: list = field(default_factory=list)
    """(values, L) of every evaluation."""
    target: str = "positions"
    """The target's kind: "positions", "drape_coefficient" or "silhouette"."""
    measured: list = field(default_factory=list)
    """What the target measured at every evaluation (``rms_m``; ``drape_coefficient`` for the silhouette kinds)."""

    @property
    def rms(self) -> float:
        """sqrt(L): the root-mean-square node distance [m] to target positions, the miss of the drape coefficient,
        the root-mean-square miss [m] of a silhouette's radii."""
        return math.sqrt(self.loss)

    @property
    def best(self) -> dict:
        """:attr:`measured` at the fitted material."""
        return self.measured[min(range(len(self.history)), key=lambda k: self.history[k][1])]


STALL = 6
"""Rollouts without a 0.1 % lower loss after which a fit stops (the float32 noise of a rollout has been reached)."""


class _Done(Exception):
    """Raised from inside the optimiser's loop to end a fit."""


def field_names(params) -> list[str]:
    names = [params] if isinstance(params, str) else list(params)
    if not names:
        raise ValueError(f"params: name at least one of {', '.join(FIELDS)}")
    out = []
    for p in names:
        name = ALIASES.get(p, p)
        if name not in FIELDS:
            raise ValueError(f"params: {p!r} is not a fittable field (one of {', '.join(FIELDS)} or {sorted(ALIASES)})")
        if name in out:
            raise ValueError(f"params: {p!r} given twice")
        out.append(name)
    others = [k for k in out if k.startswith("bending_") and k != SCALE]
    if SCALE in out and others:
        raise ValueError(f"params: {SCALE} multiplies every bending field; fit it without {', '.join(others)}")
    return out


def start_value(material, name: str) -> float:
    if name == SCALE:
        return 1.0
    v = getattr(material, name)
    if v is None:
        if name in RESOLVED:
            v = getattr(material, RESOLVED[name])
        else:  # bending_warp / bending_weft: the isotropic value
            v = material.bending_stiffness
    if not (v > 0.0 and math.isfinite(v)):
        raise ValueError(f"params: {name} starts at {v!r}; a fit needs a positive starting value")
    return float(v)


def check_scene(scene) -> None:
    """``ValueError`` naming the table of what in ``scene`` (a :class:`~warpnet.scenes.Scene`) a fit cannot take:
    the implicit integrator, self-contact, mesh colliders, a cloth without the sheet terms (bending != "plate")."""
    where = scene.source
    if scene.integrator.get("kind") == "implicit":
        raise ValueError(f"{where}: [integrator] kind = 'implicit' is not differentiable yet; use the explicit one")
    if scene.self_contact is not None:
        raise ValueError(
            f"{where}: [self_contact]: self-contact is not differentiable (its neighbour grid is rebuilt off the "
            "tape); remove the table or set enabled = false to fit"
        )
    mesh = next((k for k, c in enumerate(scene.colliders) if c["type"] == "mesh"), None)
    if mesh is not None:
        raise ValueError(
            f"{where}: [[colliders]][{mesh}] type = 'mesh': mesh colliders are not differentiable yet "
            "(plane, sphere, box and capsule are)"
        )
    if scene.material.bending != "plate":
        raise ValueError(
            f"{where}: [material].bending = {scene.material.bending!r}: a fit needs the sheet terms (bending = 'plate')"
        )


def _setup(scene_or_model, material, network, dt, substeps, frames, force_terms, post_step, device):
    """(model, network, material, dt, substeps, frames, force_terms, post_step) of a scene or a model."""
    if hasattr(scene_or_model, "build") and hasattr(scene_or_model, "material"):
        scene = scene_or_model
        check_scene(scene)
        built = scene.build(device)
        model, solver, sim = built
        network = built.cloth
        material = scene.material if material is None else material
        dt, substeps = sim.dt, sim.substeps
        frames = scene.frames if frames is None else frames
        force_terms, post_step = list(solver.force_terms), list(solver.post_step)
    else:
        model = scene_or_model
        if material is None or network is None or dt is None or frames is None:
            raise ValueError("fit_material(model, ...): give material=, network= (its ClothNetwork), dt= and frames=")
        substeps = 1 if substeps is None else substeps
    if term(model, "membrane") is None:
        raise ValueError(
            "fit_material: the model has no membrane term (build it with the sheet mapping, bending='plate')"
        )
    return model, network, material, dt, substeps, frames, force_terms, post_step


def fit_material(
    scene_or_model,
    target,
    params=("bending_stiffness",),
    *,
    material=None,
    network=None,
    dt: float | None = None,
    substeps: int | None = None,
    frames: int | None = None,
    force_terms=(),
    post_step=(),
    nodes=None,
    bounds: dict | None = None,
    checkpoint: int = 1,
    max_evaluations: int = 40,
    tol: float = 1e-8,
    progress: bool = True,
    device=None,
) -> FitResult:
    """Fit the ClothMaterial fields ``params`` so that the last frame of a rollout matches ``target``.

    Args:
        scene_or_model: a :class:`~warpnet.scenes.Scene` (its cloth, material, pins, colliders, wind, time step and
            duration are used) or a :class:`~warpnet.Model` built by ``network.model(material, ...)``.
        target: node positions (n, 3) [m] of the drape to match; or ``{"drape_coefficient": DC}``, ``{"silhouette":
            points (m, 2) [m]}`` (with options ``bins``, ``temperature``, ``per_edge``, ``center``), a target of
            :mod:`warpnet.diff.targets`, or a file (.json, .npy, .csv, USD: :func:`~warpnet.diff.targets.read_target`).
        params: fields to fit (:data:`FIELDS`; "bending", "stretch", "shear", "density" for short; ``bending_scale``,
            a factor on every bending field). A drape coefficient is one number: fit one field to it.
        material, network: the starting material and the :class:`~warpnet.ClothNetwork` (needed with a model;
            a scene's by default).
        dt, substeps, frames: substep [s], substeps per frame, frames (a scene's by default).
        force_terms, post_step: :class:`~warpnet.WindDrag` / :class:`~warpnet.Colliders` (with a model).
        nodes: the nodes a positions loss counts (default: the free ones).
        bounds: {field: (low, high)} [SI] (default: a factor 10 either side of the start).
        checkpoint: frames per recomputed segment of the backward pass.
        max_evaluations: most rollouts; tol: stop once an iteration lowers the loss by less than this fraction of
            its starting value.
        progress: a tqdm bar of the evaluations.

    The model is left with the fitted material's arrays.
    """
    names = field_names(params)
    model, network, material, dt, substeps, frames, force_terms, post_step = _setup(
        scene_or_model, material, network, dt, substeps, frames, force_terms, post_step, device
    )
    goal = as_target(target, network, nodes=nodes)
    if goal.kind == "drape_coefficient" and len(names) > 1:
        raise ValueError(f"params: a drape coefficient is one number and determines one field, not {len(names)}")
    goal.bind(model)
    mem = term(model, "membrane")
    if isinstance(material.membrane_smoothing, str) or mem.smoothing != material.membrane_smoothing:
        material = dataclasses.replace(material, membrane_smoothing=mem.smoothing)  # the weight frozen, as built
    start = np.array([start_value(material, k) for k in names])
    lo, hi = start / 10.0, start * 10.0
    for k, (a, b) in (bounds or {}).items():
        name = ALIASES.get(k, k)
        if name not in names:
            raise ValueError(f"bounds: {k!r} is not one of the fitted params {names}")
        j = names.index(name)
        lo[j], hi[j] = positive(f"bounds[{k!r}][0]", a), positive(f"bounds[{k!r}][1]", b)
        if not lo[j] < hi[j]:
            raise ValueError(f"bounds[{k!r}] = {(a, b)!r}: need low < high")
    start = np.clip(start, lo, hi)
    with_values = functools.partial(_with_values, material, names)
    _check_stability(model, network, with_values, names, lo, hi, positive("dt", dt))
    sim = DifferentiableSimulator(
        model,
        dt,
        count("substeps", substeps, minimum=1),
        force_terms=force_terms,
        post_step=post_step,
        checkpoint=checkpoint,
    )
    frames = count("frames", frames, minimum=1)
    max_evaluations = count("max_evaluations", max_evaluations, minimum=1)
    history, measured = [], []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=max_evaluations, desc="fitting", unit="rollout", dynamic_ncols=True)

    def evaluate(u):
        values = np.exp(u)
        assign_arrays(model, material_arrays(model, network, with_values(values)))
        x = sim.run(frames).positions.numpy().astype(np.float64)
        if not np.isfinite(x).all():
            raise FloatingPointError(
                f"fit_material: the rollout became non-finite at {dict(zip(names, values, strict=True))}"
            )
        loss, seed, what = goal.evaluate(x)
        g = sim.backward(positions=seed).params
        grad = np.array([v * _chain(model, network, with_values, values, j, g) for j, v in enumerate(values)])
        history.append((dict(zip(names, map(float, values), strict=True)), loss))
        measured.append(what)
        if bar is not None:
            bar.update(1)
            bar.set_postfix({k: f"{v:.4g}" for k, v in what.items()})
        if loss <= goal.floor:
            raise _Done("CONVERGED: the loss is at the float32 resolution of the rollout")
        best = [h[1] for h in history]
        if len(best) > STALL and min(best[-STALL:]) >= (1.0 - 1e-3) * min(best[:-STALL]):
            raise _Done(f"STALLED: {STALL} rollouts without lowering the loss by 0.1 %")
        if len(history) >= max_evaluations:  # L-BFGS-B's maxfun does not count its line searches' extra calls
            raise _Done(f"STOPPED: max_evaluations = {max_evaluations} rollouts reached")
        return loss, grad

    from scipy.optimize import minimize

    u0 = np.log(start)
    cache = {}
    scale = []

    def fun(u):
        key = tuple(u)
        if key not in cache:
            cache.clear()
            loss, grad = evaluate(u)
            if not scale:  # the loss relative to its start: L-BFGS-B's tolerances are for values of order one
                scale.append(loss if loss > 0.0 else 1.0)
            cache[key] = (loss / scale[0], grad / scale[0])
        return cache[key]

    try:
        fun(u0)
        res = minimize(
            fun,
            u0,
            jac=True,
            method="L-BFGS-B",
            bounds=list(zip(np.log(lo), np.log(hi), strict=True)),
            options=dict(maxfun=max_evaluations - 1, ftol=tol, gtol=1e-12),
        )
        success, message = bool(res.success), str(res.message)
    except _Done as done:
        success, message = str(done).startswith("CONVERGED"), str(done)
    finally:
        if bar is not None:
            bar.close()
    loss0 = history[0][1]
    best = min(history, key=lambda h: h[1])
    fitted = with_values([best[0][k] for k in names])
    assign_arrays(model, material_arrays(model, network, fitted))
    return FitResult(
        material=fitted,
        values=best[0],
        loss=best[1],
        initial_loss=loss0,
        evaluations=len(history),
        success=success,
        message=message,
        history=history,
        target=goal.kind,
        measured=measured,
    )


def _with_values(material, names, values):
    """``material`` with the fields ``names`` set to ``values`` (:data:`SCALE` multiplying its bending fields)."""
    change = {}
    for name, v in zip(names, map(float, values), strict=True):
        if name == SCALE:
            for k in ("bending_stiffness", "bending_warp", "bending_weft"):
                if getattr(material, k) is not None:
                    change[k] = v * getattr(material, k)
        else:
            change[name] = v
    return dataclasses.replace(material, **change)


def _chain(model, network, with_values, values, j: int, grads: dict) -> float:
    """dL/d(values[j]) = sum over the parameter arrays of <dL/d(array), d(array)/d(values[j])>, the second by a
    float64 central difference of the material's mapping (relative step 1e-6)."""
    h = 1e-6 * values[j]
    step = np.zeros(len(values))
    step[j] = h
    plus = material_arrays(model, network, with_values(values + step))
    minus = material_arrays(model, network, with_values(values - step))
    return float(sum(np.sum(grads[k] * (plus[k] - minus[k])) for k in plus if k in grads) / (2.0 * h))


def _check_stability(model, network, with_values, names, lo, hi, dt: float) -> None:
    """dt within the explicit limit at the stiffest corner of the bounds (stiffnesses high, density low): the
    Gershgorin bound, and where dt exceeds it the exact limit (networks up to 10^4 nodes, as scenes do). The model
    is left with the bounds' geometric middle."""
    corner = np.where([k == "areal_density" for k in names], lo, hi)
    assign_arrays(model, material_arrays(model, network, with_values(corner)))
    try:
        limit = critical_time_step(model)
        if dt > limit and model.node_count <= 10_000:
            limit = critical_time_step(model, exact=True)
    finally:
        assign_arrays(model, material_arrays(model, network, with_values(np.sqrt(lo * hi))))
    if dt > limit:
        what = ", ".join(f"{k} = {v:.4g}" for k, v in zip(names, corner, strict=True))
        raise ValueError(
            f"dt = {dt:.4g} s exceeds the explicit stability limit {limit:.4g} s at the bounds' stiffest corner "
            f"({what}); narrow the bounds or take smaller substeps"
        )

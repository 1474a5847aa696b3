"""The implicit integrator against the explicit one on the built-in scenes, in one run: accuracy and wall time.

    python benchmarks/bench_implicit.py --sizes 32 64 --json docs/data/implicit_cpu.json      # ~15 min, 2 cores
    python benchmarks/bench_implicit.py --sizes 8 --frames 3 --scenes drape                  # seconds (the test)

For each scene and size: the explicit integrator (symplectic Euler) at 0.5, 0.35 and 0.25 of the scene's exact
explicit stability limit (Lanczos, ``critical_time_step(exact=True)``; the bound above 10,000 nodes), then the
implicit one (:class:`~warpnet.integrators.ImplicitSolver`) at each ``--configs`` entry. Every run is measured
against the explicit run at 0.5 of the limit (the reference): RMS of the node positions at the end [mm], and for
the drape its coefficient (``drape_common.drape_coefficient``). The explicit runs at 0.35 and 0.25 give the
reference's own spread: how much the result moves when nothing but the explicit step changes (the drape folds
differently; it is a chaotic motion). Wall time is the thread's CPU time on the CPU (Warp runs CPU kernels on the
calling thread), each run after one untimed warm-up frame (compilation, graph capture); the ratio is against the
reference's.

Scenes: ``drape`` (3 s, with and without self-contact), ``hanging-cloth`` and ``curtain`` (1 s, with the scene's
own terms). A config is ``STEPS:SCHEME:TOL`` (steps per 1/30 s frame, euler | bdf2, CG tolerance).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
import timing  # noqa: E402
from drape_common import drape_coefficient  # noqa: E402

from warpnet.cloth.self_contact import SelfContact  # noqa: E402
from warpnet.core.sim import Simulator  # noqa: E402
from warpnet.core.solver import SemiImplicitSolver  # noqa: E402
from warpnet.core.stability import critical_time_step  # noqa: E402
from warpnet.integrators import ImplicitSolver  # noqa: E402
from warpnet.io.files import write_text  # noqa: E402
from warpnet.scenes import builtin_scene  # noqa: E402

FPS = 30.0
DURATION = {"drape": 3.0, "hanging-cloth": 1.0, "curtain": 1.0}
FRACTIONS = (0.5, 0.35, 0.25)


def _terms(solver, self_contact: bool):
    """The scene's force and post-step terms, with or without its self-contact."""
    if self_contact:
        return solver.force_terms, solver.post_step
    forces = [t for t in solver.force_terms if not isinstance(t, SelfContact)]
    post = [t for t in solver.post_step if not isinstance(getattr(t, "__self__", None), SelfContact)]
    return forces, post


def _run(model, solver, dt: float, substeps: int, frames: int) -> tuple[np.ndarray, float]:
    sim = Simulator(model, dt=dt, substeps=substeps, solver=solver)
    sim.advance()  # warm-up: compilation and the graph capture of the next frame
    sim.state.assign(model.state())
    sim.frame, sim.time = 0, 0.0
    if hasattr(solver, "cg_stats"):
        solver._cg.stats.zero_()  # the warm-up frame's solves left out
    t = timing.measure(lambda: sim.run(frames), model.device, repeats=1)  # the work clock: thread CPU time on the CPU
    return sim.state.positions.numpy().astype(np.float64), t.work[0]


def case(scene_name: str, n: int, self_contact: bool, configs: list, frames: int | None, device) -> list:
    """Every run of one scene at n x n (module docstring), as rows of dicts."""
    sc = builtin_scene(scene_name, {"network.nx": n, "network.ny": n, "integrator.dt": "auto"})  # any size builds
    model, solver, _ = sc.build(device)
    forces, post = _terms(solver, self_contact)
    frames = frames or round(DURATION[scene_name] * FPS)
    limit = critical_time_step(model, exact=model.node_count <= 10_000)
    base = dict(scene=scene_name, n=n, nodes=model.node_count, self_contact=self_contact, frames=frames)
    runs = []
    for frac in FRACTIONS:
        substeps = math.ceil(1.0 / (FPS * frac * limit))
        explicit = SemiImplicitSolver(model, force_terms=forces, post_step=post)
        runs.append((dict(integrator="explicit", limit_fraction=frac, substeps_per_frame=substeps), explicit, substeps))
    for spec in configs:
        steps, scheme, tol = spec.split(":")
        imp = ImplicitSolver(model, force_terms=forces, post_step=post, scheme=scheme, tol=float(tol))
        runs.append(
            (dict(integrator="implicit", scheme=scheme, tol=float(tol), substeps_per_frame=int(steps)), imp, int(steps))
        )
    rows, ref = [], None
    for info, solver_k, substeps in runs:
        x, wall = _run(model, solver_k, 1.0 / (FPS * substeps), substeps, frames)
        if ref is None:
            ref, ref_wall = x, wall
        r = dict(base, **info, wall_s=wall, wall_vs_reference=wall / ref_wall, finite=bool(np.isfinite(x).all()))
        r["rms_vs_reference_mm"] = 1e3 * float(np.sqrt(np.mean(np.sum((x - ref) ** 2, axis=1))))
        if scene_name == "drape":
            r["drape_coefficient"] = drape_coefficient(x)
        if hasattr(solver_k, "cg_stats"):
            r["cg"] = solver_k.cg_stats()
        rows.append(r)
        print(_line(r), flush=True)
    return rows


def _line(r: dict) -> str:
    what = (
        f"explicit {r['limit_fraction']:.2f} x limit"
        if r["integrator"] == "explicit"
        else (f"implicit {r['scheme']} tol {r['tol']:.0e}")
    )
    dc = f" DC {r['drape_coefficient']:.4f}" if "drape_coefficient" in r else ""
    cg = f" CG {r['cg']['iterations_mean']:.1f} (max {r['cg']['iterations_max']})" if "cg" in r else ""
    return (
        f"{r['scene']:13s} {r['n']:4d} sc={int(r['self_contact'])} {what:28s} {r['substeps_per_frame']:5d}/frame "
        f"wall {r['wall_s']:7.2f} s ({r['wall_vs_reference']:.2f}x) RMS {r['rms_vs_reference_mm']:7.1f} mm{dc}{cg}"
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--device", default="cpu")
    p.add_argument("--scenes", nargs="*", default=["drape", "hanging-cloth", "curtain"])
    p.add_argument("--sizes", type=int, nargs="*", default=[32, 64])
    p.add_argument("--configs", nargs="*", default=["5:euler:1e-2", "10:euler:1e-2", "10:bdf2:1e-2"])
    p.add_argument("--frames", type=int, default=None, help="frames per run (default: the scene's duration)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    doc = dict(machine=common.machine_info(args.device), source=common.source_info(), argv=sys.argv[1:], rows=[])
    for n in args.sizes:
        for name in args.scenes:
            for contact in (False, True) if name == "drape" else (True,):
                doc["rows"] += case(name, n, contact, args.configs, args.frames, args.device)
                if args.json:  # after every case: a long run keeps what it has done
                    write_text(args.json, json.dumps(doc, indent=1), overwrite=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

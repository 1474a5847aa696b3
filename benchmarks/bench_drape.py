"""The built-in ``drape`` scene at a chosen resolution: per-substep time with and without self-contact, the
penetration bound (no node inside a collider by more than 1 % of the contact thickness at any frame end) and the
self-contact bound (no two non-adjacent nodes closer than half the self-contact thickness at the end).

    python benchmarks/bench_drape.py --device cuda:0 --resolution 256 --out out/
    python benchmarks/bench_drape.py --device cpu --resolution 64 --frames 30

Writes ``drape_<n>.npz`` (final positions, faces) and ``drape_<n>.json`` (timings, bounds) to ``--out``; render the
npz with ``python benchmarks/render_drape.py``. Timings exclude the per-frame checks (synchronised around
``Simulator.advance`` only); quote them as medians over frames.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402
import timing  # noqa: E402

from warpnet.cloth.colliders import Colliders  # noqa: E402
from warpnet.cloth.self_contact import SelfContact  # noqa: E402
from warpnet.core.sim import Simulator  # noqa: E402
from warpnet.core.solver import SemiImplicitSolver  # noqa: E402
from warpnet.scenes import builtin_scene  # noqa: E402
from warpnet.scenes.run import prepare_run  # noqa: E402


def _scene(resolution: int):
    """The built-in drape at ``resolution`` x ``resolution``, its substeps scaled as ``warpnet run --resolution``."""
    return prepare_run(builtin_scene("drape"), resolution=resolution)[0]


def run(resolution: int, device: str, frames: int | None, self_contact: bool) -> dict:
    sc = _scene(resolution)
    model, solver, sim = sc.build(device)
    if not self_contact:
        terms = [t for t in solver.force_terms if not isinstance(t, SelfContact)]
        post = [t for t in solver.post_step if not isinstance(getattr(t, "__self__", None), SelfContact)]
        solver = SemiImplicitSolver(model, force_terms=terms, post_step=post)
        sim = Simulator(model, dt=sim.dt, substeps=sim.substeps, solver=solver)
    colliders = next(t for t in solver.post_step if isinstance(t, Colliders))
    contact = next((t for t in solver.force_terms if isinstance(t, SelfContact)), None)
    n_frames = sc.frames if frames is None else frames
    thickness = float(np.min(colliders.thickness.numpy()))
    worst = [0.0]

    def check():  # after every frame, outside the timing
        worst[0] = max(worst[0], float(colliders.penetration(sim.state).max()))

    frames_s = timing.measure(sim.advance, model.device, repeats=n_frames, after=check).wall
    times, worst = [t / sim.substeps for t in frames_s], worst[0]
    x = sim.state.positions.numpy().astype(np.float64)
    out = dict(
        resolution=resolution,
        device=str(model.device),
        self_contact=self_contact,
        frames=n_frames,
        substeps_per_frame=sim.substeps,
        dt=sim.dt,
        **model.sizes(),
        us_per_substep_median=1e6 * float(np.median(times[1:] or times)),
        us_per_substep_first_frame=1e6 * times[0],
        max_penetration_over_thickness=worst / thickness,
        penetration_bound_ok=bool(worst <= 0.01 * thickness),
    )
    if contact is not None:
        try:
            from scipy.spatial import cKDTree

            h = float(contact.thickness)
            pairs = cKDTree(x).query_pairs(0.5 * h, output_type="ndarray")
            joined = set(map(tuple, model.edges.tolist()))
            bad = [p for p in np.sort(pairs, axis=1).tolist() if tuple(p) not in joined] if len(pairs) else []
            out["self_contact_pairs_closer_than_half_thickness"] = len(bad)
        except ImportError:
            pass
    out["_positions"], out["_faces"] = x, model.faces
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--resolution", type=int, default=64)
    ap.add_argument("--frames", type=int, default=None, help="default: the scene's whole 3 s")
    ap.add_argument("--only", choices=["with", "without"], default=None, help="run one variant only")
    ap.add_argument("--out", default=".")
    args = ap.parse_args(argv)
    wp.config.quiet = True
    print(common.machine_line(args.device), flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    variants = [False, True] if args.only is None else [args.only == "with"]
    for sc in variants:
        r = run(args.resolution, args.device, args.frames, sc)
        x, f = r.pop("_positions"), r.pop("_faces")
        if sc or args.only == "without":
            np.savez_compressed(out / f"drape_{args.resolution}.npz", positions=x, faces=f)
        results.append(r)
        print(json.dumps(r), flush=True)
    (out / f"drape_{args.resolution}.json").write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

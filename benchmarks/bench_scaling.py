"""How the default cloth sheet scales: scene build time, device memory, time per substep and per simulated second,
from small sheets to the largest that fits.

For each size n the built-in scene (default: the drape, an n x n grid, its terms and self-contact,
``[integrator].dt = "auto"``: symplectic Euler at half the explicit limit) is built on ``--device`` (wall clock of
``Scene.build``, the device memory Warp's pool holds after it), then ``--substeps`` substeps at the scene's dt are
timed as one captured frame (CUDA) or one call (CPU): ``--repeats`` replays after one untimed warm-up, median. Per
simulated second = the substep's time / dt (the scene's substeps are dt-bound and grow with n). Per node and per
substep: the cost each node pays, whose growth with n shows where the device saturates. The reference column is the
smallest size's: a ratio of the per-node cost against it (1 = perfect scaling). Wall clock on CUDA, thread CPU time
on the CPU (benchmarks/timing.py). A size the device cannot hold is recorded with its error and the run goes on.

    python benchmarks/bench_scaling.py 64 128 256 512 1024 2048 --device cuda:0 --out DIR      # GPU
    python benchmarks/bench_scaling.py 64 128 256 --device cpu --out DIR                       # CPU
    python benchmarks/bench_scaling.py 6 8 --substeps 2 --repeats 1                             # seconds
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys
import time
from pathlib import Path

import warp as wp

wp.config.quiet = True
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402
import timing  # noqa: E402

from warpnet.core.sim import Simulator  # noqa: E402
from warpnet.scenes import builtin_scene  # noqa: E402


def measure(scene_name: str, n: int, substeps: int, repeats: int, device) -> dict:
    """Build time, memory and substep times of the scene at n x n (module docstring)."""
    dev = wp.get_device(device)
    pool = dev.is_cuda and wp.is_mempool_enabled(dev)
    scene = builtin_scene(scene_name, {"network.nx": n, "network.ny": n, "integrator.dt": "auto"})
    gc.collect()
    wp.synchronize_device(dev)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    t0 = time.perf_counter()
    model, solver, sim = scene.build(dev)
    wp.synchronize_device(dev)
    build_s = time.perf_counter() - t0
    out = dict(n=n, nodes=model.node_count, build_s=build_s, dt=sim.dt, scene_substeps_per_frame=sim.substeps)
    out["rss_growth_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - rss0
    out["device_bytes"] = wp.get_mempool_used_mem_current(dev) if pool else None
    timed = Simulator(model, dt=sim.dt, substeps=substeps, solver=solver, check_finite=False)
    t = timing.measure(timed.advance, dev, repeats=repeats, warmup=1)
    per_substep = t.median() / substeps
    out.update(substeps_timed=substeps, repeats=repeats, us_per_substep=1e6 * per_substep)
    out["s_per_simulated_s"] = per_substep / sim.dt
    out["ns_per_node_substep"] = 1e9 * per_substep / model.node_count
    out["device_high_bytes"] = wp.get_mempool_used_mem_high(dev) if pool else None
    del timed, sim, solver, model
    gc.collect()
    return out


def table(rows: list[dict]) -> str:
    """The Markdown table of the rows, per size."""
    ref = next((r["ns_per_node_substep"] for r in rows if "error" not in r), None)
    head = (
        "| n^2 | nodes | build [s] | device [MiB] (B/node) | substeps a frame | us / substep | ns / node / substep "
        "| vs the smallest | s / simulated s |"
    )
    lines = [head, "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['n']}^2 | | | | | | | | {r['error']} |")
            continue
        mem = (
            "-"
            if r["device_bytes"] is None
            else f"{r['device_bytes'] / 2**20:.0f} ({r['device_bytes'] / r['nodes']:.0f})"
        )
        lines.append(
            f"| {r['n']}^2 | {r['nodes']:,} | {r['build_s']:.2f} | {mem} | {r['scene_substeps_per_frame']} | "
            f"{r['us_per_substep']:.1f} | {r['ns_per_node_substep']:.2f} | {r['ns_per_node_substep'] / ref:.2f} | "
            f"{r['s_per_simulated_s']:.2f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sizes", type=int, nargs="+", help="sheet sizes n (n x n nodes)")
    ap.add_argument("--scene", default="drape", help="a built-in grid scene (default: drape)")
    ap.add_argument("--substeps", type=int, default=50, help="substeps of the timed frame (default 50)")
    ap.add_argument("--repeats", type=int, default=5, help="timed replays (default 5)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=None, help="folder for bench_scaling.json")
    args = ap.parse_args(argv)
    if any(n < 2 for n in args.sizes):
        ap.error(f"sizes = {args.sizes}: every size must be >= 2")
    if args.substeps < 1 or args.repeats < 1:
        ap.error(f"--substeps = {args.substeps}, --repeats = {args.repeats}: both must be >= 1")
    dev = wp.get_device(args.device)
    print(f"{common.machine_line(dev)}; scene {args.scene}, {args.substeps} substeps x {args.repeats}", flush=True)
    rows = []
    for n in args.sizes:
        try:
            rows.append(measure(args.scene, n, args.substeps, args.repeats, dev))
        except (RuntimeError, MemoryError) as exc:  # the device or host could not hold it: say so and go on
            rows.append(dict(n=n, error=f"{type(exc).__name__}: {str(exc).splitlines()[0][:120]}"))
            gc.collect()
        print(table(rows).splitlines()[-1], flush=True)
        doc = dict(
            benchmark="bench_scaling",
            command=common.command_line(sys.argv if argv is None else ["bench_scaling.py", *argv]),
            machine=common.machine_info(dev),
            source=common.source_info(),
            scene=args.scene,
            rows=rows,
        )
        if args.out:  # after every size: a long run keeps what it has done
            common.publish(doc, args.out, "bench_scaling.json")
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Host time of building a cloth scene, stage by stage, at the sheet sizes given on the command line.

The stages are those of ``Scene.build`` for the built-in drape (an n x n grid, membrane triangles with node-smoothed
yarn strain and plate bending, the ball and the floor, self-contact), each timed on its own from the previous
stage's result, plus builders the drape does not use but large meshes do: the elbow list of the legacy edge/elbow
mapping (``enumerate_elbows``, all pairs), the Morton renumbering of a shuffled copy of the grid (``reorder``, what
``from_mesh`` does to an imported mesh), the elements' node sets (``element_nodes``, the sparsity pattern of the
exact stability limit and of ``solve_static``) and the load of the sheet written as a USD mesh (``from_mesh``: read,
weld, renumber, edges). "scene build" is the whole ``builtin_scene(...).build(device)`` with ``[integrator].dt =
"auto"`` (the file's fixed substeps are too large a step above 64^2). Medians of ``--repeats`` runs of the
wall-clock time, of the process's CPU time and of the CPU time spent inside Warp kernel launches on host threads
(seconds). The launches are the part of a stage that runs on every core (the build kernels launch in chunks on all
of them); the rest of its CPU time is serial host work, so that on c free cores a stage takes about
(cpu - kernels) + kernels / c. The table is printed and, with ``--out``, the results written as JSON.

    python benchmarks/bench_build.py 64 128 256 --repeats 3 --out DIR
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import warp as wp

wp.config.quiet = True
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import common  # noqa: E402
import timing  # noqa: E402

from warpnet.cloth.mesh import triangles as split_triangles  # noqa: E402
from warpnet.cloth.mesh_io import from_mesh  # noqa: E402
from warpnet.cloth.ordering import reorder  # noqa: E402
from warpnet.cloth.shell import warp_directions  # noqa: E402
from warpnet.core.model import Model  # noqa: E402
from warpnet.core.stability import critical_time_step  # noqa: E402
from warpnet.core.terms.membrane import Membrane  # noqa: E402
from warpnet.core.terms.plate import PlateBending  # noqa: E402
from warpnet.core.terms.plate_operator import plate_operator  # noqa: E402
from warpnet.core.topology import enumerate_elbows  # noqa: E402
from warpnet.io.usd import UsdExporter  # noqa: E402
from warpnet.scenes import builtin_scene  # noqa: E402

STAGES = (
    "grid",
    "pins",
    "directions",
    "membrane",
    "plate_operator",
    "plate",
    "model",
    "membrane rows",
    "plate rows",
    "stability",
    "scene build",
    "elbows (all)",
    "morton reorder",
    "element nodes",
    "mesh load",
)
"""The timed stages, in the table's order (``plate`` includes ``plate_operator``, ``stability`` the two rows)."""


class _LaunchClock:
    """The CPU seconds that the threads of this process spend inside ``wp.launch`` while it is active (every
    package module launches through the ``warp`` module's attribute, which this replaces)."""

    def __init__(self):
        self.total = 0.0
        self._lock = threading.Lock()
        self._launch = wp.launch

    def __enter__(self):
        wp.launch = self._timed_launch
        return self

    def __exit__(self, *exc):
        wp.launch = self._launch

    def _timed_launch(self, *args, **kwargs):
        t = time.thread_time()
        try:
            return self._launch(*args, **kwargs)
        finally:
            with self._lock:
                self.total += time.thread_time() - t


def _timed(fn, repeats: int):
    """((median wall-clock seconds, median process CPU seconds, median CPU seconds in kernel launches) of ``repeats``
    calls of ``fn``, its last result).

    On a shared machine the process's CPU time is the fairer clock (it leaves out the time given to others); it
    counts every thread of the process, so work on several threads shows more CPU than wall time."""
    kernels = []

    def run():
        with _LaunchClock() as clock:
            out = fn()
        kernels.append(clock.total)
        return out

    t = timing.measure(run, repeats=repeats, cpu="process")  # host time: no device synchronisation
    return (t.median("wall"), t.median("cpu"), timing.median(kernels)), t.result


def _mesh_file(cloth, folder: str) -> str:
    """The sheet ``cloth`` written as a USD mesh (its quads, points at rest) in ``folder``."""
    path = str(Path(folder) / "sheet.usdc")
    UsdExporter(path, topology_points=cloth.positions, faces=cloth.faces, write_curves=False).close()
    return path


def time_stages(scene_name: str, n: int, repeats: int, device) -> dict:
    """{stage: median seconds} of building scene ``scene_name`` at n x n nodes on ``device``."""
    scene = builtin_scene(scene_name, {"network.nx": n, "network.ny": n, "integrator.dt": "auto"})
    mat = scene.material
    out = {}
    out["grid"], cloth = _timed(scene.cloth, repeats)
    out["pins"], pins = _timed(lambda: scene.pinned_nodes(cloth), repeats)
    x = cloth.positions
    fixed = np.zeros(cloth.node_count, dtype=bool)
    fixed[pins] = True
    tri = split_triangles(cloth.faces, cloth.node_count).astype(np.int64)
    out["directions"], dirs = _timed(lambda: warp_directions(cloth, mat), repeats)

    def membrane():
        return Membrane(
            x,
            tri,
            mat.membrane_stiffness(),
            dirs,
            damping=mat.stretch_damping,
            smoothing=mat.membrane_smoothing,
        )

    out["membrane"], mem = _timed(membrane, repeats)
    out["plate_operator"], _ = _timed(lambda: plate_operator(x, tri, dirs, fixed), repeats)
    rig = mat.bending_rigidity()
    out["plate"], plate = _timed(lambda: PlateBending(x, tri, rig, dirs, fixed, damping=mat.bending_damping), repeats)

    def model():
        return Model.from_arrays(
            x, cloth.edges, cloth.masses(mat), 0.0, 0.0, "none", device, pinned=pins, terms=[mem, plate]
        )

    out["model"], mdl = _timed(model, repeats)
    out["membrane rows"], _ = _timed(lambda: mem.stiffness_rows(x), repeats)
    out["plate rows"], _ = _timed(lambda: plate.stiffness_rows(x), repeats)
    out["stability"], _ = _timed(lambda: critical_time_step(mdl), repeats)
    out["scene build"], _ = _timed(lambda: scene.build(device), repeats)
    out["elbows (all)"], _ = _timed(lambda: enumerate_elbows(x, cloth.edges, "all"), repeats)
    perm = np.random.default_rng(0).permutation(cloth.node_count)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    shuffled = (x[perm], inv[cloth.edges], inv[cloth.faces])
    out["morton reorder"], _ = _timed(lambda: reorder(*shuffled), repeats)
    out["element nodes"], _ = _timed(lambda: (mem.element_nodes(), plate.element_nodes()), repeats)
    with tempfile.TemporaryDirectory() as folder:
        path = _mesh_file(cloth, folder)
        out["mesh load"], _ = _timed(lambda: from_mesh(path), repeats)
    return out


def table(sizes: list[int], results: dict) -> str:
    """The Markdown table of ``results`` {n: {stage: (wall, cpu, kernels) seconds}}: wall (cpu, of which in kernel
    launches) per stage and size."""
    head = " | ".join(f"{n}^2 wall (cpu, kernels) [s]" for n in sizes)
    lines = [f"| stage | {head} |", "|---|" + "---:|" * len(sizes)]
    for stage in STAGES:
        cells = (f"{results[n][stage][0]:.3f} ({results[n][stage][1]:.3f}, {results[n][stage][2]:.3f})" for n in sizes)
        lines.append(f"| {stage} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sizes", type=int, nargs="+", help="sheet sizes n (n x n nodes)")
    ap.add_argument("--scene", default="drape", help="a built-in grid scene (default: drape)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=None, help="folder for bench_build.json")
    args = ap.parse_args(argv)
    if any(n < 2 for n in args.sizes):
        ap.error(f"sizes = {args.sizes}: every size must be >= 2")
    if args.repeats < 1:
        ap.error(f"--repeats = {args.repeats}: must be >= 1")
    dev = wp.get_device(args.device)
    info = common.machine_info(dev)
    print(f"{common.machine_line(dev)}; scene {args.scene}, {args.repeats} repeats")
    # a build at 4^2 first: the kernels are compiled or loaded before any stage is timed
    builtin_scene(args.scene, {"network.nx": 4, "network.ny": 4, "integrator.dt": "auto"}).build(dev)
    results = {}
    for n in args.sizes:
        results[n] = time_stages(args.scene, n, args.repeats, dev)
        wall, cpu, kernels = results[n]["scene build"]
        print(f"# {n}^2: scene build {wall:.3f} s ({cpu:.3f} s CPU, {kernels:.3f} s of it in kernels)", flush=True)
    print(table(args.sizes, results))
    doc = dict(
        benchmark="bench_build",
        command=common.command_line(sys.argv if argv is None else ["bench_build.py", *argv]),
        machine=info,
        source=common.source_info(),
        scene=args.scene,
        repeats=args.repeats,
        unit="s, [wall clock, process CPU time, CPU time in Warp kernel launches], medians",
        stages=list(STAGES),
        results={str(n): results[n] for n in args.sizes},
    )
    if args.out:
        common.publish(doc, args.out, "bench_build.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

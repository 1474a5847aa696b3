"""The drape coefficient (Cusick) of the built-in drape scene on grids, turned lattices and irregular Delaunay
meshes of the same resolution, with the settling of the sheet and its fold count.

Each case is the scene of ``warpnet/scenes/drape.toml`` (1 m square over a 0.3 m sphere on the ground) with its
network replaced: "grid" = the scene's own grid at n x n nodes; "lattice-A" = a square lattice of spacing
h = 1 / (n - 1) turned by A degrees inside the same square outline (regular nodes along the outline), Delaunay;
"irregular-S" = the grid's nodes jittered by up to 0.3 h (seed S, outline kept), Delaunay. The substeps scale
with h as the scene's (400 per frame at n = 64: dt about half the grid's explicit limit), and more where a mesh's
limit asks for them (dt at most half of ``warpnet.critical_time_step``). The self-contact thickness is either the
scene's ``"auto"`` (0.85 x the network's median edge length, which counts a Delaunay mesh's diagonals) or ``"h"``:
0.85 h for every mesh, h = sqrt(2 A / triangles), the edge of a grid of the same triangle count (exactly
1 / (n - 1) for the scene's grid).

Drape coefficient DC = (A_shadow - pi r^2) / (A_sheet - pi r^2), r = 0.3 m the sphere's radius (the support),
A_shadow the area of the union of the cloth's triangles projected on the floor (rasterized at 1 mm, so it does
not depend on the node density). Folds: the peaks (prominence >= 1 cm) of the shadow's outer radius over
720 azimuths, smoothed over 5 degrees. The sheet runs for ``--duration`` s; DC, fold count and kinetic energy are
recorded each ``--every`` s, so the table says whether it was at rest when measured.

    python benchmarks/cloth_drape.py --n 16 --cases grid irregular-7 --json out.json   # one process, serial
    python benchmarks/cloth_drape.py --n 32 64 --cases grid irregular-7 irregular-1 lattice-30 --jobs 8 --json r.json
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from warpnet.cloth.measure import fold_count, projected_area  # noqa: E402

R_SUPPORT = 0.3  # [m], the sphere of drape.toml
SHEET = 1.0  # [m], side of the square


def sheet_mesh(kind: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(positions (N, 3) on [0, 1]^2 at z = 0, triangles) of a "lattice-A" or "irregular-S" sheet of spacing
    1 / (n - 1)."""
    import sheet_reference as ref  # tests/: the meshes of the static validation

    name, _, arg = kind.partition("-")
    h = SHEET / (n - 1)
    if name == "lattice":
        pts = ref.strip_points(SHEET, SHEET, 0.0, h, "grid", angle_deg=float(arg))
    elif name == "irregular":
        pts = ref.strip_points(SHEET, SHEET, 0.0, h, "irregular", seed=int(arg))
    else:
        raise ValueError(f"case {kind!r}: expected 'grid', 'lattice-<degrees>' or 'irregular-<seed>'")
    pts = np.unique(np.round(pts[pts[:, 0] >= -1e-12], 12), axis=0)
    return ref.delaunay(pts)


def drape_scene(
    kind: str,
    n: int,
    contact: str,
    duration: float,
    warp_angle: float = 0.0,
    smoothing: float | str | None = None,
    shift: tuple[float, float] = (0.0, 0.0),
    dt_fraction: float | None = None,
    extra: dict | None = None,
):
    """The drape scene with the network of ``kind`` at resolution n (module docstring), warp at ``warp_angle``
    degrees from x, the membrane's ``smoothing`` (None: the material's default), the sheet dropped ``shift`` [m]
    off the sphere's axis in x and y; with ``dt_fraction`` the substep is that fraction of the sheet's exact
    explicit limit (``critical_time_step(model, exact=True)``) instead of the scene's; ``extra``: further scene
    overrides ({"colliders.0.friction": 0.0})."""
    import warpnet

    over = {"network": dict(nx=n, ny=n), "run": dict(duration=duration), "material": {}}
    if warp_angle:
        a = math.radians(warp_angle)
        over["material"]["warp_direction"] = [math.cos(a), math.sin(a), 0.0]
    if smoothing is not None:
        over["material"]["membrane_smoothing"] = smoothing if smoothing == "auto" else float(smoothing)
    base = warpnet.load_scene("drape", {"material": over["material"]})
    origin = np.asarray(base.network["origin"], dtype=float) + [shift[0], shift[1], 0.0]
    over["network"]["origin"] = origin.tolist()
    over["integrator"] = dict(substeps=max(1, math.ceil(base.integrator["substeps"] * (n - 1) / 63.0)))
    net = None
    if kind != "grid":
        x, tri = sheet_mesh(kind, n)
        net = warpnet.from_mesh((x + origin, tri), weld=False)
        # the scene's dt is about half the grid's explicit limit; a Delaunay mesh's limit is lower (short edges)
        limit = warpnet.critical_time_step(net.model(base.material, "cpu"))
        need = math.ceil(2.0 / (base.run["fps"] * limit))
        over["integrator"]["substeps"] = max(over["integrator"]["substeps"], need)
    ntri = 2 * (n - 1) ** 2 if net is None else len(net.faces)
    if contact == "h":
        over["self_contact"] = dict(thickness=0.85 * math.sqrt(2.0 * SHEET**2 / ntri))
    elif contact == "off":
        over["self_contact"] = dict(enabled=False)
    elif contact != "auto":
        raise ValueError(f"contact = {contact!r}: expected 'auto', 'h' or 'off'")
    if dt_fraction:
        probe = drape_scene(kind, n, contact, duration, warp_angle, smoothing, shift, None, extra)
        limit = warpnet.critical_time_step(probe.build("cpu")[0], exact=True)
        over["integrator"]["substeps"] = math.ceil(1.0 / (base.run["fps"] * dt_fraction * limit))
    sc = base.with_overrides({**over, **(extra or {})})
    if net is not None:
        sc.cloth = lambda: copy.deepcopy(net)  # the scene's builder, with this network instead of its grid
    return sc


def run_case(
    kind: str,
    n: int,
    contact: str,
    duration: float,
    every: float,
    device: str | None,
    settle: float = 0.0,
    settle_damping: float = 2.0,
    sink=None,
    warp_angle: float = 0.0,
    smoothing: float | str | None = None,
    shift: tuple[float, float] = (0.0, 0.0),
    dt_fraction: float | None = None,
    extra: dict | None = None,
) -> dict:
    """Drape one case for the scene's ``duration``, then ``settle`` s more with the air damping raised to
    ``settle_damping`` [1/s] (the statics do not depend on a viscous damping); DC, folds and kinetic energy every
    ``every`` s."""
    import warpnet
    from warpnet.core.sim import Simulator

    sc = drape_scene(kind, n, contact, duration, warp_angle, smoothing, shift, dt_fraction, extra)
    model, solver, sim = sc.build(device)
    tris = warpnet.cloth.mesh.triangles(model.faces, model.node_count)
    mass = model.node_mass_np.astype(np.float64)
    h_mean = float(np.mean(np.linalg.norm(np.diff(model.initial_positions[model.edges], axis=1)[:, 0], axis=1)))
    out = dict(case=kind, n=n, contact=contact, nodes=model.node_count, triangles=len(tris), substeps=sim.substeps)
    out.update(mean_edge=h_mean, damping=model.damping, settle=settle, settle_damping=settle_damping)
    out["warp_angle"] = warp_angle
    out["shift"] = [float(shift[0]), float(shift[1])]
    out["dt_fraction"] = dt_fraction
    out["overrides"] = dict(extra or {})
    membrane = [t for t in model.terms if type(t).__name__ == "Membrane"]
    out["smoothing"] = membrane[0].smoothing if membrane else None
    term = [t for t in solver.force_terms if type(t).__name__ == "SelfContact"]
    out["contact_thickness"] = float(term[0].thickness) if term else None
    hist = out["history"] = []
    fps = sc.run["fps"]
    step = max(1, round(every * fps))

    def measure(s, t):
        x = s.state.positions.numpy().astype(np.float64)
        v = s.state.velocities.numpy().astype(np.float64)
        area, img, lo = projected_area(x, tris)
        dc = (area - math.pi * R_SUPPORT**2) / (SHEET**2 - math.pi * R_SUPPORT**2)
        v2 = np.sum(v * v, axis=1)
        ke = 0.5 * float(np.sum(mass * v2))
        hist.append(dict(t=t, dc=dc, area=area, folds=fold_count(img, lo), ke=ke, vmax=float(np.sqrt(v2.max()))))
        out["run_s"] = time.perf_counter() - t0
        if sink is not None:  # the history so far, should the run be cut short
            sink(out)

    t0 = time.perf_counter()
    sim.run(sc.frames, on_frame=lambda s: s.frame % step or measure(s, s.frame / fps))
    if settle > 0:
        model.damping = float(settle_damping)
        calm = Simulator(model, dt=sim.dt, substeps=sim.substeps, solver=solver, state=sim.state)
        frames = round(settle * fps)
        calm.run(frames, on_frame=lambda s: s.frame % step or measure(s, duration + s.frame / fps))
    out["run_s"] = time.perf_counter() - t0
    x = sim.state.positions.numpy().astype(np.float64)
    for term in model.terms:  # where the settled sheet keeps its energy [J]
        if type(term).__name__ == "Membrane":
            yarns, shear = term.energy_parts_np(x)
            out.update(energy_yarns=yarns, energy_shear=shear)
        else:
            out["energy_" + type(term).__name__] = float(term.energy_np(x))
    if sink is not None:
        sink(out)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, nargs="+", default=[32])
    ap.add_argument("--cases", nargs="+", default=["grid", "irregular-7"])
    ap.add_argument("--contact", nargs="+", default=["auto", "h"], choices=["auto", "h", "off"])
    ap.add_argument("--duration", type=float, default=3.0, help="[s] the drop (the scene's own run)")
    ap.add_argument("--every", type=float, default=1.0, help="[s] between measurements")
    ap.add_argument("--settle", type=float, default=3.0, help="[s] of settling after the scene's run")
    ap.add_argument("--settle-damping", type=float, default=2.0, help="[1/s] air damping while settling")
    ap.add_argument("--warp-angle", type=float, default=0.0, help="[deg] the warp direction from x (all cases)")
    ap.add_argument(
        "--smoothing", default=None, help='the membrane smoothing, "auto" or a weight in [0, 1] (default: the material)'
    )
    ap.add_argument(
        "--shift", type=float, nargs=2, default=[0.0, 0.0], metavar=("DX", "DY"), help="[mm] the drop off the axis"
    )
    ap.add_argument("--dt-fraction", type=float, default=None, help="substep = this x the exact explicit limit")
    ap.add_argument("--set", nargs="+", default=[], metavar="KEY=JSON", help="scene overrides (colliders.0.friction=0)")
    ap.add_argument("--device", default=None)
    ap.add_argument("--jobs", type=int, default=1, help="cases run as this many processes at once")
    ap.add_argument("--json", required=True, help="results file (one JSON object per case, a list)")
    ap.add_argument("--deadline", type=float, default=0.0, help="[s] wall budget: no case starts after it")
    ap.add_argument("--no-warmup", action="store_true", help="the kernels are in Warp's cache already")
    ap.add_argument("--hard-deadline", type=float, default=0.0, help="[s]: running cases are stopped after it")
    args = ap.parse_args(argv)
    extra = {k: json.loads(v) for k, _, v in (item.partition("=") for item in args.set)}
    cases = [(k, n, c) for n in args.n for c in args.contact for k in args.cases]
    results, t_start = [], time.perf_counter()
    if args.jobs <= 1:
        for k, n, c in cases:
            if args.deadline and time.perf_counter() - t_start > args.deadline:
                print(f"deadline: skipped {k} n={n} contact={c}", flush=True)
                continue
            sink = lambda r: _write(args.json, results + [r])  # noqa: E731
            r = run_case(
                k,
                n,
                c,
                args.duration,
                args.every,
                args.device,
                args.settle,
                args.settle_damping,
                sink,
                args.warp_angle,
                args.smoothing,
                (1e-3 * args.shift[0], 1e-3 * args.shift[1]),
                args.dt_fraction,
                extra,
            )
            results.append(r)
            print(json.dumps(results[-1]), flush=True)
            _write(args.json, results)
        return 0
    # compile the kernels once (into Warp's cache) before the processes start; then one process per case, the
    # largest first, at most --jobs at once
    if not args.no_warmup:
        run_case("grid", 8, "h", 2.0 / 30.0, 1.0, args.device)
        run_case("irregular-7", 8, "h", 2.0 / 30.0, 1.0, args.device)
        print(f"kernels ready after {time.perf_counter() - t_start:.0f} s", flush=True)
    cases.sort(key=lambda c: -c[1])
    pending, running = list(cases), []
    tmpdir = Path(tempfile.gettempdir()) / (Path(args.json).name + ".parts")
    tmpdir.mkdir(exist_ok=True)
    log = open(tmpdir / "stderr.txt", "w")  # noqa: SIM115 (the children's stderr, for the whole run)
    while pending or running:
        while pending and len(running) < args.jobs:
            k, n, c = pending.pop(0)
            if args.deadline and time.perf_counter() - t_start > args.deadline:
                print(f"deadline: skipped {k} n={n} contact={c}", flush=True)
                continue
            tag = "_".join(args.set).replace("/", "-")
            part = tmpdir / f"{k}_{n}_{c}_{args.shift[0]:g}_{args.shift[1]:g}_{args.dt_fraction}_{tag}.json"
            cmd = [sys.executable, __file__, "--n", str(n), "--cases", k, "--contact", c, "--json", str(part)]
            cmd += ["--duration", str(args.duration), "--every", str(args.every), "--settle", str(args.settle)]
            cmd += ["--settle-damping", str(args.settle_damping), "--warp-angle", str(args.warp_angle)]
            cmd += ["--shift", *map(str, args.shift)]
            cmd += ["--dt-fraction", str(args.dt_fraction)] if args.dt_fraction else []
            cmd += ["--set", *args.set] if args.set else []
            cmd += ["--device", args.device] if args.device else []
            cmd += ["--smoothing", str(args.smoothing)] if args.smoothing is not None else []
            running.append((subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log), part))
        time.sleep(0.5)
        cut = args.hard_deadline and time.perf_counter() - t_start > args.hard_deadline
        for p, part in list(running):
            if cut and p.poll() is None:
                p.terminate()
                p.wait()
            if p.poll() is not None:
                running.remove((p, part))
                if part.exists():  # a case cut short keeps the history it wrote
                    r = json.loads(part.read_text())[-1]
                    r["complete"] = p.returncode == 0
                    results.append(r)
                    last = r["history"][-1] if r["history"] else {}
                    print(f"{r['case']} n={r['n']} contact={r['contact']} complete={r['complete']}: {last}", flush=True)
                    _write(args.json, results)
                else:
                    print(f"failed (rc {p.returncode}): {part.name}", flush=True)
        if cut:
            pending.clear()
    log.close()
    return 0


def _write(path: str, results: list) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(results, fh, indent=1)
    os.replace(tmp, path)


if __name__ == "__main__":
    raise SystemExit(main())

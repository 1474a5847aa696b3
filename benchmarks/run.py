"""One runner for the warpnet benchmarks: every benchmark is a registered case with a tiny CPU run.

    python benchmarks/run.py --list                      # the cases, what each measures, its quick arguments
    python benchmarks/run.py CASE [args]                 # the case's script with these arguments (its own CLI)
    python benchmarks/run.py --quick                     # every case at its tiny CPU size: checks that it runs
    python benchmarks/run.py --quick CASE [CASE ...]     # those cases only
    python benchmarks/run.py --quick --out DIR           # keep what the quick runs write (default: a temporary folder)

A case runs in this process: its script is imported and its ``main(argv)`` called (``python benchmarks/run.py CASE
args`` is ``python benchmarks/SCRIPT args``). Quick arguments name their output folder ``{out}``. A case that needs
a package which is not installed (``needs``) or a CUDA device (``gpu``) is skipped by ``--quick`` with its reason,
which ``--list`` shows too; one whose quick run is too long for the set (``long``) runs only when named. Newton,
the peer of several benchmarks, is optional: without it their quick runs time warpnet alone and say so.

Adding a benchmark: give its script a ``main(argv=None)`` that parses ``argv`` and returns 0, and add one line to
:data:`CASES` with a tiny CPU size (a second or two): ``tests/test_benchmarks.py`` then runs it in CI.
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import shlex
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Case:
    name: str
    script: str
    quick: str
    """Arguments of the tiny CPU run; ``{out}`` is its output folder."""
    gpu: str | None = None
    """Why the case needs a CUDA device (None: it runs on the CPU)."""
    needs: tuple[str, ...] = ()
    """Packages the case cannot run without (Newton, when the case is about Newton)."""
    description: str | None = None
    """What it measures (default: the first paragraph of the script's docstring, cut at 120 characters)."""
    long: str | None = None
    """Why its quick run is left out of the full ``--quick`` (and its test); ``--quick NAME`` still runs it."""

    def quick_argv(self, out: str | Path) -> list[str]:
        return shlex.split(self.quick.format(out=shlex.quote(str(out))))

    def what(self) -> str:
        """What the case measures: its description, or the start of the script's docstring."""
        if self.description:
            return self.description
        doc = ast.get_docstring(ast.parse((HERE / self.script).read_text())) or ""
        first = " ".join(doc.split("\n\n")[0].split())
        return first if len(first) <= 120 else first[:117].rsplit(" ", 1)[0] + " ..."

    def missing(self) -> str | None:
        """Why the case cannot run here, or None."""
        absent = [p for p in self.needs if importlib.util.find_spec(p) is None]
        if absent:
            return f"needs {', '.join(absent)} (not installed)"
        if self.gpu is not None:
            import warp as wp

            if not wp.is_cuda_available():
                return f"GPU only: {self.gpu}"
        return None


CASES: list[Case] = []


def case(
    name: str,
    script: str,
    quick: str,
    *,
    gpu: str | None = None,
    needs: tuple[str, ...] = (),
    what: str | None = None,
    long: str | None = None,
) -> None:
    """Register a benchmark (module docstring): its name (unique), script, quick CPU arguments, and where it needs
    them, the reason it needs a GPU, the packages it needs, what it measures, why its quick run is too long for
    the quick set."""
    if any(c.name == name for c in CASES):
        raise ValueError(f"benchmark case {name!r} is registered twice")
    if not (HERE / script).is_file():
        raise ValueError(f"benchmark case {name!r}: no script benchmarks/{script}")
    CASES.append(Case(name, script, quick, gpu, needs, what, long))


# name, script, quick CPU arguments (one line each; the whole quick set takes about a minute on 2 cores)
# fmt: off
case("vs_newton", "bench_vs_newton.py", "--device cpu --drape-sizes 8 --full-drape --cloth-sizes 8 --variant-sizes 8 --extra-sizes --frames 3 --implicit-steps 5 --substeps 10 --repeats 1 --json {out}/vs_newton.json")  # noqa: E501
case("implicit", "bench_implicit.py", "--sizes 8 --frames 3 --scenes curtain --configs 5:euler:1e-2 --json {out}/implicit.json")  # noqa: E501
case("build", "bench_build.py", "4 5 --repeats 1 --out {out}")
case("memory", "bench_memory.py", "16 --frames 1 --out {out}")
case("scaling", "bench_scaling.py", "6 8 --substeps 2 --repeats 1 --out {out}")
case("cloth", "bench_cloth.py", "--device cpu --sizes 8 12 --repeats 2 --substeps 5 --json {out}/cloth.json --plot {out}/cloth.png")  # noqa: E501
case("cloth_profile", "bench_cloth.py", "--device cpu --profile 8 --substeps 5", what="bench_cloth.py --profile: every launch of one cloth substep, plain against graph replay")  # noqa: E501
case("cloth_beam", "bench_cloth.py", "--device cpu --beam --beam-substeps 20 --beam-frames 1 --repeats 1", what="bench_cloth.py --beam: substeps/s of the spin-up beams")  # noqa: E501
case("cloth_self_check", "bench_cloth.py", "--device cpu --self-check", needs=("newton",), what="bench_cloth.py --self-check: the bulk cloth builders against Newton's")  # noqa: E501
case("drape", "bench_drape.py", "--device cpu --resolution 8 --frames 2 --out {out}")
case("batch", "bench_batch.py", "--device cpu --network chain --worlds 2 --frames 1 --repeats 1 --out {out}")
case("batch_cloth", "bench_batch_cloth.py", "--device cpu --worlds 1 3 --n 6 --frames 1 --substeps 5 --repeats 1 --out {out}")  # noqa: E501
case("spinup", "bench_spinup.py", "--device cpu --chains 4 --no-printed --duration 0.5 --out {out}")
case("sweep", "bench_sweep.py", "--device cpu --variant-seconds 0.2 --variants 1 --backends pool --out {out}")
case("self_contact", "bench_self_contact.py", "12 --frames 1 --rounds 1 --device cpu")
case("mesh_collider", "bench_mesh_collider.py", "{out} --device cpu --sizes 8 --lon 12 --substeps 2 --repeats 1")
case("ordering", "bench_ordering.py", "--device cpu --n 8 --repeats 5 --substeps 2 --json {out}/ordering.json")
case("sheet", "bench_sheet.py", "--device cpu --n 8 --substeps 5 --repeats 1")
case("diff_cost", "bench_diff.py", "cost --device cpu --sizes 6 --substeps 5 --repeats 1 --out {out}", what="bench_diff.py cost: seconds per substep of the differentiable forward and backward passes")  # noqa: E501
case("diff_fit", "bench_diff.py", "fit --device cpu --n 4 --max-evaluations 2 --duration 0.2 --out {out}", what="bench_diff.py fit: a known material recovered from its drape")  # noqa: E501
case("fit_drape", "fit_drape.py", "known --device cpu --spacing 50 --duration 0.1 --max-evaluations 2 --json {out}/fit_drape.json")  # noqa: E501
case("integrators", "bench_integrators.py", "{out} --device cpu --cases cloth --cloth-res 6 --repeats 1")
case("core_accuracy", "core_accuracy.py", "--device cpu")
case("usd_memory", "usd_memory.py", "--n 8 --frames 3 --chunk-frames 2 --keep {out}/usd")
case("spinup_reference", "spinup_reference.py", "--elements 4 --dt 0.02")
case("membrane_modes", "membrane_modes.py", "--n 5 --c 0.5")
case("cloth_drape", "cloth_drape.py", "--device cpu --n 8 --cases grid --contact off --duration 0.1 --every 0.1 --settle 0 --json {out}/cloth_drape.json")  # noqa: E501
case("cusick", "cusick_convergence.py", "--device cpu --fabrics drape --spacing 30 --duration 0.1 --every 0.1 --json {out}/cusick.json")  # noqa: E501
case("measured_fabrics", "measured_fabrics.py", "--device cpu --fabrics petrak-f9 --spacing 30 --duration 0.1 --every 0.1 --json {out}/measured_fabrics.json")  # noqa: E501
case("vbd_accuracy", "vbd_accuracy.py", "--device cpu --sizes 8 --frames 3 --vbd 2:2 --vbd-reference 4:4 --implicit-steps 5 --self-contact off --json {out}/vbd_accuracy.json", needs=("newton",))  # noqa: E501
case("batch_cuda", "bench_batch.py", "--device cuda:0 --network chain --worlds 1 4 --frames 1 --repeats 1 --kernel-times --out {out}", gpu="the CUDA entries (unfused, gather) and --kernel-times, GPU time per kernel", what="bench_batch.py on CUDA: its CUDA-only entries and per-kernel GPU times")  # noqa: E501
case("vs_newton_profile", "bench_vs_newton.py", "--device cuda:0 --drape-sizes 16 --full-drape --cloth-sizes --variant-sizes --extra-sizes --implicit-steps --frames 3 --profile --no-newton --json {out}/vs_newton.json", gpu="--profile times every kernel of the drape substep on the device (CUDA timing)", what="bench_vs_newton.py --profile: device time of every kernel of the drape substep")  # noqa: E501
case("cloth_validation", "cloth_validation.py", "--quick --out {out}/cloth_validation.md", long="its --quick tables take 2 min of CPU; tests/test_sheet.py checks the same laws")  # noqa: E501
case("drape_shear_mapping", "drape_shear_mapping.py", "--n 6 --frames 2 --steps 5 --shears 20 1000 --json {out}/drape_shear_mapping.json")  # noqa: E501
case("implicit_spectrum", "implicit_spectrum.py", "--n 5 --frames 1 --coarse 4 --smoothing 1 --json {out}/implicit_spectrum.json")  # noqa: E501
case("drape_convergence", "drape_convergence.py", "--sizes 6 8 --duration 0.05 --drops 2 --integrator explicit --json {out}/drape_convergence.json")  # noqa: E501
case("implicit_multigrid", "implicit_multigrid.py", "--sizes 6 --frames 1 --smoothing 1 --json {out}/implicit_multigrid.json", needs=("pyamg",))  # noqa: E501
# fmt: on

NOT_CASES = {
    "common.py": "shared helpers (grid topology, machine description, byte floor)",
    "timing.py": "the timing loop",
    "run.py": "this runner",
    "run_gpu.py": "every GPU benchmark in one run on a CUDA machine (its own --quick checks its steps)",
    "drape_common.py": "helpers of the drape benchmarks",
    "cloth_engines.py": "bench_cloth.py's engines",
    "cloth_extras.py": "bench_cloth.py's --profile, --beam and --self-check",
    "cloth_report.py": "bench_cloth.py's tables and plot (--replot)",
    "newton_drape.py": "bench_vs_newton.py's Newton drape",
    "drape_report.py": "cloth_validation.py's section 4",
    "render_drape.py": "a PNG of bench_drape.py's result",
}
"""Scripts of benchmarks/ that are not cases, and why."""


def load(c: Case):
    """The case's script as a module (imported once, under its own name, so that scripts importing each other share
    it)."""
    name = Path(c.script).stem
    if name in sys.modules:
        return sys.modules[name]
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    spec = importlib.util.spec_from_file_location(name, HERE / c.script)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[name]
        raise
    return mod


def run_case(c: Case, argv: list[str]) -> int:
    """Run ``main(argv)`` of the case's script; its exit status (0 for None, as ``sys.exit`` does)."""
    main = getattr(load(c), "main", None)
    if main is None:
        raise TypeError(f"benchmarks/{c.script} has no main(argv): it cannot be a case")
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse errors, sys.exit inside main
        rc = exc.code
    if rc is None:
        return 0
    return rc if isinstance(rc, int) else 1


def by_name(name: str) -> Case:
    for c in CASES:
        if c.name == name:
            return c
    raise KeyError(f"unknown benchmark case {name!r}; the cases are: {', '.join(c.name for c in CASES)}")


def unregistered() -> list[str]:
    """Scripts of benchmarks/ with a ``main`` that are neither a case nor in :data:`NOT_CASES`."""
    known = {c.script for c in CASES} | set(NOT_CASES)
    out = []
    for path in sorted(HERE.glob("*.py")):
        if path.name not in known and "def main(" in path.read_text():
            out.append(path.name)
    return out


def print_list() -> None:
    width = max(len(c.name) for c in CASES)
    for c in CASES:
        note = c.missing()
        print(f"{c.name:<{width}}  {c.what()}")
        note = f"skipped here: {note}" if note else (f"not in the full --quick: {c.long}" if c.long else None)
        print(f"{'':<{width}}    quick: {c.script} {c.quick}" + (f"  [{note}]" if note else ""))
    for name in unregistered():
        print(f"(benchmarks/{name} has a main() but no case: register it in benchmarks/run.py)")


def run_quick(names: list[str], out: Path) -> int:
    """Every named case (all when empty) at its quick size; a summary line per case, non-zero if any failed."""
    chosen = [by_name(n) for n in names] if names else [c for c in CASES if c.long is None]
    results = []
    for c in chosen:
        note = c.missing()
        if note:
            results.append((c.name, "skipped", 0.0, 0.0, note))
            print(f"== {c.name}: skipped ({note})", flush=True)
            continue
        folder = out / c.name
        folder.mkdir(parents=True, exist_ok=True)
        argv = c.quick_argv(folder)
        print(f"== {c.name}: python benchmarks/{c.script} {shlex.join(argv)}", flush=True)
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            rc = run_case(c, argv)
            err = "" if rc == 0 else f"exit status {rc}"
        except Exception as exc:  # noqa: BLE001 (one broken case must not hide the others)
            err = f"{type(exc).__name__}: {exc}"
        results.append((c.name, "failed" if err else "ok", time.perf_counter() - t0, time.process_time() - c0, err))
    print("\nquick runs (wall clock, and this process's CPU time: the fairer clock on a shared machine):")
    for name, status, wall, cpu, err in results:
        print(f"  {name:<20} {status:<8} {wall:6.1f} s wall {cpu:6.1f} s cpu  {err}")
    failed = [r[0] for r in results if r[1] == "failed"]
    wall, cpu = sum(r[2] for r in results), sum(r[3] for r in results)
    print(f"{len(results) - len(failed)} of {len(results)} passed or skipped, {wall:.1f} s wall, {cpu:.1f} s cpu")
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], epilog=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--list", action="store_true", help="the cases and their quick arguments; runs nothing")
    ap.add_argument("--quick", action="store_true", help="the named cases (default: all) at their tiny CPU size")
    ap.add_argument("--out", default=None, help="--quick: folder for the cases' outputs (default: temporary)")
    ap.add_argument("case", nargs="?", help="the case to run with the arguments that follow")
    if argv and not argv[0].startswith("-"):  # CASE [args]: everything after the name goes to the case's script
        try:
            c = by_name(argv[0])
        except KeyError as exc:
            ap.error(exc.args[0])
        return run_case(c, argv[1:])
    args, rest = ap.parse_known_args(argv)
    names = ([args.case] if args.case else []) + rest
    if args.list:
        print_list()
        return 0
    if not args.quick:
        ap.error("give a CASE, --list or --quick")
    unknown = [n for n in names if n not in {c.name for c in CASES}]
    if unknown:
        ap.error(f"unknown case(s) {', '.join(unknown)}; the cases are: {', '.join(c.name for c in CASES)}")
    if args.out:
        return run_quick(names, Path(args.out))
    with tempfile.TemporaryDirectory(prefix="warpnet-bench-") as tmp:
        return run_quick(names, Path(tmp))


if __name__ == "__main__":
    sys.exit(main())

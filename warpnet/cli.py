"""Command line: ``warpnet run [SCENE]``, ``warpnet sweep SCENE --set KEY=V1,V2 ...`` and
``warpnet fit SCENE --target FILE --params FIELD ...`` (a cloth material fitted to a target drape,
:mod:`warpnet.diff.cli_fit`).

SCENE is ``spin-up-beam`` (the default: the paper's section-5 example), a built-in cloth scene name (``drape``,
``curtain``, ``hanging-cloth``) or a path to a TOML scene file. Outputs go to ``--out`` (default: the current
directory) and are never overwritten unless ``--overwrite`` is given; one run at a time per output folder.

Every expected failure (bad option or scene, missing or unreadable file, occupied output folder, a state that
blows up, an interrupt) ends with one line ``warpnet: error: ...`` on stderr and a non-zero exit status: 2 for bad
input, 1 for a failure while running, 130 for Ctrl-C, 128 + n for signal n. ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

SPIN_UP = "spin-up-beam"
BEAM_OPTIONS = ("network", "segments", "constants", "dt", "duration", "no_usd", "no_plot")
SCENE_INTEGRATORS = ("explicit", "implicit", "bdf2")
CLOTH_OPTIONS = ("resolution", "frames", "start_frame")


def _positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a finite number > 0")
    return x


def _count(minimum: int):
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if n < minimum:
            raise argparse.ArgumentTypeError(f"{text!r}: expected an integer >= {minimum}")
        return n

    return parse


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``warpnet: error: ... (see --help)``, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"warpnet: error: {message} (see '{self.prog} --help')\n")


def _parser() -> argparse.ArgumentParser:
    from .beams.spinup import INTEGRATORS

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    p = _Parser(prog="warpnet", description="Payre mechanical networks on NVIDIA Warp")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", parents=[common], help="run a scene (default: the spin-up beam of Payre's section 5)")
    scene_help = f"{SPIN_UP} (default), a cloth scene (drape, curtain, hanging-cloth) or a .toml file"
    run.add_argument("scene", nargs="?", default=SPIN_UP, help=scene_help)
    run.add_argument("--out", default=".", help="output folder (default: current directory)")
    run.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: Warp's default)")
    run.add_argument("--overwrite", action="store_true", help="replace existing output files")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    beam = run.add_argument_group(f"{SPIN_UP} options")
    beam.add_argument("--network", choices=["box", "chain"], default=None, help="box (the paper's, default) or chain")
    beam.add_argument("--segments", type=_count(1), default=None, help="boxes (default 18) or chain segments (40)")
    beam.add_argument(
        "--constants",
        choices=["calibrated", "printed"],
        default=None,
        help="calibrated from static tests (default) or the paper's printed section-5 law",
    )
    run.add_argument(
        "--integrator",
        choices=tuple(dict.fromkeys((*INTEGRATORS, *SCENE_INTEGRATORS))),
        default=None,
        help=f"{SPIN_UP}: symplectic-euler (default), Payre's semi-implicit Runge-Kutta of order 1, 2 or 4 read "
        "literally, implicit (backward Euler) or bdf2, these at dt = 1e-3 s; cloth scenes: explicit (symplectic "
        "Euler, the scene's substeps), implicit (backward Euler) or bdf2, 5 steps per 1/30 s frame; "
        "docs/integrators.md",
    )
    beam.add_argument(
        "--dt",
        type=_positive_float,
        default=None,
        help="substep [s] (default: half the stability limit; 1e-3 s for rk*)",
    )
    beam.add_argument("--duration", type=_positive_float, default=None, help="simulated time [s] (default 20)")
    beam.add_argument("--no-usd", action="store_true", default=None, help="skip the USD animation")
    beam.add_argument("--no-plot", action="store_true", default=None, help="skip the PNG plot")
    cloth = run.add_argument_group("cloth scene options")
    cloth.add_argument(
        "--resolution", type=_count(2), default=None, help="override the scene's grid resolution (n x n)"
    )
    cloth.add_argument("--frames", type=_count(1), default=None, help="override the number of frames")
    cloth.add_argument(
        "--start-frame", type=int, default=None, help="time code of frame 0 (default: the source's start, else 0)"
    )
    _add_sweep(sub, common)
    _add_fit(sub, common)
    return p


def _add_sweep(sub, common) -> None:
    sw = sub.add_parser(
        "sweep",
        parents=[common],
        help="run every combination of --set values; a cloth scene's material variants as one batch",
        description="Sweep a scene's parameters (see warpnet.sweep): every combination of the --set "
        "values is one variant with its own output folder; summary.csv/json list them. The variants of a cloth "
        "scene that differ only in material.* keys run as the worlds of one batched model (docs/batching.md).",
    )
    sw.add_argument("scene", help=f"{SPIN_UP}, a cloth scene (drape, curtain, hanging-cloth) or a .toml file")
    sw.add_argument(
        "--set",
        dest="sets",
        action="append",
        required=True,
        metavar="KEY=V1,V2,...",
        help="a swept key and its values, e.g. segments=8,16 or material.stretch_stiffness=100,200; "
        "repeat for more keys",
    )
    sw.add_argument("--out", default="sweep", help="output folder (default: ./sweep); a rerun skips finished variants")
    sw.add_argument(
        "--address",
        default=None,
        help="Ray: 'local' (start a local instance), 'auto' (the running cluster) or ray://host:port; "
        "default: a local process pool, no Ray needed",
    )
    sw.add_argument(
        "--workers", type=_count(1), default=None, help="parallel variants on this machine (default: CPU cores)"
    )
    sw.add_argument("--device", default=None, help="Warp device of every variant (default: a GPU where there is one)")
    sw.add_argument(
        "--batch",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run a cloth scene's variants that differ only in material.* keys as one batched model per group "
        "(default); --no-batch runs every variant on its own",
    )
    sw.add_argument(
        "--batch-size", type=_count(1), default=None, metavar="N", help="most variants in one batch (default 64)"
    )
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")


def _fit_param(text: str) -> str:
    """argparse type: a fittable ClothMaterial field or its short name."""
    from .diff.fit import ALIASES, FIELDS

    if ALIASES.get(text, text) not in FIELDS:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a fittable field (one of {', '.join(FIELDS)}, or {', '.join(ALIASES)} for short)"
        )
    return text


def _bound(text: str) -> tuple[str, float, float]:
    """argparse type: ``FIELD=LOW,HIGH`` with finite 0 < LOW < HIGH."""
    field, sep, rest = text.partition("=")
    parts = rest.split(",")
    if not sep or not field.strip() or len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r}: expected FIELD=LOW,HIGH (e.g. bending=1e-4,1e-2)")
    low, high = (_positive_float(p.strip()) for p in parts)
    if not low < high:
        raise argparse.ArgumentTypeError(f"{text!r}: LOW = {low:g} must be < HIGH = {high:g}")
    return _fit_param(field.strip()), low, high


def _add_fit(sub, common) -> None:
    fit = sub.add_parser(
        "fit",
        parents=[common],
        help="fit a cloth scene's material to a target drape (warpnet.diff)",
        description="Fit ClothMaterial fields of a cloth scene so that its last frame matches a target "
        "(L-BFGS-B on the differentiable rollout's gradient, docs/differentiable.md); writes the scene with the "
        "fitted [material] table and a JSON report into --out.",
    )
    fit.add_argument("scene", help="a cloth scene (drape, curtain, hanging-cloth) or a .toml file")
    fit.add_argument(
        "--target",
        required=True,
        metavar="FILE",
        help="the drape to match: node positions (a .npy (n, 3) array [m] or a USD stage: its mesh points at the "
        'last time code, world meters), a drape coefficient (a .json {"drape_coefficient": DC}) or a silhouette '
        "seen from above (a .npy (m, 2) or .csv of x, y [m]; docs/differentiable.md)",
    )
    fit.add_argument(
        "--target-prim", default=None, metavar="PATH", help="the target stage's mesh prim (default: its first mesh)"
    )
    fit.add_argument(
        "--params",
        nargs="+",
        required=True,
        type=_fit_param,
        metavar="FIELD",
        help="fields to fit: bending, stretch, shear, density or the ClothMaterial names (bending_warp, ...)",
    )
    fit.add_argument(
        "--bounds",
        nargs="+",
        action="extend",
        type=_bound,
        default=[],
        metavar="FIELD=LOW,HIGH",
        help="a fitted field's range [SI] (default: a factor 10 either side of the scene's value)",
    )
    fit.add_argument("--max-evaluations", type=_count(1), default=40, metavar="N", help="most rollouts (default 40)")
    fit.add_argument("--out", default=".", metavar="DIR", help="output folder (default: current directory)")
    fit.add_argument(
        "--device", default=None, help="Warp device, e.g. cpu or cuda:0 (default: the scene's, else Warp's default)"
    )
    fit.add_argument("--overwrite", action="store_true", help="replace existing output files")
    fit.add_argument("--no-progress", action="store_true", help="no progress bar")


def _fit(args) -> int:
    from .diff.cli_fit import fit_scene_file

    done = fit_scene_file(
        args.scene,
        args.target,
        args.params,
        bounds=args.bounds,
        max_evaluations=args.max_evaluations,
        out=args.out,
        target_prim=args.target_prim,
        device=args.device,
        progress=not args.no_progress,
        overwrite=args.overwrite,
    )
    print(done.table())
    return 0


def _sweep(args) -> int:
    from .sweep import run_sweep

    try:
        result = run_sweep(
            args.scene,
            args.sets,
            args.out,
            address=args.address,
            workers=args.workers,
            device=args.device,
            progress=not args.no_progress,
            batch=args.batch,
            **({} if args.batch_size is None else {"batch_size": args.batch_size}),
        )
    except (ModuleNotFoundError, ConnectionError) as exc:  # Ray missing, or no cluster at --address
        return _fail(_one_line(exc), 2)
    print(result.table())
    return 1 if result.failed else 0


class UsageError(ValueError):
    """An option that does not apply to the chosen run."""


def _given(args, names) -> list[str]:
    return ["--" + n.replace("_", "-") for n in names if getattr(args, n) is not None]


def _run_spin_up(args) -> int:
    from .beams.spinup import INTEGRATORS, run_spin_up

    given = _given(args, CLOTH_OPTIONS)
    if given:
        raise UsageError(f"{', '.join(given)}: only for cloth scenes, not for {SPIN_UP}")
    if args.integrator is not None and args.integrator not in INTEGRATORS:
        raise UsageError(f"--integrator {args.integrator}: for cloth scenes; {SPIN_UP} takes {', '.join(INTEGRATORS)}")
    result = run_spin_up(
        args.network or "box",
        args.constants or "calibrated",
        segments=args.segments,
        dt=args.dt,
        integrator=args.integrator or INTEGRATORS[0],
        duration=args.duration or 20.0,
        device=args.device,
        out_dir=args.out,
        usd=not args.no_usd,
        plot=not args.no_plot,
        overwrite=args.overwrite,
        progress=not args.no_progress,
    )
    if result.calibration is not None:
        print(result.calibration.table())
    print(result.summary())
    return 0


def _run_scene(args) -> int:
    from . import scenes

    given = _given(args, BEAM_OPTIONS)
    if given:
        raise UsageError(f"{', '.join(given)}: only for {SPIN_UP}, not for a cloth scene ({args.scene})")
    path = Path(args.scene)
    if path.is_dir():
        raise UsageError(f"scene {args.scene!r} is a folder: give a .toml scene file or a built-in scene name")
    sc = scenes.load_scene(path) if path.suffix == ".toml" or path.exists() else scenes.builtin_scene(args.scene)
    if args.integrator is not None:
        if args.integrator not in SCENE_INTEGRATORS:
            raise UsageError(
                f"--integrator {args.integrator}: for {SPIN_UP}; a cloth scene takes {', '.join(SCENE_INTEGRATORS)}"
            )
        kind = "explicit" if args.integrator == "explicit" else "implicit"
        over = {"integrator.kind": kind}
        if kind == "implicit":
            over["integrator.scheme"] = "bdf2" if args.integrator == "bdf2" else "euler"
        if kind != sc.integrator["kind"]:  # the scene's own substeps are for its own integrator
            over["integrator.dt"] = "auto"
        sc = sc.with_overrides(over)
    overrides = {}
    if args.resolution is not None:
        overrides["resolution"] = args.resolution
    if args.frames is not None:
        overrides["frames"] = args.frames
    if args.start_frame is not None:
        overrides["start_frame"] = args.start_frame
    summary = scenes.run_scene(
        sc, args.out, device=args.device, progress=not args.no_progress, overwrite=args.overwrite, **overrides
    )
    for k, v in summary.items():
        print(f"{k}: {v}")
    return 0


def _hint(exc: BaseException) -> str:
    """The fix to suggest for an expected failure, or ''."""
    from .core.sim import NonFiniteStateError

    if isinstance(exc, NonFiniteStateError):
        return " (try a smaller --dt, or check masses and stiffnesses)"
    if isinstance(exc, PermissionError):
        return " (choose a writable --out)"
    if isinstance(exc, MemoryError):
        return " (reduce --resolution, --segments or the scene's size)"
    return ""


def _fail(message: str, status: int) -> int:
    print(f"warpnet: error: {message}", file=sys.stderr)
    return status


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warpnet: warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.debug:
        return _dispatch(args)
    from .core.sim import NonFiniteStateError
    from .io.files import OutputFolderBusy, Terminated

    shown, warnings.showwarning = warnings.showwarning, _show_warning
    try:
        return _dispatch(args)
    except KeyboardInterrupt:
        return _fail("interrupted; unfinished outputs were removed", 130)
    except Terminated as exc:
        return _fail(f"{exc}; unfinished outputs were removed", exc.code)
    except (ValueError, FileExistsError, FileNotFoundError, NotADirectoryError, IsADirectoryError) as exc:
        return _fail(f"{_one_line(exc)}{_hint(exc)}", 2)
    except (NonFiniteStateError, OutputFolderBusy, PermissionError, MemoryError, ImportError, OSError) as exc:
        what = "out of memory" if isinstance(exc, MemoryError) and not str(exc) else _one_line(exc)
        return _fail(f"{what}{_hint(exc)}", 1)
    except Exception as exc:  # a bug, not bad input: still one line, the traceback with --debug
        return _fail(f"internal error: {type(exc).__name__}: {_one_line(exc)} (rerun with --debug for details)", 1)
    finally:
        warnings.showwarning = shown


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _dispatch(args) -> int:
    import warp as wp

    wp.config.quiet = True
    if hasattr(wp, "LOG_WARNING"):  # Warp >= 1.20 reads its log level, not quiet
        wp.config.log_level = wp.LOG_WARNING
    if args.command == "sweep":
        return _sweep(args)
    if args.command == "fit":
        return _fit(args)
    if args.scene == SPIN_UP:
        return _run_spin_up(args)
    return _run_scene(args)


if __name__ == "__main__":
    sys.exit(main())

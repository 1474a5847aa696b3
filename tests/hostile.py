"""A catalogue of hostile and careless inputs, each with the outcome it must get, and the runner that tabulates them.

Every case is a function of a fresh temporary folder and an expectation:

- ``Err(types, pattern)``: it must raise one of ``types`` with a message matching ``pattern`` (which names the
  argument, the element or the file, and the value) -- outcome "clear error"; the right type with another message
  is "unclear error", any other exception "traceback", no exception "accepted silently";
- ``Ok(check)``: a legitimate edge case; it must return a value for which ``check`` is true -- "handled"; a false
  check is "wrong result", an exception "rejected a valid input";
- ``Cli(pattern)``: a command line; it must exit non-zero with exactly one line ``warpnet: error: ...`` matching
  ``pattern`` on stderr and no traceback -- "clear error"; exit 0 is "accepted silently".

The cases live in ``tests/hostile_api.py`` (array API, builders), ``tests/hostile_run.py`` (simulator, solver,
non-finite guard, statics and stability), ``tests/hostile_scenes.py`` (scene files, command line, sweeps),
``tests/hostile_files.py`` (output files, locks, signals, mesh and USD files) and ``tests/hostile_usd.py`` (USD
primvars, stage metadata, transforms, mesh colliders), on the framework of ``tests/hostile_core.py``.

``python tests/hostile.py`` runs every group in a child process (a case that kills the interpreter is "crash", one
that runs past its time limit -- ``HOSTILE_TIMEOUT`` seconds, 120 by default -- "hang") and prints the table of
docs/reliability.md. ``tests/test_hostile.py``
runs the same cases under pytest.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hostile_core import CASES, ENV, ROOT, Case, Cli, Err

# The catalogue, one module per theme, imported in the order of the table; each registers its cases in CASES.
CATALOGUE = ("hostile_api", "hostile_run", "hostile_scenes", "hostile_files", "hostile_usd")
for _name in CATALOGUE:
    importlib.import_module(_name)

# -- running and classifying --------------------------------------------------------------------------------------
OUTCOMES = (
    "clear error",
    "handled",
    "unclear error",
    "traceback",
    "accepted silently",
    "wrong result",
    "rejected a valid input",
    "crash",
    "hang",
)
GOOD = ("clear error", "handled")


class _Hang(BaseException):
    """Raised by the runner's alarm: a case ran past its time limit (not an Exception, so no handler takes it)."""


def run_case(c: Case) -> tuple[str, str]:
    """(outcome, detail) of one case, run in a fresh temporary folder."""
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        try:
            value = c.run(tmp)
        except BaseException as exc:  # noqa: BLE001  (a case may raise anything; classifying it is the point)
            if isinstance(exc, _Hang) or (isinstance(exc, KeyboardInterrupt) and not isinstance(c.expect, Err)):
                raise
            msg = f"{type(exc).__name__}: {exc}"
            if isinstance(c.expect, Err):
                types = c.expect.types() if callable(c.expect.types) else c.expect.types
                if isinstance(exc, types):
                    ok = re.search(c.expect.pattern, str(exc), re.S)
                    return ("clear error" if ok else "unclear error"), msg
                return "traceback", msg
            return ("traceback" if isinstance(c.expect, Cli) else "rejected a valid input"), msg
        if isinstance(c.expect, Err):
            return "accepted silently", repr(value)[:200]
        if isinstance(c.expect, Cli):
            rc, err = value
            lines = [ln for ln in err.splitlines() if ln.strip()]
            if rc == 0:
                return "accepted silently", err
            if "Traceback" in err:
                return "traceback", err
            one = len(lines) == 1 and lines[0].startswith("warpnet: error: ")
            return ("clear error" if one and re.search(c.expect.pattern, lines[0]) else "unclear error"), err
        check = c.expect.check
        return ("handled" if check is None or check(value) else "wrong result"), repr(value)[:200]


def _child(group: str, start: int, timeout: float) -> None:
    import warp as wp

    wp.config.quiet = True
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING

    def alarm(signum, frame):
        raise _Hang()

    signal.signal(signal.SIGALRM, alarm)
    cases = [c for c in CASES if c.group == group]
    for k in range(start, len(cases)):
        print(json.dumps({"start": k}), flush=True)
        signal.alarm(int(timeout))
        try:
            outcome, detail = run_case(cases[k])
        except _Hang:
            outcome, detail = "hang", f"> {timeout:g} s"
        finally:
            signal.alarm(0)
        print(json.dumps({"case": k, "outcome": outcome, "detail": detail[:300]}), flush=True)


def report(timeout: float = 120.0) -> dict:
    """Run every group in child processes; returns {group: {outcome: count}} and prints failures."""
    table, failures = {}, []
    for group in dict.fromkeys(c.group for c in CASES):
        cases = [c for c in CASES if c.group == group]
        counts = dict.fromkeys(OUTCOMES, 0)
        start = 0
        while start < len(cases):
            proc = subprocess.run(
                [sys.executable, __file__, "--child", group, str(start), str(timeout)],
                capture_output=True,
                text=True,
                env=ENV,
                cwd=ROOT,
            )
            done, current = start, start
            for line in proc.stdout.splitlines():
                if not line.startswith("{"):
                    continue
                rec = json.loads(line)
                if "start" in rec:
                    current = rec["start"]
                else:
                    counts[rec["outcome"]] += 1
                    if rec["outcome"] not in GOOD:
                        failures.append((group, cases[rec["case"]].name, rec["outcome"], rec["detail"]))
                    done = rec["case"] + 1
            if done < len(cases):  # the child died inside case `current`
                counts["crash"] += 1
                failures.append((group, cases[current].name, "crash", proc.stderr[-300:]))
                done = current + 1
            start = done
        table[group] = counts
    for f in failures:
        print("FAIL", *f, sep=" | ", file=sys.stderr)
    return table


def markdown(table: dict) -> str:
    cols = [o for o in OUTCOMES]
    head = "| class of input | tried | " + " | ".join(cols) + " |"
    rule = "|---|---:|" + "---:|" * len(cols)
    rows = [f"| {g} | {sum(c.values())} | " + " | ".join(str(c[o]) for o in cols) + " |" for g, c in table.items()]
    total = {o: sum(c[o] for c in table.values()) for o in cols}
    rows.append(f"| **all** | **{sum(total.values())}** | " + " | ".join(f"**{total[o]}**" for o in cols) + " |")
    return "\n".join([head, rule, *rows])


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        sys.path.insert(0, str(ROOT))
        _child(sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
    else:
        t0 = time.perf_counter()
        limit = float(os.environ.get("HOSTILE_TIMEOUT", "120"))
        print(markdown(report(limit)))
        print(f"\n{len(CASES)} cases in {time.perf_counter() - t0:.0f} s", file=sys.stderr)

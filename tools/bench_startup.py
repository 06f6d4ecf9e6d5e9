#!/usr/bin/env python3
"""Start-up benchmark (merged by tools/bench.py as area ``startup``; issue 22 item 3).

``run(quick)`` returns ``{"startup_s": {"median": s, "p99": s, "runs": n, "samples": [...],
"command": "..."}}``: the wall time from the shell starting the process to the first physics
step of ::

    rovertrac run scenarios/thesis-ch5-case1.yaml --set sim.duration_s=0.1 --out TMP --quiet

(the base scenario, the defaults: recording and figures on), over ``runs`` fresh processes
(9; 3 with ``quick``). The parent notes ``time.time()`` just before it starts the process; the
child is the CLI's own ``main`` behind a few lines that wrap the plant the run builds, so that
its first ``step_hold``/``step`` call writes ``time.time()`` to a pipe (the 0.1 s run after it
pays one list check per hold). Those lines import
``sil.run.loop`` and ``sil.scenario.adapters`` before ``main`` does, which every run imports
anyway (so the start-up measured is the run's). ``python tools/bench_startup.py`` prints the
JSON; ``--runs N`` sets the repetitions, ``--tree DIR`` measures another checkout (e.g. the
parent commit's), further arguments go to ``rovertrac run`` (e.g. ``--no-recording``).
``cpu_median`` is the CPU time (user + system) the process used by its first step, which
a loaded machine inflates less than the wall time.

The tree's bytecode is cached (``PYTHONPYCACHEPREFIX`` in a temporary folder, written by the
warm-up run, ``PYTHONDONTWRITEBYTECODE`` dropped for the child), as it is for any installed or
once-used tree; with ``PYTHONDONTWRITEBYTECODE=1`` in the environment every run would otherwise
compile the tree's ~60 modules from source, about 0.4 s that no user pays. ``--no-bytecode``
measures that way (``bytecode_cached`` says which).

``--exit`` (:func:`exit_cost`; not a key of ``tools/bench.py``): the other end of a command, the
wall time from :func:`sil.cli.main`'s return to the end of the process, of ``rovertrac run`` of case
1 for 0.5 s (recording and figures on; ``--no-figures`` and other arguments are passed on), with the
console script's exit (:func:`sil.cli.console`: ``gc.freeze`` before the interpreter's exit) and
with the plain one, alternating in ``runs`` pairs of fresh processes; ``saved_s`` is the difference of
the medians.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIO = os.path.join("scenarios", "thesis-ch5-case1.yaml")

_CHILD = r"""
import os, resource, sys, time
fd = int(sys.argv[1])
import sil.cli  # first, as the console script imports it (a cheap import: tests/test_startup_imports.py)
try:
    from sil.scenario import adapters
except ImportError:  # a tree from before sil/'s sub-packages (for --tree)
    from sil import adapters

_build = adapters.build_plant
def build_plant(sc):
    plant = _build(sc)
    names = [n for n in ("step_hold", "step") if callable(getattr(plant, n, None))]
    originals = {n: getattr(plant, n) for n in names}
    seen = []
    def first(name):
        def call(*a, **kw):
            if not seen:  # the loop keeps the bound method it looked up: one check per call after this
                seen.append(True)
                ru = resource.getrusage(resource.RUSAGE_SELF)
                os.write(fd, f"{time.time()!r} {ru.ru_utime + ru.ru_stime!r}".encode())
                os.close(fd)
            return originals[name](*a, **kw)
        return call
    for n in names:
        setattr(plant, n, first(n))
    return plant
adapters.build_plant = build_plant
from sil.cli import main
sys.argv = ["rovertrac", *sys.argv[2:]]
raise SystemExit(main())
"""


def _child(code: str, args: list[str], cwd: str, pycache: str | None, what: str) -> tuple[bytes, float]:
    """Run ``python -c code FD *args`` in ``cwd`` (the tree on PYTHONPATH; its bytecode in
    ``pycache`` if given): (what the child wrote to the pipe FD, ``time.time()`` at its end)."""
    r, w = os.pipe()
    env = dict(os.environ, PYTHONPATH=cwd)
    if pycache is not None:  # the tree's bytecode cached (in pycache), as any installed or used tree has it
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = pycache
    p = subprocess.Popen([sys.executable, "-c", code, str(w), *args], cwd=cwd, env=env, pass_fds=(w,),
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    os.close(w)
    with os.fdopen(r, "rb") as fh:
        mark = fh.read()
    _, err = p.communicate(timeout=300)
    t_end = time.time()
    if p.returncode != 0 or not mark:
        raise RuntimeError(f"{what} run failed ({p.returncode}): {err.decode()[-2000:]}")
    return mark, t_end


def startup_once(out_dir: str, cwd: str = ROOT, extra: list[str] | None = None,
                 pycache: str | None = None) -> tuple[float, float]:
    """(wall seconds from starting the process to its first physics step, the CPU seconds the
    process used by then) of one fresh process."""
    t0 = time.time()
    mark, _ = _child(_CHILD, ["run", SCENARIO, "--set", "sim.duration_s=0.1", "--out", out_dir, "--quiet", "--force",
                              *(extra or [])], cwd, pycache, "start-up")
    t_mark, cpu = mark.split()
    return float(t_mark) - t0, float(cpu)


def _p99(xs: list[float]) -> float:
    return statistics.quantiles(xs, n=100, method="inclusive")[98] if len(xs) > 1 else xs[0]


def startup(runs: int = 9, cwd: str = ROOT, extra: list[str] | None = None, bytecode: bool = True) -> dict:
    with tempfile.TemporaryDirectory() as d:
        cache = os.path.join(d, "pycache") if bytecode else None
        startup_once(os.path.join(d, "warm"), cwd, extra, cache)  # the C builds, the bytecode, the OS file cache
        both = [startup_once(os.path.join(d, f"r{i}"), cwd, extra, cache) for i in range(runs)]
    xs, cpu = [b[0] for b in both], [b[1] for b in both]
    return {"median": round(statistics.median(xs), 3), "p99": round(_p99(xs), 3), "runs": runs,
            "samples": [round(x, 3) for x in xs],
            "cpu_median": round(statistics.median(cpu), 3),  # user + system CPU by the first step: less load-bound
            "bytecode_cached": bytecode,
            "command": f"rovertrac run {SCENARIO} --set sim.duration_s=0.1 --out TMP --quiet"}


_EXIT_CHILD = r"""
import gc, os, sys, time
fd, freeze = int(sys.argv[1]), sys.argv[2] == "1"
from sil.cli import main
sys.argv = ["rovertrac", *sys.argv[3:]]
rc = main()
if freeze:  # what sil.cli.console does after main
    gc.freeze()
os.write(fd, repr(time.time()).encode())
os.close(fd)
raise SystemExit(rc)
"""


def exit_once(out_dir: str, freeze: bool, cwd: str = ROOT, extra: list[str] | None = None,
              pycache: str | None = None) -> float:
    """Wall seconds from ``main``'s return to the end of one fresh ``rovertrac run`` process."""
    mark, t_end = _child(_EXIT_CHILD, ["1" if freeze else "0", "run", SCENARIO, "--set", "sim.duration_s=0.5", "--out",
                                       out_dir, "--quiet", "--force", *(extra or [])], cwd, pycache, "exit")
    return t_end - float(mark)


def exit_cost(runs: int = 9, cwd: str = ROOT, extra: list[str] | None = None) -> dict:
    """``--exit``: see the module docstring."""
    got: dict[bool, list[float]] = {True: [], False: []}
    with tempfile.TemporaryDirectory() as d:
        cache = os.path.join(d, "pycache")
        startup_once(os.path.join(d, "warm"), cwd, extra, cache)
        for i in range(runs):
            for freeze in (True, False):
                got[freeze].append(exit_once(os.path.join(d, f"e{i}-{int(freeze)}"), freeze, cwd, extra, cache))
    out = {("console" if f else "plain"): {"median": round(statistics.median(v), 3), "p99": round(_p99(v), 3),
                                             "samples": [round(x, 3) for x in v]} for f, v in got.items()}
    out["saved_s"] = round(out["plain"]["median"] - out["console"]["median"], 3)
    out["runs"] = runs
    out["command"] = f"rovertrac run {SCENARIO} --set sim.duration_s=0.5 --out TMP --quiet " + " ".join(extra or [])
    return out


def run(quick: bool = False) -> dict:
    return {"startup_s": startup(3 if quick else 9)}


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--tree", default=ROOT, help="the source tree to measure (default: this one)")
    ap.add_argument("--no-bytecode", action="store_true",
                    help="keep PYTHONDONTWRITEBYTECODE as the environment has it (every run compiles the tree's modules)")
    ap.add_argument("--exit", action="store_true", help="time the exit instead (main's return to the process's end)")
    a, extra = ap.parse_known_args()
    if a.exit:
        print(json.dumps({"exit_s": exit_cost(a.runs, a.tree, extra)}, indent=2))
        raise SystemExit(0)
    print(json.dumps({"startup_s": startup(a.runs, a.tree, extra, bytecode=not a.no_bytecode)}, indent=2))

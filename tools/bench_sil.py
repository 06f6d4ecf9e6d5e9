#!/usr/bin/env python3
"""SIL harness benchmark (merged by tools/bench.py): ``thesis-ch5-case1``, variant ``optimal``.

``run(quick)`` returns::

    {"sil_realtime_factor": {"with_recording": x, "without_recording": x},
     "sil_step_us": {"physics": us per physics step, "controller": us per control step,
                     "logging": us per control step (buffer append + files, amortised)},
     "sil_logging_fraction": logging time / loop wall time}

Real-time factor = simulated time / wall time of the loop plus the output files (the plant
and controller construction and the imports are outside). Medians of 3 repetitions (1 with
``quick``). Pin to one core for comparable numbers: ``taskset -c 0 python tools/bench_sil.py``.
Aims (issue 5): >= 5x real time with recording, logging <= 10 % of the loop.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

SCENARIO = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")


def _once(duration_s: float, recording: bool) -> dict[str, float]:
    from sil.loop import run
    from sil.scenario import load_scenario

    sc = load_scenario(SCENARIO, variant="optimal", sets=[f"sim.duration_s={duration_s}"])
    timers: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        res = run(sc, d, recording=recording, progress=False, timers=timers)
        total = time.perf_counter() - t0
    if res.status != "ok":
        raise RuntimeError(f"benchmark run ended {res.status}: {res.reason}")
    sim_t = res.summary["sim"]["duration_s"]
    loop_wall = timers["wall"] + timers["writing"]
    return {"rtf": sim_t / loop_wall, "total_s": total,
            "physics_us": 1e6 * timers["physics"] / max(timers["physics_steps"], 1),
            "controller_us": 1e6 * timers["controller"] / max(timers["control_steps"], 1),
            "logging_us": 1e6 * (timers["logging"] + timers["writing"]) / max(timers["control_steps"], 1),
            "logging_fraction": (timers["logging"] + timers["writing"]) / loop_wall}


def run(quick: bool = False) -> dict:
    """Benchmark the SIL loop on thesis-ch5-case1 (optimum); see the module docstring."""
    duration = 5.0 if quick else 20.0
    reps = 1 if quick else 3
    _once(0.2, True)  # warm up: imports (rerun, trimesh, mujoco) and the C override build
    with_rec = [_once(duration, True) for _ in range(reps)]
    without = [_once(duration, False) for _ in range(reps)]

    def med(rows: list[dict], k: str) -> float:
        return float(statistics.median(r[k] for r in rows))

    return {
        "sil_realtime_factor": {"with_recording": med(with_rec, "rtf"), "without_recording": med(without, "rtf")},
        "sil_step_us": {"physics": med(with_rec, "physics_us"), "controller": med(with_rec, "controller_us"),
                        "logging": med(with_rec, "logging_us")},
        "sil_logging_fraction": med(with_rec, "logging_fraction"),
    }


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=2, sort_keys=True))

#!/usr/bin/env python3
"""Benchmarks of rovertrac (not timed tests).

``python tools/bench.py --json`` prints one JSON object. Each area contributes its keys from
a module ``tools/bench_<area>.py`` exposing ``run(quick: bool) -> dict``; this script merges
them. Pin to one core for comparable numbers: ``taskset -c 0 python tools/bench.py --json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_core  # noqa: E402
import bench_gym  # noqa: E402
import bench_ratios  # noqa: E402
import bench_sil  # noqa: E402
import bench_startup  # noqa: E402
import bench_sweep  # noqa: E402
import bench_traction  # noqa: E402
import bench_twin  # noqa: E402

AREAS = {"core": bench_core.run, "traction": bench_traction.run, "twin": bench_twin.run, "sil": bench_sil.run,
         "sweep": bench_sweep.run, "gym": bench_gym.run, "startup": bench_startup.run,
         "ratios": bench_ratios.run}  # area -> tools/bench_<area>.py's run(quick)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print only the JSON object")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    ap.add_argument("--only", choices=AREAS, action="append", help="run only these areas")
    args = ap.parse_args(argv)
    out: dict = {}
    for area in args.only or AREAS:
        res = AREAS[area](quick=args.quick)
        for k, v in res.items():
            if isinstance(v, dict) and isinstance(out.get(k), dict):
                clash = [s for s in v if s in out[k] and out[k][s] != v[s]]
                if clash:  # two areas measuring under one name: a bench bug, not a result to overwrite
                    raise SystemExit(f"bench.py: {area} reports {k}.{clash[0]} again with another value")
                out[k].update(v)
            else:
                out[k] = v
        if not args.json:
            print(f"[{area}] done", file=sys.stderr)
    print(json.dumps(out, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

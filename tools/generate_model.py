#!/usr/bin/env python3
"""Write the MJCF files of the lunar-rover twin from a parameter set.

``python tools/generate_model.py [--set thesis-ch5] [--out models/lunar_rover]`` writes
``rover.xml`` (the robot), ``scene.xml`` and ``scene_terrain.xml`` (scenes that include
it). The text comes from :func:`sil.twin.mjcf.generate`, a pure function of the
:class:`~rovertrac.params.RoverParams`: the same parameters give identical bytes (tested in
``tests/test_twin_model.py``).
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rovertrac.params import RoverParams, builtin  # noqa: E402
from sil.twin.mjcf import generate  # noqa: E402

DEFAULT_OUT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "models", "lunar_rover")


def write(p: RoverParams, out_dir: str) -> list[str]:
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for name, text in generate(p).items():
        path = os.path.join(out_dir, name)
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        paths.append(path)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", default="thesis-ch5", help="built-in parameter set")
    ap.add_argument("--out", default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    for path in write(builtin(args.set), args.out):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

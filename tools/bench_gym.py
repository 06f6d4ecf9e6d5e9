#!/usr/bin/env python3
"""Speed of the Gymnasium environment rovertrac/Traction-v0 and a random-agent baseline.

``run(quick)`` -> ``{"gym_steps_per_s": {"single": ..., "vector2": ...}, "gym_baseline": {...}}``
(merged by ``tools/bench.py``): agent steps (control steps, 100 Hz) per second of wall time on
thesis-ch5-case1, variant optimal, residual mode, over ``sim.duration_s`` (5 s; 2 s quick) from
``reset``, the episode's end (metrics) included:

* ``single``: one env, zero actions;
* ``vector2``: ``gymnasium.vector.AsyncVectorEnv`` with 2 workers, summed over both.

``gym_baseline``: the mean episode return and length of zero residuals (the thesis optimum
alone), of uniform random residuals of ±5 % of the action bounds, and of uniform random torques
(``torques`` mode, the full bounds), seeds 0..2, with the same duration. ``python tools/bench_gym.py``.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import sil.gym  # noqa: E402,F401
from sil.gym import ENV_ID  # noqa: E402

SCENARIO = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenarios", "thesis-ch5-case1.yaml")


def _kw(duration: float, mode: str = "residual") -> dict:
    return dict(scenario=SCENARIO, variant="optimal", sets=[f"sim.duration_s={duration}"], action_mode=mode)


def _single(duration: float) -> float:
    env = gymnasium.make(ENV_ID, **_kw(duration))
    t0 = time.perf_counter()
    env.reset(seed=0)
    n, done = 0, False
    zero = np.zeros(env.action_space.shape)
    while not done:
        _, _, term, trunc, _ = env.step(zero)
        n, done = n + 1, term or trunc
    wall = time.perf_counter() - t0
    env.close()
    return n / wall


def _vector(duration: float) -> float:
    venv = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make(ENV_ID, **_kw(duration))] * 2)
    venv.reset(seed=[0, 1])  # (worker start-up not timed)
    n_env = int(round(duration * 100))
    zero = np.zeros((2, *venv.single_action_space.shape))
    t0 = time.perf_counter()
    for _ in range(n_env):
        venv.step(zero)
    wall = time.perf_counter() - t0
    venv.close()
    return 2 * n_env / wall


def _episode(mode: str, duration: float, seed: int, scale: float | None) -> tuple[float, int, bool]:
    env = gymnasium.make(ENV_ID, **_kw(duration, mode))
    env.reset(seed=seed)
    env.action_space.seed(seed)
    ret, n, done, term = 0.0, 0, False, False
    while not done:
        a = np.zeros(env.action_space.shape) if scale is None else scale * env.action_space.sample()
        _, r, term, trunc, _ = env.step(a)
        ret, n, done = ret + r, n + 1, term or trunc
    env.close()
    return ret, n, term


def run(quick: bool = False) -> dict:
    duration = 2.0 if quick else 5.0
    single = statistics.median(_single(duration) for _ in range(1 if quick else 3))
    vector = _vector(duration)
    base = {}
    for name, mode, scale in (("residual_zero", "residual", None), ("residual_random_5pct", "residual", 0.05),
                              ("torques_random", "torques", 1.0)):
        eps = [_episode(mode, duration, s, scale) for s in range(3)]
        base[name] = {"mean_return": statistics.fmean(e[0] for e in eps), "mean_steps": statistics.fmean(e[1] for e in eps),
                      "terminated": sum(e[2] for e in eps), "episodes": len(eps)}
    return {"gym_steps_per_s": {"single": single, "vector2": vector},
            "gym_baseline": {"duration_s": duration, **base}}


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=2, sort_keys=True))

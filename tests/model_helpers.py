"""Helpers shared by the tests of the matrix models (Q1, Q2): random states, directional
derivatives by central differences, and the decorator running a property over every parameter
set and many seeds."""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st


def random_state(seed: int, q_blocks: Sequence[tuple[float, float, int]], eta_max: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(q, η): q drawn uniformly block by block, each block (low, high, count), then η (2,)
    uniform in [-eta_max, eta_max), all from ``default_rng(seed)`` in that order."""
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(lo, hi, n) for lo, hi, n in q_blocks])
    return q, rng.uniform(-eta_max, eta_max, 2)


def directional_derivative(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, v: np.ndarray,
                           h: float = 1e-6) -> np.ndarray:
    """d/ds f(x + s v) at s = 0 by the central difference (error O(h²))."""
    return (f(x + h * v) - f(x - h * v)) / (2 * h)


def over_params_and_seeds(params, max_examples: int):
    """The test runs for each parameter set (argument ``p``) and ``max_examples`` seeds (``seed``)."""
    def wrap(test):
        test = settings(max_examples=max_examples, deadline=None)(test)
        test = given(seed=st.integers(0, 10**6))(test)
        return pytest.mark.parametrize("p", params, ids=lambda p: p.name)(test)
    return wrap

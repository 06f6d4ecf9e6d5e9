"""The shipped scenarios, sweeps and model, found where a relative path does not exist.

A source checkout has them at its root (``scenarios/``, ``sweeps/``, ``models/``); an installed
wheel carries copies in ``sil/shipped/`` (``setup.py`` puts them there). :func:`find` keeps a path
that exists as it is, and otherwise looks the same relative path up in those two places, so
``rovertrac compare scenarios/thesis-ch5-case1.yaml`` runs from any folder after ``pip install``.
A sweep's ``scenario:`` (``../scenarios/...``, relative to the sweep file) then resolves inside
the same tree.
"""

from __future__ import annotations

import os

__all__ = ["find", "roots"]

_SIL = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def roots() -> tuple[str, ...]:
    """Where shipped files are looked up, in order: the installed copy, then the source tree's root."""
    return os.path.join(_SIL, "shipped"), os.path.dirname(_SIL)


def find(path: str) -> str:
    """``path`` if it exists or is absolute; else its shipped copy when there is one; else ``path``."""
    if not path or os.path.isabs(path) or os.path.exists(path):
        return path
    for root in roots():
        cand = os.path.join(root, path)
        if os.path.exists(cand):
            return cand
    return path

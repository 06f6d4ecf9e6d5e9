"""Every label the recording shows must be drawable by the Rerun viewer's bundled font.

The viewer (0.41) ships only the Inter font and *panics* on a glyph it lacks (seen with
U+2225 "∥" in a series name: the viewer crashed on opening the recording). Inter covers Latin,
Greek and combining diacritics; the set below is what rovertrac uses and is known to render.
"""

from __future__ import annotations

import unicodedata
from pathlib import Path

import pytest

from rovertrac.wheels import WHEELS

SAFE_NON_ASCII = set("λτμηψδθσϖεκβΛΥΦΠ²³·̂̇°±×−") | {"\u0302", "\u0307"}


def _strings(obj, seen=None):
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, str):
        yield obj
    elif isinstance(obj, (list, tuple, set)):
        for x in obj:
            yield from _strings(x, seen)
    elif isinstance(obj, dict):
        for x in obj.values():
            yield from _strings(x, seen)
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("rerun"):
        yield from _strings(vars(obj), seen)


def _bad_chars(texts):
    return sorted({(c, unicodedata.name(c, "?")) for t in texts for c in t if ord(c) > 127 and c not in SAFE_NON_ASCII})


@pytest.mark.parametrize("variants", [[None], ["pinv", "optimal"]])
def test_blueprint_labels_use_drawable_glyphs(variants):
    from sil.view.recording import blueprint

    texts = list(_strings(blueprint(variants)))
    assert any(f"{WHEELS[0]} " in t for t in texts), "blueprint walk found no view names"
    assert _bad_chars(texts) == []


def test_recorded_labels_use_drawable_glyphs(tmp_path):
    """A short real comparison on the twin: every string stored in the recording."""
    from rerun.chunk import RrdReader

    from sil.cli import main

    out = tmp_path / "cmp"
    # the recording only: the figures of this comparison are checked by tests/test_cli.py::test_shipped_scenarios_run_to_ok,
    # and the variants run in this process (the head writes the recording from their files either way)
    rc = main(["compare", str(Path(__file__).parents[1] / "scenarios" / "thesis-ch5-case1.yaml"), "--set", "sim.duration_s=0.3",
               "--out", str(out), "--no-figures", "--workers", "1"])
    assert rc == 0
    texts = []
    for ch in RrdReader(str(out / "recording.rrd")).stream():
        rb = ch.to_record_batch()
        for f, col in zip(rb.schema, rb.columns):
            if "name" in f.name.lower() or "text" in f.name.lower() or "label" in f.name.lower():
                texts.extend(_strings(col.to_pylist()))
    texts = [t for t in texts if t]
    assert any("estimated" in t for t in texts), "no series names found in the recording"
    assert _bad_chars(texts) == []

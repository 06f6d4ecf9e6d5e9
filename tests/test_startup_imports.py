"""Start-up pays only for what a command uses (issue 22, item 3): the libraries a command
imports, read from ``sys.modules`` of a fresh interpreter (a property, not a timing; the
start-up time itself is ``tools/bench.py`` key ``startup_s``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASE1 = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")
HEAVY = ("matplotlib", "ray", "rerun", "trimesh", "mujoco", "scipy", "pyarrow", "pydantic")

_PROBE = """
import json, sys
from sil.cli import main
try:
    rc = main(sys.argv[1:])
except SystemExit as e:
    rc = e.code
print(json.dumps({"rc": rc, "modules": sorted({m.split(".")[0] for m in sys.modules} | set(sys.modules))}))
"""


def _imported(*argv: str) -> tuple[int, set[str]]:
    """(exit code, the modules imported) of ``rovertrac ARGV`` run in a fresh interpreter."""
    r = subprocess.run([sys.executable, "-c", _PROBE, *argv], cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT),
                       capture_output=True, text=True, timeout=300)
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    return doc["rc"], set(doc["modules"])


def test_importing_the_cli_imports_no_heavy_library():
    r = subprocess.run([sys.executable, "-c", "import json, sys, sil.cli; print(json.dumps(sorted(sys.modules)))"],
                       cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT), capture_output=True, text=True, timeout=120)
    mods = set(json.loads(r.stdout))
    assert "sil.cli" in mods
    assert not mods & set(HEAVY), sorted(mods & set(HEAVY))


def test_version_imports_no_heavy_library():
    """--version reports the MuJoCo version and which C cores are active, so it loads MuJoCo and
    the cores; nothing else heavy (SciPy is allowed: the short-horizon gains and the Python
    allocators import it at first use)."""
    rc, mods = _imported("--version")
    assert rc == 0
    heavy = set(HEAVY) - {"mujoco", "scipy"}
    assert not mods & heavy, sorted(mods & heavy)


@pytest.mark.parametrize("recording", [False, True])
def test_a_run_imports_neither_matplotlib_ray_nor_a_mesh_library(tmp_path, recording):
    """A run on the twin without figures: no matplotlib, Ray, trimesh, scipy.stats; without a
    recording also no Rerun SDK (the manifest reads Rerun's version from its bindings)."""
    rc, mods = _imported("run", CASE1, "--variant", "optimal", "--set", "sim.duration_s=0.05", "--no-figures",
                         "--quiet", "--out", str(tmp_path / "r"), *([] if recording else ["--no-recording"]))
    assert rc == 0
    assert {"mujoco", "sil.run.loop"} <= mods  # it did run the twin
    assert not mods & {"matplotlib", "ray", "trimesh", "scipy.stats"}, sorted(mods & {"matplotlib", "ray", "trimesh"})
    assert ("rerun" in mods) == recording
    man = json.loads((tmp_path / "r" / "manifest.json").read_text())
    import rerun

    assert man["versions"]["rerun-sdk"] == rerun.__version__


_EXIT_PROBE = """
import atexit, gc, json, sys
out = sys.argv[1]
def note():  # an exit handler registered before the command: it still runs, after the freeze
    with open(out, "w") as fh:
        json.dump({"frozen": gc.get_freeze_count()}, fh)
atexit.register(note)
sys.argv = ["rovertrac", *sys.argv[2:]]
from sil.cli import console
raise SystemExit(console())
"""


def test_the_console_exit_freezes_the_collector_and_keeps_the_exit_handlers_and_the_output(tmp_path):
    """The console script (:func:`sil.cli.console`, also ``python -m sil.cli``) freezes the
    collector before the interpreter's exit (issue 22: about 0.2 s off a run's exit,
    ``tools/bench_startup.py --exit``); the exit is otherwise the usual one: the exit handlers run
    and a piped stdout is whole, the same text as :func:`sil.cli.main` prints in process."""
    import tomllib

    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as fh:
        assert tomllib.load(fh)["project"]["scripts"]["rovertrac"] == "sil.cli:console"
    note = tmp_path / "note.json"
    r = subprocess.run([sys.executable, "-c", _EXIT_PROBE, str(note), "validate", CASE1], cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=ROOT), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert json.loads(note.read_text())["frozen"] > 10_000  # the command's objects, the libraries' among them
    plain = subprocess.run([sys.executable, "-c", "import sys; from sil.cli import main; raise SystemExit(main(sys.argv[1:]))",
                            "validate", CASE1], cwd=ROOT,
                           env=dict(os.environ, PYTHONPATH=ROOT), capture_output=True, text=True, timeout=300)
    assert plain.returncode == 0 and r.stdout == plain.stdout and r.stdout.strip()

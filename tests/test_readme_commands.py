"""Every command in the README's code blocks runs (shortened to 0.3 s of simulated time).

Skipped, and only these: the virtual-environment, pip and wheel steps (the test runs in this
environment; .ci/install-check runs the wheel's), ``python -m pytest`` (the suite itself) and
``rovertrac view`` (a viewer that waits for a window or a browser). ``python -c`` lines run as they are. ``rovertrac`` runs as ``python -m sil.cli`` from this
checkout, in a scratch folder that links ``scenarios/``; the commands run in README order
(``plot`` reads the folder an earlier ``compare`` wrote), each ``rovertrac sweep`` command in a
test of its own (they read nothing the others write). ``rovertrac sweep`` commands run with
``--dry-run``: every run of the campaign is resolved and validated and the run table printed, but a
whole campaign is minutes of simulation (tiny campaigns run for real in tests/test_sweep.py and
tests/test_sweep_ray.py).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHORT = "sim.duration_s=0.3"
SKIP = (re.compile(r"^python3? -m venv\b"), re.compile(r"^\. \S+/activate$"), re.compile(r"^pip install\b"),
        re.compile(r"^python3? -m pytest\b"), re.compile(r"^rovertrac view\b"), re.compile(r"^python3? -m build\b"),
        re.compile(r"^/tmp/v/bin/pip install\b"), re.compile(r"^cd /tmp$"), re.compile(r"^PATH=/tmp/v/bin rovertrac\b"))


def readme_commands() -> list[str]:
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    cmds = []
    for block in re.findall(r"```(?:bash|sh|console)\n(.*?)```", text, re.S):
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if not line:
                continue
            for part in (p.strip() for p in line.split("&&")):
                if not any(r.search(part) for r in SKIP):
                    cmds.append(part)
    return cmds


def shortened(cmd: str) -> list[str]:
    argv = shlex.split(cmd)
    if argv[:2] in (["python", "-c"], ["python3", "-c"]):
        return [sys.executable, *argv[1:]]
    assert argv[0] == "rovertrac", f"README command that is not rovertrac: {cmd}"
    argv = [sys.executable, "-m", "sil.cli", *argv[1:]]
    if len(argv) > 3 and argv[3] in ("run", "compare", "validate"):
        argv += ["--set", SHORT, "--quiet"] if argv[3] != "validate" else ["--set", SHORT]
    if len(argv) > 3 and argv[3] == "sweep":
        argv += ["--dry-run"]
    return argv


def test_readme_has_the_commands_we_expect():
    cmds = readme_commands()
    verbs = [shlex.split(c)[1] for c in cmds]
    for v in ("validate", "run", "compare", "plot", "model", "--version", "sweep"):
        assert v in verbs, v


def _is_sweep(cmd: str) -> bool:
    return shlex.split(cmd)[1] == "sweep"


def _runs_in(tmp_path, cmds: list[str]) -> None:
    """Run ``cmds`` in README order in a scratch folder ``tmp_path`` that links scenarios/ and sweeps/."""
    os.symlink(os.path.join(ROOT, "scenarios"), tmp_path / "scenarios")
    os.symlink(os.path.join(ROOT, "sweeps"), tmp_path / "sweeps")
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    for cmd in cmds:
        r = subprocess.run(shortened(cmd), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"{cmd}\n{r.stderr[-1500:]}"
        assert "Traceback" not in r.stderr, cmd


@pytest.mark.slow
def test_every_readme_command_runs(tmp_path):
    """Every command but the campaigns, in README order (``plot`` reads what ``compare`` wrote)."""
    _runs_in(tmp_path, [c for c in readme_commands() if not _is_sweep(c)])
    assert (tmp_path / "runs" / "thesis-ch5-case1-compare" / "figures" / "tracking_error.png").is_file()
    assert (tmp_path / "rough.xml").is_file()


@pytest.mark.slow
@pytest.mark.parametrize("cmd", [c for c in readme_commands() if _is_sweep(c)])
def test_every_readme_sweep_command_runs(tmp_path, cmd):
    """Each campaign command (``--dry-run``: every run resolved and validated) on its own: they
    read nothing the other commands write, so they can run beside them (pytest-xdist)."""
    _runs_in(tmp_path, [cmd])

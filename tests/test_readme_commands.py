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


READS_A_FOLDER = ("plot", "summarize", "export")  # verbs whose first argument is a folder an earlier command wrote


def _writes(cmd: str) -> str | None:
    """The folder a ``run``/``compare`` command writes (``--out``, or compare's default)."""
    argv = shlex.split(cmd)
    if argv[1] not in ("run", "compare"):
        return None
    if "--out" in argv:
        return argv[argv.index("--out") + 1]
    if argv[1] == "compare":
        return f"runs/{os.path.splitext(os.path.basename(argv[2]))[0]}-compare"
    return None


def command_groups() -> list[list[str]]:
    """Every command but the campaigns, in README order, grouped so that a command reading a folder
    (``plot``, ``summarize``, ``export``) runs after the one that wrote it, in one scratch folder;
    the groups read nothing of each other, so pytest-xdist can run them side by side."""
    groups: list[list[str]] = []
    by_folder: dict[str, list[str]] = {}
    for cmd in (c for c in readme_commands() if not _is_sweep(c)):
        argv = shlex.split(cmd)
        if argv[0] == "rovertrac" and argv[1] in READS_A_FOLDER:
            by_folder[argv[2]].append(cmd)  # KeyError: the README reads a folder before writing it
            continue
        g = [cmd]
        groups.append(g)
        out = _writes(cmd)
        if out is not None:
            by_folder[out] = g
    return groups


def test_command_groups_hold_every_command_once_in_readme_order():
    groups = command_groups()
    flat = [c for g in groups for c in g]
    cmds = [c for c in readme_commands() if not _is_sweep(c)]
    assert sorted(flat) == sorted(cmds)
    for g in groups:  # each group in README order
        assert [cmds.index(c) for c in g] == sorted(cmds.index(c) for c in g)
    assert any(len(g) > 1 for g in groups)  # the README does read back what it wrote


@pytest.mark.slow
@pytest.mark.parametrize("cmds", command_groups(), ids=lambda g: "python-c" if shlex.split(g[0])[1] == "-c" else
                         "-".join(os.path.basename(a).removesuffix(".yaml") for a in shlex.split(g[0])[1:3]))
def test_every_readme_command_runs(tmp_path, cmds):
    """Every command but the campaigns, each group in README order (``plot`` reads what ``compare`` wrote)."""
    _runs_in(tmp_path, cmds)
    for cmd in cmds:
        argv = shlex.split(cmd)
        if argv[1:3] == ["plot", "runs/thesis-ch5-case1-compare"]:
            assert (tmp_path / "runs" / "thesis-ch5-case1-compare" / "figures" / "tracking_error.png").is_file()
        if argv[1:3] == ["model", "export"]:
            assert (tmp_path / argv[4]).is_file()


@pytest.mark.slow
@pytest.mark.parametrize("cmd", [c for c in readme_commands() if _is_sweep(c)])
def test_every_readme_sweep_command_runs(tmp_path, cmd):
    """Each campaign command (``--dry-run``: every run resolved and validated) on its own: they
    read nothing the other commands write, so they can run beside them (pytest-xdist)."""
    _runs_in(tmp_path, [cmd])

"""The CLI as a new user meets it: --version, help with exit codes, command groups alone,
run on a scenario with variants, view without a display, model export of what the scenario asks for."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib

import mujoco
import pytest

from sil import cli

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _cli(*args, env=None):
    e = dict(os.environ, PYTHONPATH=ROOT)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "sil.cli", *args], capture_output=True, text=True, cwd=ROOT, env=e,
                          timeout=600)


def test_version_from_one_place_with_mujoco_and_the_cores():
    """The version is written once (rovertrac/__init__.py, which pyproject.toml reads); --version names
    the MuJoCo version and which C cores are active, and ROVERTRAC_NO_C turns both to Python."""
    import mujoco

    import rovertrac

    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as fh:
        proj = tomllib.load(fh)
    assert "version" not in proj["project"] and "version" in proj["project"]["dynamic"]
    assert proj["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "rovertrac.__version__"}
    r = _cli("--version")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[:2] == [f"rovertrac {rovertrac.__version__}", f"mujoco {mujoco.__version__}"]
    assert lines[2].startswith("controller core: ") and lines[3].startswith("twin step: ")
    assert lines[4].startswith("desired trajectory: ")
    off = _cli("--version", env={"ROVERTRAC_NO_C": "1"}).stdout.splitlines()
    assert off[2:] == ["controller core: Python (ROVERTRAC_NO_C is set)", "twin step: Python (ROVERTRAC_NO_C is set)",
                       "desired trajectory: Python (ROVERTRAC_NO_C is set)"]


def test_help_lists_every_command_and_the_exit_codes():
    r = _cli("--help")
    assert r.returncode == 0
    for cmd in ("run", "compare", "validate", "plot", "view", "model"):
        assert f"\n    {cmd} " in r.stdout, cmd
    for code in ("0 ", "2 ", "3 ", "130"):
        assert f"\n  {code}" in r.stdout, code
    assert "exit codes:" in _cli("run", "--help").stdout


@pytest.mark.parametrize("args", [(), ("model",)])
def test_a_command_group_alone_prints_its_help(args):
    r = _cli(*args)
    assert r.returncode == 2
    assert r.stdout.startswith("usage: rovertrac") and "required" not in r.stdout + r.stderr
    if args:
        assert "export" in r.stdout


def test_run_without_variant_says_it_runs_the_base(tmp_path, capsys):
    # in this process (cli.main, what the console script calls): the message is the command's, not the process's
    p = tmp_path / "v.yaml"
    p.write_text("name: v\nplant: ideal\nsim: {duration_s: 0.05}\nvariants:\n  a: {}\n  b: {}\n")
    code = cli.main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet", "--no-recording", "--no-figures"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "running the base scenario" in err and "a, b" in err
    code = cli.main(["run", str(p), "--variant", "a", "--out", str(tmp_path / "o2"), "--quiet", "--no-recording",
                     "--no-figures"])
    assert code == 0 and "base scenario" not in capsys.readouterr().err


def test_has_display():
    assert not cli.has_display({}, "linux")
    assert cli.has_display({"DISPLAY": ":0"}, "linux") and cli.has_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    assert not cli.has_display({"DISPLAY": ""}, "linux")
    assert cli.has_display({}, "darwin") and cli.has_display({}, "win32")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check is for X11/Wayland")
def test_view_without_display_says_so_in_one_line(tmp_path):
    (tmp_path / "recording.rrd").write_bytes(b"")  # never opened: the check comes first
    env = {"DISPLAY": "", "WAYLAND_DISPLAY": ""}
    r = _cli("view", str(tmp_path), env=env)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "--web" in lines[0], r.stderr


def test_model_export_writes_the_scenarios_terrain_patches_cone_and_name(tmp_path):
    out = tmp_path / "rough.xml"
    path = os.path.join(ROOT, "scenarios", "rough-terrain.yaml")
    assert cli.main(["model", "export", path, str(out), "--variant", "optimal"]) == 0
    text = out.read_text()
    head = text[:text.index("<compiler")]
    assert "scenario rough-terrain, variant optimal" in head and "cone box" in head and "mu_long 0.3" in head
    assert 'parameter set "thesis-ch5". Do not edit' not in text  # the generator's comment is replaced
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.geom("terrain").type == mujoco.mjtGeom.mjGEOM_HFIELD
    g = m.geom("patch0_mu_long_0.3_mu_lat_0.3")
    assert m.geom_contype[g.id] == 0 and m.geom_conaffinity[g.id] == 0  # drawn, never touched
    assert m.geom_size[g.id][:2].tolist() == [2.0, 20.0] and m.geom_pos[g.id][:2].tolist() == [10.0, 0.0]  # x 8..12, y -20..20
    # a scenario with a motor limit exports it as the drive motors' ctrlrange
    out2 = tmp_path / "c2.xml"
    assert cli.main(["model", "export", os.path.join(ROOT, "scenarios", "thesis-ch5-case2.yaml"), str(out2)]) == 0
    m2 = mujoco.MjModel.from_xml_path(str(out2))
    assert m2.actuator_ctrlrange[m2.actuator("drive_FL").id].tolist() == [-100.0, 100.0]

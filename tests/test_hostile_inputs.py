"""A corpus of hostile scenario inputs (issue 10, "Bad input").

Every case must be refused by ``validate`` and by ``run`` alike (one validation path): exit 2
with exactly one stderr line that names the key, no traceback, nothing executed (no run
folder), within 500 MB and at most ``CPU_FACTOR`` times the CPU time of ``rovertrac validate``
on a good file (``good_validate_cpu_s``, measured by this module on the same machine: no
absolute time, which fails on a slower machine), with a wall-clock guard against a hang. The
validation functions are called in-process for the whole corpus; a sample goes through
``python -m sil.cli`` as a subprocess, with the child's CPU time and peak RSS from ``os.wait4``.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import threading
import time
import struct
import zlib

import numpy as np
import pytest

from sil.scenario import ScenarioError, load_scenario, validate_all

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CPU_FACTOR = 3.0  # a refusal, start-up included, costs at most 3x the CPU of validating a good file from the shell
RSS_MB = 500.0
HANG_S = 30.0  # wall-clock guard against a hang only (the machine's cores are shared: the budget is CPU time)

IDEAL = """\
name: hostile
plant: ideal
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 0.5, accel_mps2: 0.1}
sim: {duration_s: 1.0, dt_s: 0.01}
variants:
  optimal: {controller: {distribution: pinv}}
"""

SOIL = """\
name: hostile-soil
plant: mujoco
terrain:
  kind: flat
  soil: {model: bekker, preset: lunar-nominal}
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 0.5, accel_mps2: 0.1}
sim: {duration_s: 1.0, dt_s: 0.002}
"""

TWIN = """\
name: hostile-twin
plant: mujoco
terrain:
  kind: heightfield
  heightfield: {file: ground.npy, size_m: 10.0}
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 0.5, accel_mps2: 0.1}
sim: {duration_s: 1.0}
"""

TWIN_PROC = """\
name: hostile-proc
plant: mujoco
terrain:
  kind: heightfield
  heightfield: {size_m: 16.0, cell_m: 0.25}
sim: {duration_s: 1.0}
"""


def _png(width: int, height: int, rows: bytes | None = None, cut: int | None = None) -> bytes:
    def chunk(t: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + t + body + struct.pack(">I", zlib.crc32(t + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
    if rows is not None:
        data += chunk(b"IDAT", zlib.compress(rows))
    data += chunk(b"IEND", b"")
    return data if cut is None else data[:cut]


def _alias_bomb(levels: int = 9) -> str:
    lines = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]")
    return "name: bomb\n" + "\n".join(lines) + "\ndescription: *a%d\n" % (levels - 1)


def _write(d, name, content):
    p = os.path.join(d, name)
    with open(p, "wb") as fh:
        fh.write(content.encode("utf-8") if isinstance(content, str) else content)
    return p


def _twin_with(d, file_name, payload=None):
    """The TWIN scenario naming ``file_name``; ``payload`` (bytes or a callable(path)) creates it."""
    p = os.path.join(d, file_name)
    if callable(payload):
        payload(p)
    elif payload is not None:
        with open(p, "wb") as fh:
            fh.write(payload)
    return _write(d, "scenario.yaml", TWIN.replace("ground.npy", file_name)), []


def _npy(arr, **kw):
    def make(p):
        with open(p, "wb") as fh:
            np.save(fh, arr, **kw)
    return make


def _npy_truncated(p):
    with open(p, "wb") as fh:
        np.save(fh, np.zeros((50, 50)))
    with open(p, "r+b") as fh:
        fh.truncate(os.path.getsize(p) - 100)


def _npy_huge_header(p):
    header = np.lib.format.header_data_from_array_1_0(np.zeros((2, 2)))
    header["shape"] = (30000, 30000)
    with open(p, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, header)


def _case_yaml(text, *sets, variant=None):
    def make(d):
        return _write(d, "scenario.yaml", text), list(sets), variant
    return make


def _case_bytes(data):
    def make(d):
        return _write(d, "scenario.yaml", data), [], None
    return make


def _case_twin(file_name, payload=None):
    def make(d):
        p, s = _twin_with(d, file_name, payload)
        return p, s, None
    return make


def _case_special(kind):
    def make(d):
        p = os.path.join(d, "scenario.yaml")
        if kind == "fifo":
            os.mkfifo(p)
        elif kind == "dir":
            os.mkdir(p)
        return p, [], None
    return make


def _outside(d, exists):
    outer = os.path.dirname(d)
    target = os.path.join(outer, "outside.npy")
    if exists:
        with open(target, "wb") as fh:
            np.save(fh, np.zeros((10, 10)))
    return _write(d, "scenario.yaml", TWIN.replace("ground.npy", "../outside.npy")), [], None


def _symlink_out(d):
    outer = os.path.join(os.path.dirname(d), "secret.npy")
    with open(outer, "wb") as fh:
        np.save(fh, np.zeros((10, 10)))
    os.symlink(outer, os.path.join(d, "link.npy"))
    return _write(d, "scenario.yaml", TWIN.replace("ground.npy", "link.npy")), [], None


def _variants(n):
    return IDEAL + "".join(f"  v{i}: {{}}\n" for i in range(n))


# id -> (maker, key the one line must start with, words it must contain)
CASES = {
    # the file itself
    "alias-bomb": (_case_yaml(_alias_bomb()), "", "after expanding aliases"),
    "alias-bomb-10": (_case_yaml(_alias_bomb(10)), "", "after expanding aliases"),
    "alias-bomb-merge": (_case_yaml("a: &a {x: 1}\nb: &b {<<: [*a, *a], y: 2}\n" + _alias_bomb()), "", "after expanding aliases"),
    "recursive-alias": (_case_yaml("name: r\ndescription: &x [*x]\n"), "", "recursive alias"),
    "binary-garbage": (_case_bytes(bytes(np.random.default_rng(7).integers(0, 256, 4096, dtype=np.uint8))), "", "not"),
    "nul-byte-in-file": (_case_bytes(b"name: a\x00b\nplant: ideal\n"), "", "NUL byte"),
    "latin1-not-utf8": (_case_bytes("name: caf\u00e9\n".encode("latin-1")), "", "not UTF-8"),
    "empty-file": (_case_bytes(b""), "", "empty scenario"),
    "comments-only": (_case_bytes(b"# nothing here\n\n"), "", "empty scenario"),
    "file-too-large": (_case_bytes(b"# " + b"x" * (1 << 20) + b"\n"), "", "too large"),
    "nesting-1000-lists": (_case_yaml("name: n\ndescription: " + "[" * 1000 + "]" * 1000 + "\n"), "", "nesting"),
    "nesting-1000-maps": (_case_yaml("name: n\nrover: " + "{a: " * 1000 + "1" + "}" * 1000 + "\n"), "", "nesting"),
    "nesting-40-block": (_case_yaml("name: n\nrover:\n" + "".join("  " * (i + 1) + f"k{i}:\n" for i in range(40)) + "  " * 41 + "1\n"),
                         "", "nesting deeper than 32"),
    "top-level-list": (_case_yaml("- 1\n- 2\n"), "", "top level must be a mapping"),
    "two-documents": (_case_yaml("name: a\n---\nname: b\n"), "", "not valid YAML"),
    "python-tag": (_case_yaml("name: !!python/object/apply:os.system ['touch pwned']\n"), "", "not valid YAML"),
    "huge-integer": (_case_yaml("name: h\nsim: {seed: " + "7" * 5000 + "}\n"), "", "cannot be read"),
    "scenario-is-fifo": (_case_special("fifo"), "", "not a regular file"),
    "scenario-is-directory": (_case_special("dir"), "", "is a directory"),
    "scenario-missing": (_case_special("missing"), "", "no such file"),
    "huge-list-value": (_case_yaml("name: l\nsim: {duration_s: [" + ",".join(["1"] * 15000) + "]}\n"), "sim.duration_s", "expected"),
    "too-many-values": (_case_yaml("name: l\ndescription: [" + ",".join(["1"] * 50000) + "]\n"), "", "values in the text"),
    "long-unknown-key": (_case_yaml("name: k\nsim: {" + "k" * 1000 + ": 1}\n"), "sim.kkkk", "unknown key"),
    # names that decide where files go
    "name-nul-escape": (_case_yaml('name: "a\\0b"\n'), "name", "control character"),
    "name-absolute": (_case_yaml(IDEAL.replace("name: hostile", "name: /abs/path")), "name", "path separator"),
    "name-dotdot-path": (_case_yaml(IDEAL.replace("name: hostile", "name: ../../x")), "name", "path separator"),
    "name-dotdot": (_case_yaml(IDEAL.replace("name: hostile", "name: '..'")), "name", "'..'"),
    "name-empty": (_case_yaml(IDEAL.replace("name: hostile", "name: ''")), "name", "empty"),
    "name-too-long": (_case_yaml(IDEAL.replace("name: hostile", "name: " + "n" * 300)), "name", "at most"),
    "name-newline": (_case_yaml(IDEAL.replace("name: hostile", 'name: "a\\nb"')), "name", "control"),
    "variant-dotdot": (_case_yaml(IDEAL + "  '..': {}\n"), "variants...", "'..'"),
    "variant-path": (_case_yaml(IDEAL + "  ../../E: {}\n"), "variants.../../E", "path separator"),
    "variant-absolute": (_case_yaml(IDEAL + "  /tmp/x: {}\n"), "variants./tmp/x", "path separator"),
    "too-many-variants": (_case_yaml(_variants(40)), "variants", "at most"),
    # numbers: .inf / NaN and what cannot run
    "duration-1e308-dot": (_case_yaml(IDEAL, "sim.duration_s=1.0e+308"), "sim.duration_s", "<="),
    "duration-1e308-string": (_case_yaml(IDEAL, "sim.duration_s=1e308"), "sim.duration_s", "write 1.0e+308"),
    "duration-1e7": (_case_yaml(IDEAL, "sim.duration_s=1.0e+7"), "sim.duration_s", "<="),
    "duration-inf": (_case_yaml(IDEAL, "sim.duration_s=.inf"), "sim.duration_s", "finite"),
    "inject-nan-inf": (_case_yaml(IDEAL, "sim.inject_nan_at_s=.inf"), "sim.inject_nan_at_s", "finite"),
    "torque-limit-inf": (_case_yaml(IDEAL, "controller.torque_limit_Nm=.inf"), "controller.torque_limit_Nm", "finite"),
    "max-error-inf": (_case_yaml(IDEAL, "sim.max_error_m=.inf"), "sim.max_error_m", "finite"),
    "settle-inf": (_case_yaml(IDEAL, "output.settle_s=.inf"), "output.settle_s", "finite"),
    "slip-threshold-inf": (_case_yaml(IDEAL, "output.slip_threshold_mps=.inf"), "output.slip_threshold_mps", "finite"),
    "gyro-noise-inf": (_case_yaml(IDEAL, "sensing.noise.gyro_radps=.inf"), "sensing.noise.gyro_radps", "finite"),
    "accel-noise-nan": (_case_yaml(IDEAL, "sensing.noise.accel_mps2=.nan"), "sensing.noise.accel_mps2", "finite"),
    "rear-force-inf": (_case_yaml(IDEAL, "disturbances.rear_lateral.mode=force", "disturbances.rear_lateral.force_N=.inf"),
                       "disturbances.rear_lateral.force_N", "finite"),
    "segment-duration-inf": (_case_yaml(IDEAL, "trajectory.speed_segments.0.duration_s=.inf"),
                             "trajectory.speed_segments[0].duration_s", "finite"),
    "initial-error-nan": (_case_yaml(IDEAL, "trajectory.initial_error_m=[.nan, 0.0]"), "trajectory.initial_error_m[0]", "finite"),
    "grid-too-fine": (_case_yaml(IDEAL, "trajectory.grid_dt_s=1.0e-6"), "trajectory.grid_dt_s", ">="),
    "trajectory-points": (_case_yaml(IDEAL, "sim.duration_s=36000.0", "trajectory.grid_dt_s=0.01"), "trajectory.grid_dt_s", "points"),
    "control-steps": (_case_yaml(IDEAL, "sim.duration_s=36000.0", "sim.dt_s=0.0001", "sim.control_rate_hz=1000.0"),
                      "sim", "control steps"),
    "rover-tf-nan": (_case_yaml(IDEAL, "rover.control.tf=.nan"), "rover.control.tf", "finite"),
    "rover-tf-tiny": (_case_yaml(IDEAL, "controller.tracking=opid", "rover.control.tf=1.0e-200"), "rover.control.tf", "overflow"),
    "ors-eps1": (_case_yaml(IDEAL, "controller.tracking=ors", "controller.gains.eps1=0.5"), "controller.gains.eps1", "Assumption 4.4"),
    "rover-geometry-inf": (_case_yaml(IDEAL, "rover.geometry.L=.inf"), "rover.geometry.L", "finite"),
    "gain-string-exponent": (_case_yaml(IDEAL, "controller.gains.Kp=1e3"), "controller.gains.Kp", "write 1.0e+3"),
    "twin-dt": (_case_yaml(TWIN_PROC, "sim.dt_s=0.02", "sim.control_rate_hz=50.0"), "sim.dt_s", "0.01"),
    "incline-heading-nan": (_case_yaml(TWIN_PROC.replace("kind: heightfield", "kind: incline\n  incline_deg: 5.0")
                                       .replace("  heightfield: {size_m: 16.0, cell_m: 0.25}\n", ""),
                                       "terrain.incline_heading_deg=.nan"), "terrain.incline_heading_deg", "finite"),
    "hf-size-inf": (_case_yaml(TWIN_PROC, "terrain.heightfield.size_m=.inf"), "terrain.heightfield.size_m", "finite"),
    "hf-size-1e6": (_case_yaml(TWIN_PROC, "terrain.heightfield.size_m=1.0e+6"), "terrain.heightfield.size_m", "<="),
    "hf-cells": (_case_yaml(TWIN_PROC, "terrain.heightfield.size_m=1000.0", "terrain.wheel_collision=capsule",
                            "terrain.heightfield.cell_m=0.01"), "terrain.heightfield", "cells"),
    "hf-amplitude": (_case_yaml(TWIN_PROC, "terrain.heightfield.amplitude_m=1.0e+300"), "terrain.heightfield.amplitude_m", "<="),
    "hf-seed-negative": (_case_yaml(TWIN_PROC, "terrain.heightfield.seed=-1"), "terrain.heightfield.seed", ">="),
    "patches-inf": (_case_yaml(TWIN_PROC, "terrain.patches=[{x_m: [-.inf, .inf], y_m: [-1.0, 1.0], mu_long: 0.3}]"),
                    "terrain.patches[0].x_m[0]", "finite"),
    "patch-mu-zero": (_case_yaml(TWIN_PROC, "terrain.patches=[{x_m: [0.0, 1.0], y_m: [-1.0, 1.0], mu_long: 0.0}]"),
                      "terrain.patches[0].mu_long", "> 0"),
    "ground-mu-zero": (_case_yaml(TWIN_PROC, "terrain.friction.mu_long=0"), "terrain.friction.mu_long", "> 0"),
    # heightfield files
    "hf-missing": (_case_twin("none.npy"), "terrain.heightfield.file", "no such file"),
    "hf-directory": (_case_twin("dir.npy", lambda p: os.mkdir(p)), "terrain.heightfield.file", "directory"),
    "hf-fifo": (_case_twin("pipe.npy", lambda p: os.mkfifo(p)), "terrain.heightfield.file", "not a regular file"),
    "hf-pickled": (_case_twin("pickle.npy", _npy(np.array([{"a": 1}] * 4, dtype=object).reshape(2, 2), allow_pickle=True)),
                   "terrain.heightfield.file", "pickled"),
    "hf-truncated-npy": (_case_twin("cut.npy", _npy_truncated), "terrain.heightfield.file", "truncated"),
    "hf-npy-3d": (_case_twin("cube.npy", _npy(np.zeros((4, 4, 4)))), "terrain.heightfield.file", "2-D"),
    "hf-npy-nan": (_case_twin("nan.npy", _npy(np.full((20, 20), np.nan))), "terrain.heightfield.file", "finite"),
    "hf-npy-huge-shape": (_case_twin("huge.npy", _npy_huge_header), "terrain.heightfield.file", "shape"),
    "hf-not-npy": (_case_twin("text.npy", b"hello, I am not an array\n"), "terrain.heightfield.file", "not a readable"),
    "hf-png-20000": (_case_twin("big.png", _png(20000, 20000)), "terrain.heightfield.file", "20000 x 20000"),
    "hf-png-truncated": (_case_twin("cut.png", _png(64, 64, rows=b"\x00" * (65 * 64), cut=60)),
                         "terrain.heightfield.file", "truncated"),
    "hf-png-lies": (_case_twin("lie.png", _png(64, 64, rows=b"\x00" * 100)), "terrain.heightfield.file", "corrupt"),
    "hf-not-png": (_case_twin("fake.png", b"GIF89a not a png"), "terrain.heightfield.file", "not a PNG"),
    "hf-wrong-extension": (_case_twin("ground.txt"), "terrain.heightfield.file", ".png or .npy"),
    "hf-outside-existing": (lambda d: _outside(d, True), "terrain.heightfield.file", "inside the scenario's folder"),
    "hf-outside-missing": (lambda d: _outside(d, False), "terrain.heightfield.file", "inside the scenario's folder"),
    "hf-absolute": (_case_yaml(TWIN.replace("ground.npy", "/etc/hostname.npy")), "terrain.heightfield.file", "inside"),
    "hf-symlink-out": (_symlink_out, "terrain.heightfield.file", "inside the scenario's folder"),
    # soil (terrain.soil, issue 20): every parameter out of its physical range, NaN and inf
    "soil-n-zero": (_case_yaml(SOIL, "terrain.soil.n=0.0"), "terrain.soil.n", "> 0"),
    "soil-n-above-2": (_case_yaml(SOIL, "terrain.soil.n=2.5"), "terrain.soil.n", "<= 2"),
    "soil-kc-negative": (_case_yaml(SOIL, "terrain.soil.kc=-1.0"), "terrain.soil.kc", ">= 0"),
    "soil-kphi-negative": (_case_yaml(SOIL, "terrain.soil.kphi=-8.2e+5"), "terrain.soil.kphi", ">= 0"),
    "soil-moduli-zero": (_case_yaml(SOIL, "terrain.soil.kc=0.0", "terrain.soil.kphi=0.0"), "terrain.soil", "both be 0"),
    "soil-phi-zero": (_case_yaml(SOIL, "terrain.soil.phi_deg=0.0"), "terrain.soil.phi_deg", "> 0"),
    "soil-phi-90": (_case_yaml(SOIL, "terrain.soil.phi_deg=90.0"), "terrain.soil.phi_deg", "< 90"),
    "soil-K-zero": (_case_yaml(SOIL, "terrain.soil.K=0.0"), "terrain.soil.K", "> 0"),
    "soil-K-negative": (_case_yaml(SOIL, "terrain.soil.K=-0.01"), "terrain.soil.K", "> 0"),
    "soil-kphi-nan": (_case_yaml(SOIL, "terrain.soil.kphi=.nan"), "terrain.soil.kphi", "finite"),
    "soil-c-inf": (_case_yaml(SOIL, "terrain.soil.c=.inf"), "terrain.soil.c", "finite"),
    "soil-elastic-soft": (_case_yaml(SOIL, "terrain.soil.k_elastic=1.0e+3"), "terrain.soil", "k_elastic"),
    "soil-damping-negative": (_case_yaml(SOIL, "terrain.soil.damping=-1.0"), "terrain.soil.damping", ">= 0"),
    "soil-preset-unknown": (_case_yaml(SOIL, "terrain.soil.preset=mars"), "terrain.soil.preset", "unknown soil preset"),
    "soil-model-unknown": (_case_yaml(SOIL, "terrain.soil.model=clay"), "terrain.soil.model", "unknown soil model"),
    "soil-patch-phi-nan": (_case_yaml(SOIL, "terrain.soil.patches=[{x_m: [0.0, 1.0], y_m: [-1.0, 1.0], phi_deg: .nan}]"),
                           "terrain.soil.patches[0].phi_deg", "finite"),
    "soil-grid-coarse": (_case_yaml(SOIL, "terrain.soil.grid.cell_m=0.05"), "terrain.soil.grid.cell_m", "<= 0.02"),
    "soil-grid-huge": (_case_yaml(SOIL, "terrain.soil.grid.x_m=[0.0, 1000.0]"), "terrain.soil.grid", "cells"),
    "soil-on-ideal": (_case_yaml(IDEAL, "terrain.soil.model=bekker"), "terrain.soil", "needs plant mujoco"),
    # --set
    "set-variant-key-path": (_case_yaml(IDEAL, "variants.optimal.controller.distrib=pinv", variant="optimal"),
                             "variants.optimal.controller.distrib", "unknown key"),
    "set-alias-bomb": (_case_yaml(IDEAL, "description=[&a [1,1,1,1,1,1,1,1,1], &b [*a,*a,*a,*a,*a,*a,*a,*a,*a], "
                                  "&c [*b,*b,*b,*b,*b,*b,*b,*b,*b], &d [*c,*c,*c,*c,*c,*c,*c,*c,*c], "
                                  "&e [*d,*d,*d,*d,*d,*d,*d,*d,*d], &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]]"),
                       "description", "after expanding aliases"),
    "set-mapping": (_case_yaml(IDEAL, "sim={duration_s: 1}"), "sim", "not a mapping"),
    "set-bad-path": (_case_yaml(IDEAL, "sim..duration_s=1.0"), "--set", "bad key path"),
}


def _message(fn):
    """(one-line message or None, CPU seconds, RSS growth MB of this process) of fn()."""
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0, w0 = time.process_time(), time.perf_counter()
    try:
        fn()
        msg = None
    except ScenarioError as e:
        msg = str(e)
    dt = time.process_time() - t0
    assert time.perf_counter() - w0 < HANG_S
    return msg, dt, (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024.0


@pytest.fixture(scope="session")
def good_validate_cpu_s(tmp_path_factory):
    """CPU seconds of ``python -m sil.cli validate`` on a good scenario (the ideal-plant base of the
    corpus), interpreter start-up included: the median of three runs, measured as the cases are.
    Once per process (each pytest-xdist worker measures its own; module scope measured it again
    each time a worker came back to this module between other modules' tests)."""
    d = str(tmp_path_factory.mktemp("good"))
    path = _write(d, "good.yaml", IDEAL)
    runs = [_cli_measured(["validate", path], d) for _ in range(3)]
    assert all(r[0] == 0 for r in runs), runs[0][1]
    return float(np.median([r[3] for r in runs]))


def _build(tmp_path, case):
    d = tmp_path / "scn"
    d.mkdir()
    return CASES[case][0](str(d))


def test_corpus_is_large_enough():
    assert len(CASES) >= 40


def test_the_base_scenarios_are_valid(tmp_path):
    # every case is a mutation of one of these; they must pass, so a refusal is the mutation's doing
    _write(str(tmp_path), "ground.npy", b"")
    with open(tmp_path / "ground.npy", "wb") as fh:
        np.save(fh, np.zeros((41, 41)))
    for text in (IDEAL, TWIN, TWIN_PROC, SOIL):
        validate_all(_write(str(tmp_path), "s.yaml", text))
    p = _write(str(tmp_path), "png.yaml", TWIN.replace("ground.npy", "ok.png"))
    _write(str(tmp_path), "ok.png", _png(41, 41, rows=b"\x00" * (42 * 41)))
    validate_all(p)


@pytest.mark.parametrize("case", sorted(CASES))
def test_validate_and_run_refuse_alike(tmp_path, case, good_validate_cpu_s):
    path, sets, variant = _build(tmp_path, case)
    _, key, words = CASES[case]
    v_msg, v_dt, v_mb = _message(lambda: validate_all(path, sets))
    r_msg, r_dt, r_mb = _message(lambda: load_scenario(path, variant=variant, sets=sets))
    assert v_msg is not None and r_msg is not None, (v_msg, r_msg)
    assert v_msg == r_msg  # one validation path: the same check, the same words
    assert "\n" not in v_msg and len(v_msg) < 800
    assert v_msg.startswith(key if key else path), v_msg
    assert words in v_msg, v_msg
    assert max(v_dt, r_dt) < CPU_FACTOR * good_validate_cpu_s, (v_dt, r_dt, good_validate_cpu_s)
    assert max(v_mb, r_mb) < RSS_MB


def test_outside_paths_do_not_reveal_whether_a_file_exists(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "scn").mkdir()
    (b / "scn").mkdir()
    pa, *_ = _outside(str(a / "scn"), True)
    pb, *_ = _outside(str(b / "scn"), False)
    ma, _, _ = _message(lambda: validate_all(pa))
    mb, _, _ = _message(lambda: validate_all(pb))
    assert ma == mb and ma.startswith("terrain.heightfield.file:")


# Linux keeps a process's peak RSS across exec, and a child forked from the (large) pytest
# process starts with the parent's resident pages counted. So the CLI runs as the grandchild
# of a small launcher, whose own wait4 of it reports only what the CLI itself used.
_LAUNCHER = """
import os, subprocess, sys, threading
p = subprocess.Popen(sys.argv[2:], stdout=subprocess.DEVNULL, stderr=open(sys.argv[1], "wb"))
timer = threading.Timer(float(os.environ["HANG_S"]), p.kill)
timer.start()
_, status, ru = os.wait4(p.pid, 0)
timer.cancel()
print(os.waitstatus_to_exitcode(status), ru.ru_utime + ru.ru_stime, ru.ru_maxrss)
"""


def _cli_measured(args, cwd):
    """(exit code, stderr, wall s, CPU s, peak RSS MB of the CLI process) of ``python -m sil.cli ARGS``
    (its own rusage from ``os.wait4`` in a small launcher process)."""
    env = dict(os.environ, PYTHONPATH=ROOT, HANG_S=str(HANG_S))
    err_path = os.path.join(cwd, "stderr.txt")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _LAUNCHER, err_path, sys.executable, "-m", "sil.cli", *args],
                       capture_output=True, text=True, cwd=cwd, env=env, timeout=2 * HANG_S + 30)
    wall = time.perf_counter() - t0
    rc, cpu, maxrss_kb = r.stdout.split()
    with open(err_path, encoding="utf-8", errors="replace") as fh:
        stderr = fh.read()
    return int(rc), stderr, wall, float(cpu), int(maxrss_kb) / 1024.0


CLI_SAMPLE = ["alias-bomb", "set-alias-bomb", "binary-garbage", "nesting-1000-lists", "scenario-is-fifo", "empty-file",
              "name-nul-escape", "variant-path", "duration-1e308-string", "hf-fifo", "hf-png-20000",
              "set-variant-key-path", "ground-mu-zero"]


@pytest.mark.parametrize("case", CLI_SAMPLE)
def test_cli_contract(tmp_path, case, good_validate_cpu_s):
    path, sets, variant = _build(tmp_path, case)
    _, key, words = CASES[case]
    set_args = [a for s in sets for a in ("--set", s)]
    out = tmp_path / "out"
    lines = {}
    for cmd in (["validate", path, *set_args],
                ["run", path, *set_args, *(["--variant", variant] if variant else []), "--out", str(out), "--quiet"]):
        rc, stderr, wall, cpu, rss = _cli_measured(cmd, str(tmp_path))
        assert rc == 2, (cmd[0], rc, stderr)
        assert "Traceback" not in stderr
        got = stderr.strip("\n").split("\n")
        assert len(got) == 1, stderr
        assert got[0].startswith(key if key else path) and words in got[0], got[0]
        assert cpu < CPU_FACTOR * good_validate_cpu_s, (cpu, good_validate_cpu_s)  # start-up in both
        assert wall < HANG_S, wall
        assert rss < RSS_MB, rss
        lines[cmd[0]] = got[0]
    assert lines["validate"] == lines["run"]
    assert not out.exists()  # nothing executed, nothing written
    assert not (tmp_path / "pwned").exists()


# Valid edge cases: what validates must also build (the run's own builders, before any step).
VALID = {
    "twin-npy": (TWIN, []),
    "twin-png": (TWIN.replace("ground.npy", "ok.png"), []),
    "twin-procedural-capsule-fine": (TWIN_PROC, ["terrain.wheel_collision=capsule", "terrain.heightfield.cell_m=0.05"]),
    "twin-incline": (TWIN_PROC.replace("kind: heightfield", "kind: incline\n  incline_deg: 5.0")
                     .replace("  heightfield: {size_m: 16.0, cell_m: 0.25}\n", ""), ["terrain.incline_heading_deg=-90.0"]),
    "twin-patch-and-friction": (TWIN_PROC, ["terrain.patches=[{x_m: [0.0, 1.0], y_m: [-1.0, 1.0], mu_long: 0.01}]",
                                            "terrain.friction.mu_long=0.01"]),
    "opid-long-horizon": (IDEAL, ["controller.tracking=opid", "rover.control.tf=600.0"]),
    "ors-short-horizon": (IDEAL, ["controller.tracking=ors", "rover.control.tf=0.5"]),
    "ideal-rear-force": (IDEAL, ["disturbances.rear_lateral.mode=force", "disturbances.rear_lateral.force_N=1.0e+4"]),
    "unicode-name": (IDEAL.replace("name: hostile", "name: Überfahrt μ=0.3"), []),
}


@pytest.mark.parametrize("case", sorted(VALID))
def test_what_validates_also_builds(tmp_path, case):
    from sil.scenario import adapters

    text, sets = VALID[case]
    with open(tmp_path / "ground.npy", "wb") as fh:
        np.save(fh, np.zeros((41, 41)))
    _write(str(tmp_path), "ok.png", _png(41, 41, rows=b"\x00" * (42 * 41)))
    path = _write(str(tmp_path), "s.yaml", text)
    for sc in validate_all(path, sets):
        traj = adapters.build_trajectory(sc.spec, sc.params)
        adapters.build_controller(sc, traj)
        adapters.build_plant(sc)


def _tree_count(v):
    """Values of a constructed YAML object counted as a tree (keys included)."""
    n, stack = 0, [v]
    while stack:
        x = stack.pop()
        n += 1
        if isinstance(x, dict):
            for k, y in x.items():
                stack += [k, y]
        elif isinstance(x, list):
            stack += x
    return n


@pytest.mark.parametrize("levels", [1, 2, 3, 4])
def test_alias_expansion_is_counted_exactly(levels):
    # the memoised count of the node graph equals the size of the fully expanded tree
    import yaml

    from sil.scenario.yamlsafe import _graph_size

    text = _alias_bomb(levels)
    node = yaml.compose(text, Loader=yaml.SafeLoader)
    size, depth = _graph_size(node)
    assert size == _tree_count(yaml.safe_load(text))
    assert depth == levels + 2  # the top mapping, `levels` nested lists, the scalars


@pytest.mark.parametrize("txt", ["1e308", "1.2345e3", "12e-3", "-1e-3", "+5E2", ".5e3"])
def test_the_yaml11_hint_suggests_a_float_yaml_reads(txt):
    import re

    import yaml

    from sil.scenario.yamlsafe import _yaml11_hint

    assert isinstance(yaml.safe_load(txt), str)  # the YAML 1.1 trap itself
    msg = _yaml11_hint(f"sim.duration_s: expected a number, got '{txt}'")
    suggestion = re.search(r"write (\S+)\)$", msg).group(1)
    assert yaml.safe_load(suggestion) == float(txt)
    msg = _yaml11_hint(f"sim.seed: expected an integer, got '{txt}'")
    if float(txt).is_integer() and abs(float(txt)) < 1e18:  # no integer suggestion beyond that
        assert yaml.safe_load(re.search(r"write (\S+)\)$", msg).group(1)) == int(float(txt))

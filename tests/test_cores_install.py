"""The C cores as extension modules built at install time (setup.py) and their checks at load.

rovertrac._cbuild.built finds the object beside its source only with a build record whose source
hash is that source's; the twin's step is refused when the record names another MuJoCo than the
running one. The wheel itself (built, installed into a fresh venv without a compiler, the Quick
start's compare) is checked by .ci/wheel-check (docs: README "Installing from a wheel").
"""

from __future__ import annotations

import json
import sysconfig

import pytest

from rovertrac import _cbuild, ccontrol
from sil.twin import cstep


def _fake_install(tmp_path, text=b"int x;\n", record=True):
    src = tmp_path / "_core.c"
    src.write_bytes(text)
    obj = tmp_path / ("_core" + sysconfig.get_config_var("EXT_SUFFIX"))
    obj.write_bytes(b"\x7fELF")
    if record:
        (tmp_path / "_core.build.json").write_text(json.dumps({"source_sha256": _cbuild.source_sha256(str(src)),
                                                               "mujoco": "9.9.9"}))
    return src, obj


def test_built_finds_the_object_of_this_source(tmp_path):
    src, obj = _fake_install(tmp_path)
    path, info = _cbuild.built(str(src))
    assert path == str(obj) and info["mujoco"] == "9.9.9"


def test_built_refuses_a_stale_object_and_a_missing_record(tmp_path):
    src, _ = _fake_install(tmp_path)
    src.write_bytes(b"int y;\n")  # the source edited after the build
    path, why = _cbuild.built(str(src))
    assert path is None and "stale" in why
    other = tmp_path / "other"
    other.mkdir()
    src2, _ = _fake_install(other, record=False)
    path, why = _cbuild.built(str(src2))
    assert path is None and "no _core extension was built at install time" == why


def test_twin_step_built_against_another_mujoco_is_not_loaded(monkeypatch, tmp_path):
    """A record naming another MuJoCo: the installed object is skipped with the reason, and the
    developer fallback (or the Python step) takes over."""
    monkeypatch.setattr(_cbuild, "built", lambda src: (str(tmp_path / "x.so"), {"mujoco": "4.0.1-not-this"}))
    monkeypatch.setattr(_cbuild, "compiler", lambda: None)
    cstep._find.cache_clear()
    cstep._lib.cache_clear()
    try:
        why = cstep.unavailable_reason()
        assert why is not None and "built against mujoco 4.0.1-not-this" in why and "no C compiler" in why
        assert cstep.load() is None and cstep.origin() is None
    finally:
        monkeypatch.undo()
        cstep._find.cache_clear()
        cstep._lib.cache_clear()


def test_the_cores_say_where_they_come_from():
    """origin() is "extension" exactly when a fresh build record sits beside the source."""
    for mod, src in ((ccontrol, ccontrol._SRC), (cstep, cstep._SRC)):
        loaded = cstep.load() if mod is cstep else ccontrol.load()[0]
        if loaded is None:
            pytest.skip("a C core is unavailable here (ROVERTRAC_NO_C, or no compiler and no extension)")
        installed = _cbuild.built(src)[0] is not None
        assert mod.origin().startswith("extension") is installed, mod.origin()


def test_setup_builds_from_the_same_sources_and_flags():
    """setup.py compiles the files the fallback compiles, with the controller core's no-FMA flags
    (the C/Python bit identity of tests/test_ccontrol.py rests on them)."""
    import ast
    import os

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tree = ast.parse(open(os.path.join(root, "setup.py"), encoding="utf-8").read())
    exts = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "Extension"]
    got = {ast.literal_eval(e.args[0]): ast.literal_eval(e.args[1]) for e in exts}
    assert got == {"rovertrac._ccontrol": ["rovertrac/_ccontrol.c"], "sil.twin._cstep": ["sil/twin/_cstep.c"]}
    assert os.path.relpath(ccontrol._SRC, root) == "rovertrac/_ccontrol.c"
    assert os.path.relpath(cstep._SRC, root) == os.path.join("sil", "twin", "_cstep.c")
    assert ccontrol.CFLAGS == _cbuild.CCONTROL_CFLAGS and "-ffp-contract=off" in ccontrol.CFLAGS

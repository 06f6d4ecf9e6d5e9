"""The compiled parts of rovertrac, built at install time (everything else is in pyproject.toml).

Two extension modules, compiled from the same C files that the developer fallback compiles at
first use (``rovertrac._cbuild``):

* ``rovertrac/_ccontrol.c`` (the controller's C core) with ``-O2 -ffp-contract=off -fno-fast-math``;
* ``sil/twin/_cstep.c`` (the twin's C step) against the headers and ``libmujoco`` of the MuJoCo
  wheel that ``[build-system] requires`` pins, linked to it by its soname (the run-time ``import
  mujoco`` has loaded that library already; an rpath to the installed ``mujoco/`` folder beside
  it is a second way).

Both are ``optional``: a source build on a machine without a C compiler still installs, with the
Python paths (``rovertrac --version`` says so; a wheel carries the built objects). They export
plain C functions loaded with ctypes, not Python modules, so they need no Python
headers at run time. Beside each, ``<name>.build.json`` records the SHA-256 of the source it was
built from, the flags and, for the twin's step, the MuJoCo version: the loaders refuse a stale
object or one built against another MuJoCo and say why (``rovertrac --version``).

``build_py`` also copies the shipped ``scenarios/``, ``sweeps/`` and ``models/`` into
``sil/shipped/`` of the built package, where ``sil.scenario.shipped`` finds them when a path
such as ``scenarios/thesis-ch5-case1.yaml`` does not exist relative to the current folder.
"""

from __future__ import annotations

import glob
import importlib.metadata
import importlib.util
import json
import os
import shutil
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

HERE = os.path.dirname(os.path.abspath(__file__))
SHIPPED = ("scenarios", "sweeps", "models")  # copied into sil/shipped/ of the built package


def _cbuild():
    """rovertrac/_cbuild.py by path (stdlib only; the package's numpy imports are not needed here)."""
    spec = importlib.util.spec_from_file_location("_rovertrac_cbuild", os.path.join(HERE, "rovertrac", "_cbuild.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _mujoco() -> tuple[str, str, str]:
    """(version, include folder, libmujoco path) of the MuJoCo wheel in the build environment."""
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("building sil/twin/_cstep.c needs the mujoco wheel ([build-system] requires)")
    mjdir = list(spec.submodule_search_locations)[0]
    libs = sorted(glob.glob(os.path.join(mjdir, "libmujoco.so*")) + glob.glob(os.path.join(mjdir, "libmujoco*.dylib")))
    inc = os.path.join(mjdir, "include")
    if not libs or not os.path.isdir(inc):
        raise RuntimeError(f"the mujoco wheel at {mjdir} has no include/ folder or libmujoco")
    return importlib.metadata.version("mujoco"), inc, libs[-1]


class BuildExt(build_ext):
    """build_ext that points the twin's step at the MuJoCo wheel and writes each build record."""

    def build_extension(self, ext):
        record = {"source": ext.sources[0], "source_sha256": _cbuild().source_sha256(os.path.join(HERE, ext.sources[0])),
                  "cflags": list(ext.extra_compile_args), "python": sys.version.split()[0]}
        if ext.name == "sil.twin._cstep":
            version, inc, lib = _mujoco()
            ext.include_dirs = [inc]
            ext.extra_objects = [lib]
            ext.extra_link_args = ["-Wl,-rpath,$ORIGIN/../../mujoco"] if sys.platform.startswith("linux") else []
            record["mujoco"] = version
        super().build_extension(ext)
        with open(_record_of(self.get_ext_fullpath(ext.name), ext), "w", encoding="utf-8") as fh:
            json.dump(record, fh, indent=1)
            fh.write("\n")

    def copy_extensions_to_source(self):  # --inplace and editable installs: the records go with the objects
        super().copy_extensions_to_source()
        build_py = self.get_finalized_command("build_py")
        for ext in self.extensions:
            inplace, regular = self._get_inplace_equivalent(build_py, ext)
            self.copy_file(_record_of(regular, ext), _record_of(inplace, ext), level=self.verbose)

    def get_outputs(self):  # the build records are installed with the extensions
        if self.inplace:
            return super().get_outputs()  # the keys of get_output_mapping
        return sorted(super().get_outputs() + [_record_of(self.get_ext_fullpath(e.name), e) for e in self.extensions])

    def get_output_mapping(self):  # {built file: its in-place copy}, as setuptools' own
        out = super().get_output_mapping()
        if self.inplace:
            build_py = self.get_finalized_command("build_py")
            for ext in self.extensions:
                inplace, regular = self._get_inplace_equivalent(build_py, ext)
                out[_record_of(regular, ext)] = _record_of(inplace, ext)
        return dict(sorted(out.items()))


def _record_of(ext_path: str, ext) -> str:
    """The build record beside an extension's object: ``<source stem>.build.json``."""
    stem = os.path.splitext(os.path.basename(ext.sources[0]))[0]
    return os.path.join(os.path.dirname(ext_path), stem + _cbuild().INFO_SUFFIX)


class BuildPy(build_py):
    """build_py that ships the scenarios, sweeps and the model as sil/shipped/ (package data)."""

    def run(self):
        super().run()
        for name in SHIPPED:
            src = os.path.join(HERE, name)
            if os.path.isdir(src):
                dst = os.path.join(self.build_lib, "sil", "shipped", name)
                shutil.rmtree(dst, ignore_errors=True)
                shutil.copytree(src, dst)


CB = _cbuild()
setup(
    ext_modules=[
        Extension("rovertrac._ccontrol", ["rovertrac/_ccontrol.c"], extra_compile_args=[*CB.BUILD_CFLAGS, *CB.CCONTROL_CFLAGS],
                  libraries=["m"], optional=True),
        Extension("sil.twin._cstep", ["sil/twin/_cstep.c"], extra_compile_args=list(CB.BUILD_CFLAGS), libraries=["m"],
                  optional=True),
    ],
    cmdclass={"build_ext": BuildExt, "build_py": BuildPy},
)

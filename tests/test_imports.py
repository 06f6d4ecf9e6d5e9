"""rovertrac is numpy/scipy only: importing every module pulls in no mujoco, rerun or file formats."""

from __future__ import annotations

import os
import pkgutil
import subprocess
import sys

import rovertrac

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_CODE = r"""
import importlib, pkgutil, sys

class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'mujoco', 'rerun', 'yaml', 'pyarrow', 'pydantic', 'trimesh'}:
            raise ImportError(f'{name} is blocked in this test')
        return None

sys.meta_path.insert(0, _Block())
import rovertrac
# the C cores built at install time (rovertrac/_ccontrol*.so) are shared libraries loaded with
# ctypes by rovertrac.ccontrol, not Python modules: only the Python modules are imported here
names = [m.name for m in pkgutil.walk_packages(rovertrac.__path__, 'rovertrac.')
         if m.module_finder.find_spec(m.name).origin.endswith('.py')]
for n in names:
    importlib.import_module(n)
bad = [m for m in sys.modules if m.split('.')[0] in {'mujoco', 'rerun', 'yaml', 'pyarrow', 'pydantic', 'trimesh', 'sil'}]
print(len(names), bad)
assert not bad, bad
"""


def test_rovertrac_imports_without_mujoco_rerun_or_file_formats():
    res = subprocess.run([sys.executable, "-c", _CODE], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr + res.stdout
    n = int(res.stdout.split()[0])
    expected = len([m for m in pkgutil.walk_packages(rovertrac.__path__, "rovertrac.")
                    if m.module_finder.find_spec(m.name).origin.endswith(".py")])
    assert n == expected and n >= 10


def test_blocker_really_blocks():
    """The test above would catch an import: the same blocker makes `import mujoco` fail."""
    code = _CODE.split("import rovertrac")[0] + "import mujoco\n"
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert res.returncode != 0 and "blocked" in res.stderr

"""The C cores' shared objects: built at install time, or compiled at first use (stdlib only).

**Installed** (the normal path): ``setup.py`` builds ``rovertrac/_ccontrol.c`` and
``sil/twin/_cstep.c`` as extension modules of the wheel (loaded with ctypes: they export plain C
functions, no Python module) and writes beside each a ``<name>.build.json`` with the SHA-256 of
the source it was compiled from, its flags and, for the twin's step, the MuJoCo version whose
headers and library it was built against. :func:`built` finds that object and checks it: the
source it came from must be the one installed beside it (a source tree edited after
``pip install -e .`` has a stale object), and the caller checks the MuJoCo version.

**Developer fallback** (a source tree that was never built, e.g. a git worktree on
``PYTHONPATH``, or a stale object): :func:`build` compiles the source at first use. Used by the controller's C core (:mod:`rovertrac.ccontrol`) and the twin's C step
(``sil.twin.cstep``): one build path. The compiler is ``$CC`` when set (and only that one), else
``cc``, else ``gcc``. The object is cached under ``$XDG_CACHE_HOME/rovertrac`` (default
``~/.cache/rovertrac``) as ``<name>_<key>.so``, the key a hash of the source, the flags and any
``extra_key`` (e.g. a library version), written to a temporary file and renamed into place so
that concurrent processes never load a half-written object. :func:`build` returns ``None``
where no compiler is found, the source cannot be read or the compilation fails; the caller then
uses its Python path.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sysconfig
import tempfile

__all__ = ["compiler", "cache_dir", "build", "built", "source_sha256", "ENV_NO_C", "CCONTROL_CFLAGS",
           "BUILD_CFLAGS", "INFO_SUFFIX"]

ENV_NO_C = "ROVERTRAC_NO_C"  # set (non-empty) to use the Python paths everywhere
# the controller core: no contraction of a*b+c into one rounding (fma), every operation rounds as in Python
CCONTROL_CFLAGS = ("-ffp-contract=off", "-fno-fast-math")
# what both build paths add (the extension build: after the interpreter's own CFLAGS, so -O2 wins over -O3)
BUILD_CFLAGS = ("-O2",)
INFO_SUFFIX = ".build.json"  # the extension's build record, beside it (written by setup.py)


def source_sha256(src: str) -> str:
    """SHA-256 of a C source file's bytes (what a build record keys on)."""
    with open(src, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def built(src: str) -> tuple[str | None, dict | str]:
    """The extension built at install time from the C file ``src``: ``(path, its build record)``,
    or ``(None, why not)``. It is ``<dir>/<stem><EXT_SUFFIX>`` (this interpreter's suffix) beside ``src`` (``stem`` is the
    source's name without ``.c``) with its record ``<stem>.build.json``."""
    folder, stem = os.path.dirname(src), os.path.splitext(os.path.basename(src))[0]
    info_path = os.path.join(folder, stem + INFO_SUFFIX)
    try:
        with open(info_path, encoding="utf-8") as fh:
            info = json.load(fh)
    except (OSError, ValueError):
        return None, f"no {stem} extension was built at install time"
    path = os.path.join(folder, stem + (sysconfig.get_config_var("EXT_SUFFIX") or ".so"))
    if not os.path.isfile(path):
        return None, f"{stem}{INFO_SUFFIX} has no {stem} extension for this interpreter beside it"
    try:
        if os.path.isfile(src) and source_sha256(src) != info.get("source_sha256"):
            return None, f"the {stem} extension was built from another {os.path.basename(src)} (stale after an edit)"
    except OSError:
        pass
    return path, info


def compiler() -> str | None:
    """Path of the C compiler: ``$CC`` if set (None if it is not found), else cc or gcc."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    return shutil.which("cc") or shutil.which("gcc")


def cache_dir() -> str:
    """Where the shared objects are kept."""
    return os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "rovertrac")


def build(src: str, name: str, cflags: tuple[str, ...] = (), ldflags: tuple[str, ...] = (),
          extra_key: str = "") -> str | None:
    """Path of the shared object compiled from the C file ``src`` (cached), or None.

    ``cflags`` come before the source on the command line, ``ldflags`` (libraries, rpath)
    after it; every build adds ``-O2 -shared -fPIC`` and ``-lm``.
    """
    cc = compiler()
    if cc is None:
        return None
    try:
        with open(src, "rb") as fh:
            text = fh.read()
    except OSError:  # the source is not installed
        return None
    cmd_flags = (*BUILD_CFLAGS, "-shared", "-fPIC", *cflags)
    key = hashlib.sha256(text + "\0".join((*cmd_flags, *ldflags, extra_key)).encode()).hexdigest()[:16]
    cache = cache_dir()
    out = os.path.join(cache, f"{name}_{key}.so")
    if os.path.exists(out):
        return out
    try:
        os.makedirs(cache, exist_ok=True)
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=cache)
    except OSError:
        return None
    os.close(fd)
    cmd = [cc, *cmd_flags, src, "-o", tmp, *ldflags, "-lm"]
    try:
        subprocess.run(cmd, check=True, capture_output=True)
        os.replace(tmp, out)
    except (OSError, subprocess.CalledProcessError):
        try:
            os.unlink(tmp)
        except OSError:
            pass
        return None
    return out

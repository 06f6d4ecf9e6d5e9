"""Compile a C source into a shared object once and cache it (stdlib only).

Used by the controller's C core (:mod:`rovertrac.ccontrol`) and the twin's C step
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
import os
import shutil
import subprocess
import tempfile

__all__ = ["compiler", "cache_dir", "build", "ENV_NO_C"]

ENV_NO_C = "ROVERTRAC_NO_C"  # set (non-empty) to use the Python paths everywhere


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
    cmd_flags = ("-O2", "-shared", "-fPIC", *cflags)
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

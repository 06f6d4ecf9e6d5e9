"""Run folders that are never overwritten, mixed or escaped.

:func:`claim` checks an output folder before anything is simulated: it must be a folder (or
creatable), writable, and hold no earlier run unless ``force`` (then the earlier run's files
are removed first, so nothing mixes). A lock file (``.lock``, ``flock``) refuses a second
process writing into the same folder. Every file is created under a name of ours inside the
folder (:func:`component` refuses separators, ``..`` and control characters), exclusively and
without following a symlink (``O_EXCL | O_NOFOLLOW``), and renamed into place (``os.replace``
replaces a planted symlink itself, never its target). MuJoCo's log goes into the run folder.
"""

from __future__ import annotations

import datetime as _dt
import errno
import fcntl
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from typing import Any, Iterable

import mujoco
import numpy as np

__all__ = ["RunFolderError", "RunFolder", "claim", "lock", "check_free", "component", "inside", "create_exclusive", "write_atomic",
           "manifest", "mujoco_log_into", "RUN_ENTRIES", "COMPARE_ENTRIES", "is_run_folder"]

LOCK = ".lock"
MANIFEST = "manifest.json"
SUMMARY = "summary.json"
TIMESERIES = "timeseries.parquet"
PARTS = "timeseries.parts"
RECORDING = "recording.rrd"
RECORDING_PARTIAL = "recording.rrd.partial"
MUJOCO_LOG = "MUJOCO_LOG.TXT"
FIGURES = "figures"  # figures/*.png (sil.view.figures), written after the run's files
SOIL_GRID = "soil_grid.npz"  # the final rut grid of a run on soil (sil.twin.soil)
# every entry a run writes at the top of its folder (a folder holding any of them is a run)
RUN_ENTRIES = frozenset({SUMMARY, MANIFEST, TIMESERIES, PARTS, RECORDING, RECORDING_PARTIAL, MUJOCO_LOG, FIGURES, SOIL_GRID})
COMPARE_ENTRIES = frozenset({"comparison.md", "comparison.json"})
_OURS = RUN_ENTRIES | COMPARE_ENTRIES


class RunFolderError(ValueError):
    """An output folder that cannot be used; ``path`` names it (exit 2, one line)."""

    def __init__(self, path: str, reason: str) -> None:
        self.path, self.reason = path, reason
        super().__init__(f"{path}: {reason}")


def component(name: str, what: str = "name") -> str:
    """``name`` if it is one safe path component (no separator, not ``.``/``..``, no control
    character, not empty), else :class:`RunFolderError`."""
    bad = (not isinstance(name, str) or not name or name in (".", "..") or "/" in name or "\\" in name
           or (os.altsep is not None and os.altsep in name) or any(ord(c) < 32 or ord(c) == 127 for c in name))
    if bad:
        raise RunFolderError(repr(name), f"{what} must be one path component (no '/', '..' or control characters)")
    return name


def inside(base: str, name: str, what: str = "name") -> str:
    """``base/name`` for a safe single component ``name`` (the result cannot leave ``base``)."""
    path = os.path.join(base, component(name, what))
    if os.path.dirname(os.path.abspath(path)) != os.path.abspath(base):
        raise RunFolderError(path, f"{what} leaves the output folder")
    return path


def _is_ours(name: str) -> bool:
    return name in _OURS or (name.startswith(".") and name.endswith(".tmp"))


def is_run_folder(path: str) -> bool:
    """True if ``path`` is a folder holding files of a run or comparison (manifest, summary, data)."""
    try:
        names = os.listdir(path)
    except OSError:
        return False
    return any(n in _OURS for n in names)


def create_exclusive(path: str, mode: int = 0o644) -> int:
    """Open a new regular file for writing; never follows a symlink and never opens an existing entry."""
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, mode)


def tmp_name(path: str) -> str:
    d, b = os.path.split(path)
    return os.path.join(d, f".{b}.{os.getpid()}.tmp")


def write_atomic(path: str, data: bytes, *, fsync: bool = True) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder renamed into place."""
    tmp = tmp_name(path)
    unlink_quiet(tmp)
    fd = create_exclusive(tmp)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        unlink_quiet(tmp)
        raise


def unlink_quiet(path: str) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def _remove_entry(path: str) -> None:
    """Remove a file, a symlink (the link itself) or one of our folders (no symlink followed)."""
    if os.path.islink(path) or not os.path.isdir(path):
        unlink_quiet(path)
    else:
        shutil.rmtree(path)  # rmtree never follows symlinks inside the tree


@dataclass
class RunFolder:
    """A claimed output folder: the lock is held until :meth:`release`."""

    path: str
    created: bool = False
    _fd: int | None = field(default=None, repr=False)

    def file(self, name: str) -> str:
        return inside(self.path, name, "file name")

    def discard_entries(self) -> None:
        """Remove every entry a run writes (the folder's other files stay): a run stopped during
        its start-up leaves the folder as it found it."""
        for n in sorted(os.listdir(self.path)):
            if n in RUN_ENTRIES:
                _remove_entry(os.path.join(self.path, n))

    def release(self, *, remove_if_unused: bool = False) -> None:
        """Drop the lock; with ``remove_if_unused`` also remove a folder this claim created and
        nothing was written to (a run refused before it started)."""
        if self._fd is not None:
            unlink_quiet(os.path.join(self.path, LOCK))  # while still held (a waiting claim re-checks the inode)
            os.close(self._fd)  # closing the descriptor releases the flock
            self._fd = None
        if remove_if_unused:
            try:
                names = os.listdir(self.path)
            except OSError:
                return
            if names == [LOCK] or not names:
                unlink_quiet(os.path.join(self.path, LOCK))
                if self.created:
                    try:
                        os.rmdir(self.path)
                    except OSError:
                        pass


def _lock(path: str) -> int:
    lp = os.path.join(path, LOCK)
    try:
        fd = os.open(lp, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise RunFolderError(lp, "is a symlink; refusing to follow it") from None
        raise RunFolderError(path, f"not writable ({e.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        try:
            other = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
        except OSError:
            other = "?"
        os.close(fd)
        raise RunFolderError(path, f"another rovertrac process (pid {other}) is writing into this folder") from None
    try:
        st = os.lstat(lp)
    except FileNotFoundError:
        st = None
    if st is None or (st.st_dev, st.st_ino) != (os.fstat(fd).st_dev, os.fstat(fd).st_ino):
        os.close(fd)  # the lock file was removed by its owner meanwhile: that run just ended or is starting
        raise RunFolderError(path, "another rovertrac process is writing into this folder")
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def claim(path: str, *, force: bool = False, subfolders: bool = False) -> RunFolder:
    """Check, lock and (with ``force``) empty an output folder before a run or comparison starts.

    Refused (:class:`RunFolderError`): a path that exists but is not a folder, a folder that is
    not writable, a folder another process holds, and a folder holding an earlier run (any of
    :data:`RUN_ENTRIES` or the comparison files) unless ``force``. With ``force`` the earlier
    run's entries are removed first (only ours: other files are left alone); with
    ``subfolders`` (a comparison) also the run folders directly inside it.
    """
    path = os.path.normpath(path)
    if "\0" in path:
        raise RunFolderError(repr(path), "output folder name holds a NUL byte")
    if os.path.lexists(path) and not os.path.isdir(path):
        raise RunFolderError(path, "exists and is not a folder")
    created = not os.path.lexists(path)
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise RunFolderError(path, f"cannot create the output folder ({e.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise RunFolderError(path, "output folder is not writable")
    fd = _lock(path)
    folder = RunFolder(path=path, created=created, _fd=fd)
    try:
        names = sorted(os.listdir(path))
        subs = [n for n in names if subfolders and n not in _OURS and not os.path.islink(os.path.join(path, n))
                and os.path.isdir(os.path.join(path, n)) and is_run_folder(os.path.join(path, n))]
        old = [n for n in names if n in _OURS] + subs
        if old and not force:
            raise RunFolderError(path, f"holds an earlier run ({', '.join(old[:4])}{', ...' if len(old) > 4 else ''}); "
                                       "use --force to replace it, or another --out")
        for n in names:
            if _is_ours(n):
                _remove_entry(os.path.join(path, n))
        for n in subs:
            sub = claim(os.path.join(path, n), force=True)
            sub.release(remove_if_unused=True)
            unlink_quiet(os.path.join(path, n, LOCK))
            try:
                os.rmdir(os.path.join(path, n))
            except OSError:
                pass  # other files of the user's stay
    except BaseException:
        folder.release(remove_if_unused=True)
        raise
    return folder


def lock(path: str) -> RunFolder:
    """Lock an existing run folder (to complete it) without the checks of :func:`claim`."""
    if not os.path.isdir(path):
        raise RunFolderError(path, "not a folder")
    return RunFolder(path=os.path.normpath(path), _fd=_lock(os.path.normpath(path)))


def check_free(path: str, *, force: bool = False) -> None:
    """The checks of :func:`claim` without keeping the lock or changing anything (a comparison
    checks every variant folder before its first simulation)."""
    path = os.path.normpath(path)
    if os.path.lexists(path) and not os.path.isdir(path):
        raise RunFolderError(path, "exists and is not a folder")
    if not os.path.isdir(path):
        return
    if not os.access(path, os.W_OK | os.X_OK):
        raise RunFolderError(path, "output folder is not writable")
    old = [n for n in sorted(os.listdir(path)) if n in _OURS]
    if old and not force:
        raise RunFolderError(path, f"holds an earlier run ({', '.join(old[:4])}{', ...' if len(old) > 4 else ''}); "
                                   "use --force to replace it, or another --out")
    RunFolder(path=path, _fd=_lock(path)).release()  # refuses a folder another process holds


# ---- the manifest --------------------------------------------------------------------------

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # sil/safety/ -> the checkout


def _git_revision() -> dict[str, Any] | None:
    """The project's git revision (and whether the work tree differs from it), if it is a checkout."""
    if not os.path.exists(os.path.join(_ROOT, ".git")):
        return None
    try:
        rev = subprocess.run(["git", "-C", _ROOT, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", _ROOT, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
        return {"revision": rev.stdout.strip(), "modified": bool(dirty.stdout.strip()) if dirty.returncode == 0 else None}
    except (OSError, subprocess.SubprocessError):
        return None


def versions() -> dict[str, str]:
    """The versions of Python and the libraries a run uses, for the manifest. Rerun's is read from
    its compiled bindings (``rerun_py 0.41.0 (...)``), so that a run without a recording does not
    import the SDK itself (about 1 s of start-up)."""
    import pyarrow
    import pydantic
    import rerun_bindings
    import scipy

    return {"python": sys.version.split()[0], "numpy": np.__version__, "scipy": scipy.__version__,
            "mujoco": mujoco.__version__, "rerun-sdk": rerun_bindings.version().split()[1],
            "pyarrow": pyarrow.__version__, "pydantic": pydantic.VERSION}


def now_utc() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def manifest(scenario: Any, *, kind: str, command_line: Iterable[str] | None = None,
             extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """What ran: the resolved scenario (the merged dict that was validated), its source, variant
    and seed, the command line, package versions and the project's git revision."""
    out: dict[str, Any] = {
        "format": 1, "kind": kind, "status": "running", "started_utc": now_utc(), "pid": os.getpid(),
        "scenario": scenario.name, "variant": scenario.variant,
        "source": os.path.abspath(scenario.source) if scenario.source else None,
        "seed": scenario.spec.sim.seed, "resolved": scenario.raw,
        "command_line": list(sys.argv if command_line is None else command_line),
        "versions": versions(), "git": _git_revision(),
    }
    out.update(extra or {})
    return out


# ---- MuJoCo's log --------------------------------------------------------------------------

class mujoco_log_into:
    """Within the block MuJoCo writes its log (``MUJOCO_LOG.TXT``: warnings such as an unstable
    simulation) into ``folder`` instead of the working directory; the default comes back after."""

    def __init__(self, folder: str) -> None:
        self.path = os.path.join(os.path.abspath(folder), MUJOCO_LOG)

    def __enter__(self) -> "mujoco_log_into":
        if hasattr(mujoco, "MjLogConfig"):
            cfg = mujoco.MjLogConfig()
            cfg.logfile, cfg.logto_file, cfg.logto_console = self.path, True, True
            cfg.set()
        else:  # older MuJoCo: its warning callback, appended to the same file
            self._old = mujoco.get_mju_user_warning()
            mujoco.set_mju_user_warning(self._append)
        return self

    def _append(self, msg: str) -> None:
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        with os.fdopen(fd, "a", encoding="utf-8") as fh:
            fh.write(f"WARNING {now_utc()}: {msg}\n")
        sys.stderr.write(f"WARNING: {msg}\n")

    def __exit__(self, *exc: Any) -> None:
        if hasattr(mujoco, "MjLogConfig"):
            cfg = mujoco.MjLogConfig()
            cfg.logfile, cfg.logto_file, cfg.logto_console = MUJOCO_LOG, True, True
            cfg.set()
        else:
            mujoco.set_mju_user_warning(self._old)
        if os.path.islink(self.path):  # planted while running: drop the link, keep its target
            unlink_quiet(self.path)

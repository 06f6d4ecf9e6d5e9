"""Validation campaigns: run a sweep (``sil.campaign.spec``) on a local process pool or on Ray.

Python API::

    from sil.campaign.sweep import run_sweep
    from sil.campaign.spec import load_sweep

    spec, scenario = load_sweep("sweeps/friction-limit.yaml")
    table = run_sweep(spec, scenario_path=scenario, out_dir="runs/friction-limit", engine="local", workers=2)
    print(table.select(["variant", "axis.terrain.friction.mu_long", "traction.max_accel_before_slip_mps2"]))

Folder ``DIR`` (``--out``)::

    DIR/sweep.json           the campaign: sweep file contents, scenario, version, the run table
    DIR/runs/<id>/           one run's usual outputs (summary.json, timeseries.parquet, [recording.rrd])
    DIR/sweep.parquet        one row per run (sil.campaign.report)
    DIR/sweep.md             counts by status, statistics per variant
    DIR/figures/*.png        matplotlib figures

Resume: a run whose ``summary.json`` has the final status ``ok`` or ``diverged`` is done and is
skipped; any other state (no folder, no summary, status ``running`` or ``interrupted``, a
folder left by a killed worker) is cleared and run again. Diverged runs are results.

Engines. ``local``: a ``spawn`` process pool of ``workers`` processes (default: the CPU count,
:class:`sil.campaign.workers.WorkerPool`); each worker runs one scenario at a time with
:func:`sil.run.loop.run` and writes its folder. A worker that dies (killed, out of memory) loses
only its own run: a fresh worker replaces it and the run is done again (its folder cleared),
at most ``retries`` times; then it is reported ``lost``. ``ray``: one Ray task
per run (``num_cpus=1``, ``max_retries`` = ``retries``: Ray re-executes a task whose worker or
node was lost); the task runs in a scratch folder on its node and returns the files, which
the driver writes into ``DIR/runs/<id>/`` (so a multi-node cluster needs no shared disk).

Ctrl-C: the runs in flight are interrupted (their folders get status ``interrupted``), nothing
new starts, ``sweep.json`` and the per-run folders stay: running the same command again
resumes. Progress: one line on stderr (done / running / failed, ETA).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from typing import Any, Callable, Sequence

from sil.campaign.spec import Plan, RunPlan, SweepError, SweepSpec, plan
from sil.campaign.workers import WorkerDied, WorkerPool

__all__ = ["run_sweep", "execute_run", "run_status", "FINAL", "write_campaign", "CampaignResult", "run_campaign",
           "local_pool"]

FINAL = ("ok", "diverged")  # statuses of a completed run
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")  # one core per run


@contextlib.contextmanager
def _one_thread_per_worker():
    """The BLAS/OpenMP thread counts default to 1 for the workers spawned inside the block
    (a value already set is kept); the environment is restored afterwards."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_status(folder: str) -> str | None:
    """The status in ``folder/summary.json`` (None if there is none or it cannot be read)."""
    try:
        with open(os.path.join(folder, "summary.json"), encoding="utf-8") as fh:
            st = json.load(fh).get("status")
    except (OSError, ValueError, AttributeError):
        return None
    return st if isinstance(st, str) else None


def _clear(folder: str) -> None:
    if os.path.isdir(folder):
        shutil.rmtree(folder)
    elif os.path.exists(folder):
        os.remove(folder)


def execute_run(task: dict[str, Any]) -> dict[str, Any]:
    """Run one planned scenario (the worker side of both engines).

    ``task``: ``raw`` (scenario dict), ``variant``, ``sets``, ``source``, ``out_dir``,
    ``recording``, ``return_files``. With ``return_files`` the run goes to a scratch folder and
    its files come back as bytes (Ray); otherwise ``out_dir`` is cleared and written in place.
    Returns ``run_id``, ``status``, ``reason`` and, for Ray, ``files``.
    """
    from sil.run.loop import run
    from sil.scenario import resolve

    prev = signal.getsignal(signal.SIGINT)
    if prev is signal.SIG_IGN:  # pool workers ignore Ctrl-C while idle, not while running
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        # the head's plan checked this scenario's trajectory (or one with the same inputs) and the
        # run builds it: the worker does not build it a third time
        sc = resolve(task["raw"], task["variant"], task["sets"], source=task["source"], trajectory=False)
        if task.get("return_files"):
            with tempfile.TemporaryDirectory(prefix="rovertrac-run-") as tmp:
                res = run(sc, tmp, recording=task["recording"], progress=False)
                files = {}
                for name in sorted(os.listdir(tmp)):
                    p = os.path.join(tmp, name)
                    if os.path.isfile(p):
                        with open(p, "rb") as fh:
                            files[name] = fh.read()
            return {"run_id": task["run_id"], "status": res.status, "reason": res.reason, "files": files}
        _clear(task["out_dir"])
        res = run(sc, task["out_dir"], recording=task["recording"], progress=False)
        return {"run_id": task["run_id"], "status": res.status, "reason": res.reason}
    except KeyboardInterrupt:  # interrupted before the loop caught it
        return {"run_id": task["run_id"], "status": "interrupted", "reason": "interrupted before the run started"}
    except Exception as e:  # noqa: BLE001 - one run's failure must not end the campaign
        return {"run_id": task["run_id"], "status": "error", "reason": f"{type(e).__name__}: {' '.join(str(e).split())}"}
    finally:
        if prev is signal.SIG_IGN:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_init() -> None:
    """A pool worker's start: Ctrl-C is ignored while idle, and what every run needs is imported
    once, before the first task (with :func:`local_pool`, while the head still plans): the SIL
    loop, the twin, the controller, and the libraries whose versions each run's manifest
    records (Rerun among them, also for a run without recording)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import sil.run.loop  # noqa: F401
    from sil.safety import rundir

    rundir.versions()


@contextlib.contextmanager
def local_pool(workers: int):
    """A :class:`WorkerPool` of ``workers`` started at once (:func:`_worker_init` in each), with
    one BLAS/OpenMP thread per worker; closed at the end (killed at once if the block raises
    anything but Ctrl-C)."""
    with _one_thread_per_worker():
        pool = WorkerPool(workers, initializer=_worker_init)
        pool.start()
        try:
            yield pool
        except KeyboardInterrupt:
            pool.close(grace_s=30.0)
            raise
        except BaseException:
            pool.close(kill=True)
            raise
        pool.close(kill=True)  # nothing runs any more: the idle workers hold nothing (some may still be starting)


# ---- progress ------------------------------------------------------------------------------

class CampaignProgress:
    """One line on stderr: done / running / failed, ETA (redrawn in place on a terminal)."""

    def __init__(self, name: str, total: int, skipped: int, enabled: bool = True) -> None:
        self.name, self.total, self.skipped = name, total, skipped
        self.enabled = enabled
        self.done = self.failed = self.diverged = self.running = 0
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._tty = sys.stderr.isatty()

    def update(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < (0.5 if self._tty else 10.0):
            return
        self._last = now
        todo = self.total - self.skipped
        fin = self.done + self.failed
        el = now - self.t0
        eta = "-" if fin == 0 else _hms(el / fin * (todo - fin))
        line = (f"sweep {self.name}: {self.skipped + fin}/{self.total} ({self.skipped} skipped) "
                f"done {self.done} (diverged {self.diverged}), running {self.running}, failed {self.failed}, "
                f"elapsed {_hms(el)}, ETA {eta}")
        if self._tty:
            sys.stderr.write("\r" + line + "\033[K")
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            self.update(force=True)
            if self._tty:
                sys.stderr.write("\n")
                sys.stderr.flush()


def _hms(s: float) -> str:
    s = int(round(max(s, 0.0)))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# ---- campaign ------------------------------------------------------------------------------

def write_campaign(pl: Plan, out_dir: str, sweep_file: str | None) -> None:
    """``DIR/sweep.json``: what the report needs to rebuild everything from the folder. The run
    table is written one run at a time from the plan's :class:`RunTable` (memory flat in the
    number of runs)."""
    from sil.data.tables import dump_json_streamed

    os.makedirs(os.path.join(out_dir, "runs"), exist_ok=True)
    doc = {
        "name": pl.name, "sweep_file": sweep_file, "scenario": pl.scenario_path, "version": pl.version,
        "sweep": pl.spec.model_dump(mode="json"), "axes": pl.spec.axes,
    }
    runs = ({"index": r.index, "run_id": r.run_id, "variant": r.variant, "point": r.point,
             "grid_point": r.grid_point, "sample": r.sample, "axes": r.axes, "sets": list(r.sets)}
            for r in pl.runs)
    dump_json_streamed(os.path.join(out_dir, "sweep.json"), doc, "runs", runs)


class CampaignResult:
    def __init__(self) -> None:
        self.executed: list[str] = []  # run ids started in this invocation
        self.skipped: list[str] = []  # already complete
        self.status: dict[str, str] = {}  # run id -> final status of this invocation
        self.reason: dict[str, str] = {}
        self.interrupted = False


def run_campaign(pl: Plan, out_dir: str, *, engine: str = "local", workers: int | None = None,
                 address: str | None = None, recording: bool = False, retries: int = 3,
                 progress: bool = True, sweep_file: str | None = None, pool: WorkerPool | None = None) -> CampaignResult:
    """Run the missing runs of ``pl`` into ``out_dir`` (resume semantics in the module docstring).

    ``pool``: a running :func:`local_pool` to use (engine ``local``; e.g. started before
    planning so that the workers' start-up overlaps it); by default one is started here."""
    if engine not in ("local", "ray"):
        raise SweepError("--engine", f"unknown engine {engine!r} (expected local, ray)")
    if workers is not None and workers < 1:
        raise SweepError("--workers", f"must be >= 1, got {workers}")
    write_campaign(pl, out_dir, sweep_file)
    res = CampaignResult()
    todo: list[RunPlan] = []
    for r in pl.runs:
        folder = os.path.join(out_dir, "runs", r.run_id)
        if run_status(folder) in FINAL:
            res.skipped.append(r.run_id)
        else:
            _clear(folder)
            todo.append(r)
    bar = CampaignProgress(pl.name, len(pl.runs), len(res.skipped), enabled=progress)
    tasks = [{"run_id": r.run_id, "raw": pl.raw, "variant": r.variant, "sets": list(r.sets),
              "source": pl.scenario_path, "out_dir": os.path.join(out_dir, "runs", r.run_id),
              "recording": recording, "return_files": engine == "ray"} for r in todo]
    res.executed = [t["run_id"] for t in tasks]
    n = workers or os.cpu_count() or 1

    def finished(out: dict[str, Any]) -> None:
        rid, st = out["run_id"], out["status"]
        if "files" in out:
            folder = os.path.join(out_dir, "runs", rid)
            _clear(folder)
            os.makedirs(folder)
            names = sorted(out["files"], key=lambda k: k == "summary.json")  # the summary last
            for name in names:
                with open(os.path.join(folder, name), "wb") as fh:
                    fh.write(out["files"][name])
        res.status[rid], res.reason[rid] = st, out.get("reason", "")
        if st in FINAL:
            bar.done += 1
            bar.diverged += st == "diverged"
        elif st != "interrupted":
            bar.failed += 1

    try:
        if tasks:
            if engine == "local":
                _run_local(tasks, n, retries, finished, bar, res, pool)
            else:
                _run_ray(tasks, n, address, retries, finished, bar, res)
    except KeyboardInterrupt:
        res.interrupted = True
    finally:
        bar.running = 0
        bar.close()
    return res


def _run_local(tasks: list[dict[str, Any]], workers: int, retries: int, finished: Callable[[dict[str, Any]], None],
               bar: CampaignProgress, res: CampaignResult, given: WorkerPool | None = None) -> None:
    attempts = {t["run_id"]: 0 for t in tasks}
    queue = list(tasks)
    with (contextlib.nullcontext(given) if given is not None else local_pool(min(workers, len(queue)))) as pool:
        try:
            while queue or pool.busy:
                while queue and pool.free:
                    t = queue.pop(0)
                    attempts[t["run_id"]] += 1
                    pool.submit(execute_run, t, tag=t)
                bar.running = pool.busy
                bar.update()
                for t, ok, out in pool.wait(0.5):
                    bar.running = pool.busy
                    if ok:
                        finished(out)
                    elif not isinstance(out, WorkerDied):  # execute_run returns its errors: not expected
                        finished({"run_id": t["run_id"], "status": "error", "reason": f"{type(out).__name__}: {out}"})
                    elif attempts[t["run_id"]] > retries:
                        finished({"run_id": t["run_id"], "status": "lost",
                                  "reason": f"the worker died {attempts[t['run_id']]} times ({out})"})
                    else:  # its folder is cleared and the run done again, first in the queue
                        queue.insert(0, t)
        except KeyboardInterrupt:
            res.interrupted = True
            _interrupt_pool(pool, finished)
            raise


def _interrupt_pool(pool: WorkerPool, finished: Callable[[dict[str, Any]], None]) -> None:
    """Ctrl-C: interrupt the runs in flight (SIGINT to each worker: the loop writes status
    ``interrupted``) and collect them for up to 30 s; then kill what is left (its folder stays
    incomplete: resume reruns it)."""
    pool.interrupt()
    for _t, ok, out in pool.drain(30.0):
        if ok:
            finished(out)
    pool.close()  # no second grace period when the pool's block exits


def _probe(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast (one line) when nothing listens at a Ray address: ``ray.init`` retries for minutes."""
    import socket

    hostport = address.split("://", 1)[-1].rstrip("/")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise SweepError("--address", f"expected HOST:PORT or ray://HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise SweepError("--address", f"no Ray head reachable at {hostport} ({e.strerror or e})") from None


def _ray_task(task: dict[str, Any]) -> dict[str, Any]:
    return execute_run(task)


def _run_ray(tasks: list[dict[str, Any]], workers: int, address: str | None, retries: int,
             finished: Callable[[dict[str, Any]], None], bar: CampaignProgress, res: CampaignResult) -> None:
    if address:
        _probe(address)
    try:
        import ray
    except ImportError:
        raise SweepError("--engine", "ray is not installed (pip install 'rovertrac[ray]')") from None
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    pypath = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p)
    env = {"PYTHONPATH": pypath, **{k: "1" for k in _THREAD_VARS}}
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {"runtime_env": {"env_vars": env}, "log_to_driver": False, "logging_level": "WARNING"}
        if address:
            ray.init(address=address, **kw)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, **kw)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(_ray_task)
        refs = {remote.options(name=f"rovertrac-run-{t['run_id']}").remote(t): t for t in tasks}
        cpus = max(1, int(ray.cluster_resources().get("CPU", workers)))
        pending = list(refs)
        try:
            while pending:
                bar.running = min(len(pending), cpus)
                bar.update()
                ready, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                for ref in ready:
                    t = refs[ref]
                    try:
                        out = ray.get(ref)
                    except Exception as e:  # noqa: BLE001 - retries exhausted: record and go on
                        out = {"run_id": t["run_id"], "status": "lost", "reason": f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"}
                    bar.running = min(len(pending), cpus)
                    finished(out)
        except KeyboardInterrupt:
            res.interrupted = True
            for ref in pending:
                ray.cancel(ref)  # KeyboardInterrupt in the task: the loop writes status interrupted
            ready, _ = ray.wait(pending, num_returns=len(pending), timeout=30.0)
            for ref in ready:
                try:
                    finished(ray.get(ref))
                except Exception:  # noqa: BLE001 - cancelled before it started
                    pass
            raise
    finally:
        if started:
            ray.shutdown()


def run_sweep(spec: SweepSpec, *, scenario_path: str, out_dir: str | None = None, engine: str = "local",
              workers: int | None = None, address: str | None = None, recording: bool = False,
              figures: bool = True, progress: bool = False, sweep_file: str | None = None) -> "Any":
    """Plan, run (resuming what ``out_dir`` already has) and report a sweep; returns the
    ``sweep.parquet`` table (:class:`pyarrow.Table`, one row per run).

    ``out_dir`` None runs in a temporary folder that is removed afterwards (the table is
    returned in memory).
    """
    from sil.campaign.report import build_report

    pl = plan(spec, scenario_path)
    tmp = None
    if out_dir is None:
        tmp = tempfile.mkdtemp(prefix="rovertrac-sweep-")
        out_dir = tmp
    try:
        res = run_campaign(pl, out_dir, engine=engine, workers=workers, address=address, recording=recording,
                           progress=progress, sweep_file=sweep_file)
        if res.interrupted:
            raise KeyboardInterrupt
        return build_report(out_dir, figures=figures and tmp is None)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def default_out(pl: Plan) -> str:
    return os.path.join("runs", "sweep-" + pl.name)


def runs_to_execute(pl: Plan, out_dir: str) -> Sequence[RunPlan]:
    """The runs a resumed invocation would execute (those without a final summary)."""
    return [pl.runs[i] for i in indices_to_execute(pl, out_dir)]


def indices_to_execute(pl: Plan, out_dir: str) -> list[int]:
    """The run indices a resumed invocation would execute (without rebuilding every run)."""
    ids = pl.runs.run_ids() if hasattr(pl.runs, "run_ids") else [r.run_id for r in pl.runs]
    return [i for i, rid in enumerate(ids) if run_status(os.path.join(out_dir, "runs", rid)) not in FINAL]


# ---- compare on the same pool ----------------------------------------------------------------

def run_variant(task: dict[str, Any]) -> dict[str, Any]:
    """One variant of ``rovertrac compare`` in a pool worker: the run's folder is written, and
    its status, summary and columns (for the overlaid recording) come back."""
    from sil.run.loop import run
    from sil.scenario import resolve

    signal.signal(signal.SIGINT, signal.default_int_handler)
    sc = resolve(task["raw"], task["variant"], task["sets"], source=task["source"], trajectory=False)  # compare resolved it in full
    res = run(sc, task["out_dir"], recording=False, progress=False, visual=task["visual"])
    return {"status": res.status, "reason": res.reason, "summary": res.summary, "columns": res.columns}


@contextlib.contextmanager
def variant_pool(workers: int):
    """The ``spawn`` pool of ``rovertrac compare`` (:func:`run_variants`, then :class:`FigureJob`):
    ``workers`` processes with one BLAS/OpenMP thread each; on Ctrl-C the tasks in flight get the
    loop's time to write their files."""
    with _one_thread_per_worker(), WorkerPool(workers, initializer=_worker_init) as pool:
        yield pool


def run_variants(raw: dict[str, Any], source: str, sets: Sequence[str], out_dirs: dict[str, str], workers: int,
                 visual: bool, pool: WorkerPool | None = None) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """Run the variants ``out_dirs`` names on a ``spawn`` pool of ``workers`` processes (``pool``: a
    running :func:`variant_pool` to use instead, e.g. to draw the figures next).

    Returns (results by variant name, in the given order; {variant: why} for those whose worker
    died, their folders left incomplete). Other exceptions of a run are raised here, as in-process.
    """
    tasks = [{"raw": raw, "variant": n, "sets": list(sets), "source": source, "out_dir": d, "visual": visual}
             for n, d in out_dirs.items()]
    with (contextlib.nullcontext(pool) if pool is not None else variant_pool(min(workers, len(tasks)))) as p:
        outs = p.run_all(run_variant, tasks)
    results, died = {}, {}
    for name, (ok, value) in zip(out_dirs, outs):
        if ok:
            results[name] = value
        elif isinstance(value, WorkerDied):
            died[name] = str(value)
        else:
            raise value
    return results, died


def draw_figures(task: dict[str, Any]) -> list[str]:
    """A pool worker's share of a folder's figures (:func:`sil.view.figures.write_figures` of
    ``task["names"]``); the paths written."""
    from sil.view.figures import write_figures

    return write_figures(task["folder"], names=task["names"])


class FigureJob:
    """The figures of a run or compare folder, drawn by a pool's free workers (all of them should
    be idle) while the caller goes on (``rovertrac compare`` writes its recording meanwhile);
    :meth:`wait` collects them."""

    def __init__(self, pool: WorkerPool, folder: str) -> None:
        from sil.view.figures import FIGURES

        self.pool = pool
        n = max(1, min(pool.free, len(FIGURES)))
        self.shares = [FIGURES[i::n] for i in range(n)]  # round robin: each worker some of the costly ones
        for i, names in enumerate(self.shares):
            pool.submit(draw_figures, {"folder": folder, "names": names}, tag=("figures", i))

    def wait(self) -> list[str]:
        """The paths written, in :data:`~sil.view.figures.FIGURES` order; the first failure (a
        worker's exception, or :class:`WorkerDied`) is raised after every share has ended."""
        from sil.view.figures import FIGURES

        paths: list[str] = []
        error: BaseException | None = None
        while self.pool.busy:
            for _, ok, value in self.pool.wait(None):
                if ok:
                    paths += value
                elif error is None:
                    error = value
        if error is not None:
            raise error
        order = {name: k for k, name in enumerate(FIGURES)}
        return sorted(paths, key=lambda p: order.get(os.path.basename(p), len(order)))

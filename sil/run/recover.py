"""Run folders after the fact: is a folder complete, and completing one whose run was killed.

A run folder is complete when it holds ``summary.json`` (written last). One without it was
stopped by SIGKILL, a power cut or a crash of the interpreter: it holds ``manifest.json`` and
the time series up to the last flush (``timeseries.parts/``). :func:`recover` merges the parts
into ``timeseries.parquet``, closes the recording (``rerun rrd merge`` writes the footer), and
recomputes ``summary.json`` from the data with status ``killed-recovered`` (``rovertrac
summarize RUN``).
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from types import SimpleNamespace
from typing import Any

from sil.run import metrics

from sil.safety import rundir
from sil.data.tables import Timeseries, dump_json, load_json, merge_parts, remove_parts, timeseries_rows
from sil.scenario import Scenario, resolve

__all__ = ["state", "recover", "incomplete_message"]


def state(run_dir: str) -> tuple[str, dict[str, Any] | None, float | None]:
    """(``complete`` | ``comparison`` | ``incomplete`` | ``none``, the summary (of a comparison:
    comparison.json) if complete, seconds of data)."""
    summ = os.path.join(run_dir, rundir.SUMMARY)
    if os.path.isfile(summ) and not os.path.islink(summ):
        s = load_json(summ)
        return "complete", s, (s.get("sim") or {}).get("duration_s")
    comp = os.path.join(run_dir, "comparison.json")
    if os.path.isfile(comp) and not os.path.islink(comp):
        return "comparison", load_json(comp), None
    if not rundir.is_run_folder(run_dir):
        return "none", None, None
    _, t_last = timeseries_rows(run_dir)
    return "incomplete", None, t_last


def incomplete_message(run_dir: str, seconds: float | None) -> str:
    return (f"{run_dir}: incomplete run: no summary.json, {0.0 if seconds is None else seconds:.2f} s of data "
            f"(`rovertrac summarize {run_dir}` completes it)")


def scenario_of(man: dict[str, Any]) -> Scenario:
    """The scenario a manifest records (its resolved dict, validated again)."""
    sc = resolve(man["resolved"], None, (), source=man.get("source"))
    return dataclasses.replace(sc, variant=man.get("variant"))


def _close_recording(run_dir: str) -> str:
    """``recording.rrd.partial`` of a killed run -> ``recording.rrd`` with its footer."""
    part = os.path.join(run_dir, rundir.RECORDING_PARTIAL)
    if not os.path.isfile(part) or os.path.islink(part):
        return "none"
    out = os.path.join(run_dir, rundir.RECORDING)
    tmp = rundir.tmp_name(out)
    rundir.unlink_quiet(tmp)
    try:
        res = subprocess.run([sys.executable, "-m", "rerun", "rrd", "merge", part, "-o", tmp], capture_output=True,
                             text=True, timeout=600, env={**os.environ, "RERUN_ANALYTICS": "0"})
    except (OSError, subprocess.SubprocessError):
        res = None
    if res is None or res.returncode != 0 or not os.path.isfile(tmp):
        rundir.unlink_quiet(tmp)
        return "kept recording.rrd.partial (rerun rrd merge failed)"
    os.replace(tmp, out)
    rundir.unlink_quiet(part)
    return "recording.rrd closed"


def recover(run_dir: str) -> dict[str, Any]:
    """Complete a run folder whose run stopped without ``summary.json``; returns the new summary.

    Raises :class:`sil.safety.rundir.RunFolderError` if ``run_dir`` is not such a folder or another
    process still writes into it (its lock is held).
    """
    kind, _, _ = state(run_dir)
    if kind == "complete":
        raise rundir.RunFolderError(run_dir, "complete run (it has summary.json): nothing to recover")
    man_path = os.path.join(run_dir, rundir.MANIFEST)
    if not os.path.isfile(man_path):
        raise rundir.RunFolderError(run_dir, "not a run folder (no manifest.json)")
    man = load_json(man_path)
    if man.get("kind") != "run":
        raise rundir.RunFolderError(run_dir, f"a {man.get('kind')} folder: summarize its run folders one by one")
    folder = rundir.lock(run_dir)
    try:
        sc = scenario_of(man)
        if not os.path.isfile(os.path.join(run_dir, rundir.TIMESERIES)):
            merge_parts(run_dir)
        else:  # killed after the merge: the parts are already in the file
            remove_parts(run_dir)  # parts left beside a complete timeseries.parquet
        rec = _close_recording(run_dir)
        cols = Timeseries(run_dir)
        n = cols.num_rows
        t_last = (cols.last("t") or 0.0) if n else 0.0  # the last row group only
        reason = (f"the run stopped without writing summary.json (killed at about t = {t_last:.2f} s); "
                  f"recomputed by `rovertrac summarize` from the {n} rows written; {rec}")
        plant = SimpleNamespace(force_filter=man.get("force_filter") or "not stated by the plant")
        summary = metrics.summarize(sc, cols, status="killed-recovered", reason=reason, wall_s=0.0, plant=plant,
                                    delay_steps=int(man.get("sensor_delay_steps") or 0))
        summary["sim"]["wall_s"] = None  # unknown: the run did not live to measure it
        summary["sim"]["realtime_factor"] = None
        man.update(status="killed-recovered", recovered_utc=rundir.now_utc(), rows=n)
        dump_json(man_path, man)
        dump_json(os.path.join(run_dir, rundir.SUMMARY), summary)
        return summary
    finally:
        folder.release()

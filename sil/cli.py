"""``rovertrac`` command line.

::

    rovertrac run SCENARIO [--variant NAME] [--out DIR] [--set key.path=value ...] [--no-recording] [--no-figures] [--quiet] [--force]
    rovertrac compare SCENARIO [--out DIR] [--set ...] [--no-recording] [--no-figures] [--quiet] [--workers N] [--force]
    rovertrac validate SCENARIO [--set ...]      (or RUN_DIR: is the run folder complete?)
    rovertrac summarize RUN_DIR
    rovertrac plot RUN_OR_COMPARE_DIR
    rovertrac view RUN_DIR [--web]
    rovertrac summarize RUN_DIR
    rovertrac sweep SWEEP.yaml [--workers N] [--engine local|ray] [--address ADDR] [--out DIR] [--dry-run] [--recording] [--no-figures] [--quiet]
    rovertrac sweep-report DIR [--no-figures]
    rovertrac model export SCENARIO OUT.xml [--variant NAME] [--set ...]
    rovertrac --version

Exit codes: 0 ok; 2 bad input, an output folder refused (a file, not writable, an earlier run
without --force, another process writing into it) or an incomplete run folder (one line on
stderr naming the key or path and the reason, no traceback); 3 the run failed (diverged); 130
interrupted by Ctrl-C (SIGINT), 128 + the signal number for SIGTERM (143) and SIGHUP (129).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys

# no command renders with MuJoCo: without this its import loads GLFW's library and its bindings
# (about 0.1 s of start-up, issue 22); a MUJOCO_GL the user set is kept
os.environ.setdefault("MUJOCO_GL", "disable")
# pyarrow and the Rerun SDK each allocate through a bundled mimalloc, which by default keeps
# freed pages for a while and, in a process that then allocates little, keeps them all: at 0 it
# returns them at its next call. The command's peak memory drops by 20-50 MB and stops growing
# with the run's length (case 1, 60 / 600 / 3600 s: 244 / 265 / 289 MB against 263-282 / 282-305 /
# 329-343 MB; no time measured beside the noise; docs/outputs.md, Memory). Read by each allocator
# when it is first used, so set before pyarrow or rerun is imported; a value the user set is kept.
os.environ.setdefault("MIMALLOC_PURGE_DELAY", "0")
from typing import Any, Callable, Mapping, Sequence

from sil.safety import signals

__all__ = ["main", "comparison_table"]

EXIT_OK, EXIT_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130


from rovertrac import __version__ as VERSION  # noqa: E402  (the one place: rovertrac/__init__.py)


def version_text() -> str:
    """``rovertrac --version``: the package, the MuJoCo it runs with, and which C cores are active
    (where from: the extension built at install time or the developer fallback's first-use compile;
    the desired trajectory integrates in the controller core's shared object)."""
    import mujoco

    from rovertrac import ccontrol, trajectory
    from sil.twin import cstep

    lib, why = ccontrol.load()
    ctrl = f"C ({ccontrol.origin()})" if lib is not None else f"Python ({why})"
    twin = f"C ({cstep.origin()})" if cstep.load() is not None else f"Python ({cstep.unavailable_reason()})"
    traj_why = trajectory.compiled_reason()
    traj = "C (in the controller core's object)" if traj_why is None else f"Python ({traj_why})"
    return (f"rovertrac {VERSION}\nmujoco {mujoco.__version__}\ncontroller core: {ctrl}\ntwin step: {twin}\n"
            f"desired trajectory: {traj}")


class _Version(argparse.Action):
    """--version, computed only when asked (it loads MuJoCo and the C cores)."""

    def __init__(self, option_strings, dest, **kw):
        super().__init__(option_strings, dest, nargs=0, help="print the version, the MuJoCo version and the C cores")

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()

EPILOG = """\
exit codes:
  0    ok
  2    bad input: one line on stderr naming the key and the reason (no traceback)
  3    the run diverged (every file is still written, with status: diverged), or a variant's
       worker process of compare died (its folder is incomplete)
  130  interrupted with Ctrl-C (files written for the steps done, status: interrupted)

Run 'rovertrac COMMAND --help' for the options of one command.
"""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        sys.stderr.write(f"{self.prog}: {message}\n")
        raise SystemExit(EXIT_INPUT)


def _parser() -> argparse.ArgumentParser:
    raw = argparse.RawDescriptionHelpFormatter
    ap = _Parser(prog="rovertrac", description="Six-wheel lunar rover traction-control testbed (SIL).",
                 epilog=EPILOG, formatter_class=raw)
    ap.add_argument("--version", action=_Version)
    sub = ap.add_subparsers(dest="cmd", parser_class=_Parser, title="commands", metavar="COMMAND")

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("scenario", help="scenario YAML file")
        p.add_argument("--set", dest="sets", action="append", default=[], metavar="key.path=value",
                       help="override one key (value parsed as YAML); repeatable")

    def add(name: str, help: str, description: str = "") -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=description or help, epilog=EPILOG, formatter_class=raw)

    def outputs(p: argparse.ArgumentParser, out_default: str, recording: str, replaced: str) -> None:
        """The output options of ``run`` and ``compare``: --out, --no-recording, --no-figures, --quiet, --force."""
        p.add_argument("--out", default=None, help=f"output folder (default {out_default})")
        p.add_argument("--no-recording", action="store_true", help=f"skip {recording}")
        p.add_argument("--no-figures", action="store_true", help="skip figures/*.png")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        p.add_argument("--force", action="store_true", help=f"replace an earlier {replaced}")

    p = add("run", "run one scenario (one variant)",
            "Run one scenario. On a scenario with variants, --variant NAME picks one; without it the base "
            "scenario (the file without any variant's overrides) runs, and a note on stderr says so.")
    common(p)
    p.add_argument("--variant", default=None, help="variant name (see the scenario's variants)")
    outputs(p, "runs/<scenario>[/<variant>]", "recording.rrd", "run in the output folder (its files are removed first)")

    p = add("compare", "run every variant; one folder each, comparison.md/.json, figures, one overlaid recording")
    common(p)
    outputs(p, "runs/<scenario>-compare", "the overlaid recording.rrd", "comparison in the output folder")
    p.add_argument("--workers", type=int, default=None,
                   help="variants run in parallel processes (default: the CPU count; 1 = one after another here)")

    p = add("validate", "validate a scenario and all its variants (or say whether a run folder is complete)")
    common(p)

    p = add("summarize", "complete a run folder whose run was killed: recompute summary.json from its data")
    p.add_argument("run_dir", help="run folder")

    p = add("plot", "(re)build figures/*.png of a run or compare folder from its Parquet files")
    p.add_argument("run_dir", help="a run folder (timeseries.parquet) or a compare folder (one subfolder per variant)")

    p = add("view", "open a run's recording in the Rerun viewer",
            "Open a run's recording.rrd in the Rerun viewer: a native window (needs a display: DISPLAY or "
            "WAYLAND_DISPLAY), or with --web the web viewer served on 127.0.0.1 for a browser.")
    p.add_argument("run_dir", help="run folder (or a .rrd file)")
    p.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1 instead of a native window")

    p = add("export", "export a run or comparison folder to another format (mcap: Foxglove, ROS 2 tools)",
            "Write a complete run or comparison folder's timeseries.parquet as MCAP with Foxglove's Protobuf "
            "schemas (topics in docs/outputs.md), streamed row group by row group. Needs the mcap extra.")
    p.add_argument("run_dir", help="a complete run or comparison folder")
    p.add_argument("--format", choices=["mcap"], default="mcap", help="output format (default mcap)")
    p.add_argument("--out", default=None, help="output file (default RUN_DIR.mcap beside the folder)")
    p.add_argument("--force", action="store_true", help="replace an existing output file")

    p = add("sweep", "run a campaign (grid / Monte Carlo) of scenario runs; see docs/sweeps.md")
    p.add_argument("sweep_file", help="sweep YAML file")
    p.add_argument("--workers", type=int, default=None, help="parallel runs (default: the CPU count)")
    p.add_argument("--engine", choices=("local", "ray"), default="local", help="local process pool or Ray")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray instance)")
    p.add_argument("--out", default=None, help="campaign folder (default runs/sweep-<name>)")
    p.add_argument("--dry-run", action="store_true", help="print the run table and stop")
    p.add_argument("--recording", action="store_true", help="keep each run's recording.rrd")
    p.add_argument("--no-figures", action="store_true", help="skip figures/*.png")
    p.add_argument("--quiet", action="store_true", help="no progress line")

    p = add("sweep-report", "rebuild sweep.parquet, sweep.md and the figures of a campaign folder")
    p.add_argument("dir", help="campaign folder")
    p.add_argument("--no-figures", action="store_true", help="skip figures/*.png")

    p = add("model", "MuJoCo model tools (model export)")
    p.set_defaults(help_text=p.format_help)
    msub = p.add_subparsers(dest="model_cmd", parser_class=_Parser, title="commands", metavar="COMMAND")
    e = msub.add_parser("export", help="write the scenario's MuJoCo model (MJCF) to OUT.xml",
                        description="Write the scenario's compiled MuJoCo model (rover, terrain, incline as gravity, "
                                    "cone, motor limit; friction patches as visual boxes) to OUT.xml, with a header "
                                    "naming the scenario.", epilog=EPILOG, formatter_class=raw)
    common(e)
    e.add_argument("out_xml", help="output .xml path")
    e.add_argument("--variant", default=None)
    ap.set_defaults(help_text=ap.format_help)
    return ap


def _fail(msg: str, code: int = EXIT_INPUT) -> int:
    """Write ONE line (whitespace collapsed, at most 1000 characters) to stderr; return ``code``."""
    line = " ".join(str(msg).split())
    sys.stderr.write((line if len(line) <= 1000 else line[:1000] + "...") + "\n")
    return code


def _default_out(scenario: Any, suffix: str = "") -> str:
    """``runs/<scenario>[<suffix>][/<variant>]``; each name must be one safe path component."""
    from sil.safety.rundir import component

    base = os.path.join("runs", component(scenario.name + suffix, "scenario name"))
    return os.path.join(base, component(scenario.variant, "variant name")) if scenario.variant and not suffix else base


def _status_code(status: str, signum: int | None = None) -> int:
    if status == "interrupted":
        return signals.exit_code(signum)
    return {"ok": EXIT_OK, "diverged": EXIT_FAILED}.get(status, EXIT_FAILED)


def _one_line(summary: dict[str, Any]) -> str:
    tr, tc, sim = summary.get("tracking", {}), summary.get("traction", {}), summary.get("sim", {})

    def f(x: Any, fmt: str = ".3g") -> str:
        return "-" if x is None else format(x, fmt)

    name = summary["scenario"] + (f":{summary['variant']}" if summary.get("variant") else "")
    return (f"{name}: {summary['status']}"
            + (f" ({summary['reason']})" if summary.get("reason") else "")
            + f"  t={f(sim.get('duration_s'))} s  x{f(sim.get('realtime_factor'), '.1f')} real time"
            + f"  |e|max={f(tr.get('output_error_max_m'))} m  util_peak={f(tc.get('utilization_peak'))}"
            + f"  slip_events={len(tc.get('slip_events', []))}")


def cmd_run(args: argparse.Namespace) -> int:
    from sil.run.loop import run
    from sil.safety.rundir import RunFolderError, check_free
    from sil.scenario import ScenarioError, load_scenario
    from rovertrac.params import ParameterError

    try:
        sc = load_scenario(args.scenario, variant=args.variant, sets=args.sets)
        out = args.out or _default_out(sc)
        check_free(out, force=args.force)  # a refused folder is one line, before anything else is said

        def note() -> None:  # once the folder is ours: a process refused by the claim says one line only
            if args.variant is None and sc.variant_names:
                sys.stderr.write(f"note: {sc.name} has variants ({', '.join(sc.variant_names)}); running the base "
                                 "scenario (pick one with --variant NAME, or run them all with 'rovertrac compare')\n")
        res = run(sc, out, recording=False if args.no_recording else None, progress=not args.quiet, force=args.force,
                  on_claimed=note)
    except (ScenarioError, RunFolderError) as e:
        return _fail(e)
    except ParameterError as e:  # a plant refused a setting: name the key
        return _fail(e)
    print(_one_line(res.summary))
    if not args.no_figures:
        _figures(out)
    print(f"outputs: {out}")
    return _status_code(res.status, res.signum)


def _figures(folder: str) -> None:
    """figures/*.png of a run or compare folder; a failure to plot never fails the run."""
    from sil.view.figures import write_figures

    _report_figures(folder, lambda: write_figures(folder))


def _report_figures(folder: str, draw: Callable[[], list[str]]) -> None:
    """``draw()`` (the paths of the figures written) and its line; a failure never fails the run."""
    try:
        paths = draw()
    except Exception as e:  # the run's own files are written; say why the figures are not
        sys.stderr.write(f"figures: not written ({type(e).__name__}: {' '.join(str(e).split())})\n")
        return
    if paths:
        print(f"figures: {os.path.join(folder, 'figures')} ({len(paths)} PNG)")


# ---- compare -------------------------------------------------------------------------------

_TABLE = (
    ("status", ("status",), "s"),
    ("|e| max [m]", ("tracking", "output_error_max_m"), ".4g"),
    ("|e| rms [m]", ("tracking", "output_error_rms_m"), ".4g"),
    ("|e| max after settle [m]", ("tracking", "output_error_max_after_settle_m"), ".4g"),
    ("ratio long rms", ("traction", "ratio_long_rms"), ".4g"),
    ("ratio lat rms", ("traction", "ratio_lat_rms"), ".4g"),
    ("utilisation peak", ("traction", "utilization_peak"), ".4g"),
    ("slip events", ("traction", "slip_events"), "n"),
    ("first slip [s]", ("traction", "first_slip_t_s"), ".4g"),
    ("max accel before slip [m/s²]", ("traction", "max_accel_before_slip_mps2"), ".4g"),
    ("n̂ rmse [N]", ("estimation", "normal", "rmse_N"), ".4g"),
    ("λ̂ long rmse [N]", ("estimation", "longitudinal", "rmse_N"), ".4g"),
    ("λ̂ lat rmse [N]", ("estimation", "lateral", "rmse_N"), ".4g"),
    ("null-space residual max", ("distribution", "nullspace_residual_max"), ".3g"),
    ("real-time factor", ("sim", "realtime_factor"), ".3g"),
)


def _get(d: Any, path: Sequence[str]) -> Any:
    for p in path:
        if not isinstance(d, dict) or p not in d:
            return None
        d = d[p]
    return d


def md_cell(text: Any) -> str:
    """One Markdown table cell: pipes escaped, line breaks folded to spaces."""
    return " ".join(str(text).split()).replace("\\", "\\\\").replace("|", "\\|")


NOT_RUN = "not run"


def comparison_table(summaries: dict[str, dict[str, Any]],
                     variants: Sequence[str] | None = None) -> tuple[str, dict[str, Any]]:
    """(Markdown table, JSON-able dict) comparing the variants' key figures.

    ``variants`` lists every variant of the comparison in order (default: those in
    ``summaries``); one without a summary (an interrupted ``compare`` never ran it) gets the
    status ``not run`` and ``-`` in every other row. Cells are escaped (:func:`md_cell`), so
    the table is valid GitHub/CommonMark table syntax with one cell per column in every row.
    """
    names = list(variants) if variants is not None else list(summaries)
    rows, data = [], {}
    for label, path, fmt in _TABLE:
        cells = []
        for n in names:
            if n not in summaries:
                v = NOT_RUN if path == ("status",) else None
                cells.append("-" if v is None else v)
                data.setdefault(".".join(path), {})[n] = v
                continue
            v = _get(summaries[n], path)
            if fmt == "n":
                v = None if v is None else len(v)
                cells.append("-" if v is None else str(v))
            elif fmt == "s":
                cells.append("-" if v is None else str(v))
            else:
                cells.append("-" if v is None else format(v, fmt))
            data.setdefault(".".join(path), {})[n] = v
        rows.append("| " + " | ".join(md_cell(c) for c in (label, *cells)) + " |")
    head = "| metric | " + " | ".join(md_cell(n) for n in names) + " |\n|---|" + "---|" * len(names)
    return head + "\n" + "\n".join(rows) + "\n", data


def cmd_compare(args: argparse.Namespace) -> int:
    from sil.safety import rundir
    from sil.run.loop import FLUSH_S, run, run_pair_dir
    from sil.data.tables import Timeseries, dump_json, iter_chunks
    from sil.view.recording import write_rrd
    from sil.run.outputs import RECORDING_EVERY
    from sil.scenario import ScenarioError, load_raw, resolve, variant_names
    from sil.scenario.load import _with_variant_sets
    from rovertrac.params import ParameterError

    try:
        raw = load_raw(args.scenario)
        names = variant_names(_with_variant_sets(raw, args.sets))
        if not names:
            return _fail(f"variants: {args.scenario} has no variants to compare")
        scenarios = {n: resolve(raw, n, args.sets, source=args.scenario) for n in names}
        first = scenarios[names[0]]
        out = args.out or _default_out(first, "-compare")
        dirs = {n: run_pair_dir(out, n) for n in names}
        # every folder is checked before the first simulation; --force empties the old comparison first
        top = rundir.claim(out, force=args.force, subfolders=True)
    except (ScenarioError, rundir.RunFolderError) as e:
        return _fail(e)
    summaries: dict[str, dict[str, Any]] = {}
    done: list[str] = []
    died: dict[str, str] = {}  # variants whose pool worker died
    plant = None
    worst = EXIT_OK
    workers = args.workers or os.cpu_count() or 1
    if workers < 1:
        top.release(remove_if_unused=True)
        return _fail(f"--workers: must be >= 1, got {workers}")
    pool = figures_job = None  # the variants' pool and the figures its workers draw (the parallel path)
    with contextlib.ExitStack() as stack:  # the variants' pool, open until its workers have drawn the figures
        try:
            try:
                for d in dirs.values():
                    rundir.check_free(d, force=args.force)
                man = rundir.manifest(first, kind="compare", extra={"variants": list(names), "variant": None})
                dump_json(top.file(rundir.MANIFEST), man)
                if workers > 1 and len(scenarios) > 1:  # same outputs, variants in parallel (sil.campaign.sweep's pool)
                    from sil.scenario.adapters import build_plant
                    from sil.campaign.sweep import run_variants, variant_pool

                    pool = stack.enter_context(variant_pool(min(workers, len(scenarios))))
                    results, died = run_variants(raw, args.scenario, args.sets, dirs, workers, visual=not args.no_recording,
                                                 pool=pool)
                    for n, r in results.items():
                        summaries[n] = r["summary"]
                        done.append(n)
                        print(_one_line(r["summary"]))
                        worst = max(worst, _status_code(r["status"]))
                    for n, why in died.items():  # killed, out of memory: that variant only
                        sys.stderr.write(f"{n}: {why}; its folder {dirs[n]} is incomplete (rovertrac summarize recovers it)\n")
                        worst = max(worst, EXIT_FAILED)
                    plant = build_plant(first) if not args.no_recording else None  # for the meshes of the recording
                else:
                    for n, sc in scenarios.items():
                        res = run(sc, dirs[n], recording=False, progress=not args.quiet, visual=not args.no_recording,
                                  force=args.force)
                        plant = plant or res.plant
                        summaries[n] = res.summary
                        done.append(n)
                        print(_one_line(res.summary))
                        worst = max(worst, _status_code(res.status, res.signum))
                        if res.status == "interrupted":
                            break
            except KeyboardInterrupt as e:  # between two variants
                worst = max(worst, signals.exit_code(getattr(e, "signum", None)))
            except (rundir.RunFolderError, ParameterError) as e:
                if not done:
                    return _fail(e)
                sys.stderr.write(" ".join(str(e).split()) + "\n")
                worst = max(worst, EXIT_INPUT)
            not_run = [n for n in names if n not in summaries]
            table, data = comparison_table(summaries, names)
            stopped = [n for n in not_run if n not in died]
            note = (f"**Interrupted**: not run: {', '.join(stopped)} (their columns are `-`).\n\n" if stopped else "")
            note += "".join(f"**Incomplete**: {n}: {why} (its columns are `-`).\n\n" for n, why in died.items())
            with signals.held(raise_after=False):  # the comparison files are written whole
                md = f"# {first.name}: variants compared\n\n{first.spec.description.strip()}\n\n{note}{table}"
                rundir.write_atomic(top.file("comparison.md"), md.encode("utf-8"))
                dump_json(top.file("comparison.json"), {"scenario": first.name, "variants": names, "not_run": not_run,
                                                        "metrics": data, "summaries": summaries})
                if pool is not None and done and not args.no_figures:
                    from sil.campaign.sweep import FigureJob

                    # the pool's idle workers draw the figures (in comparison.json's order of the
                    # variants) while this process writes the recording
                    figures_job = FigureJob(pool, out)
                if not args.no_recording and done and first.spec.rig is None:  # replayed from each variant's file (the rig has no recording)
                    # sends of RECORDING_EVERY chunks, as a run's own recording starts (Rerun's cost is per
                    # send: 2000-row sends of case 1 write its 90 s compare in about 0.7 s against 1.9 s)
                    rows = max(1, int(round(FLUSH_S * first.spec.sim.control_rate_hz))) * RECORDING_EVERY
                    write_rrd(top.file(rundir.RECORDING), first, [(n, iter_chunks(dirs[n], rows)) for n in done], plant=plant,
                              events=[(summaries[n].get("traction") or {}).get("slip_events") or [] for n in done],
                              event_columns=[Timeseries(dirs[n]) for n in done])
                man.update(status="ok" if worst == EXIT_OK else "incomplete" if len(done) < len(names) else "done",
                           ended_utc=rundir.now_utc(), variants_done=done)
                dump_json(top.file(rundir.MANIFEST), man)
        finally:
            top.release()
        if not args.no_figures and done:
            if figures_job is not None:
                _report_figures(out, figures_job.wait)
            else:
                _figures(out)
        print(table, end="")
        print(f"outputs: {out}")
        return worst


def _run_folder_line(path: str) -> tuple[int, str]:
    """(exit code, one line) about a run folder: complete (its summary line) or incomplete."""
    from sil.run.recover import incomplete_message, state

    kind, summary, seconds = state(path)
    if kind == "comparison":
        return EXIT_OK, f"complete comparison: {summary.get('scenario')} (variants: {', '.join(summary.get('variants', []))})"
    if kind == "complete":
        return EXIT_OK, f"complete run: {_one_line(summary)}" if "scenario" in summary else f"{path}: complete run"
    if kind == "incomplete":
        return EXIT_INPUT, incomplete_message(path, seconds)
    return EXIT_INPUT, f"{path}: not a run folder (no summary.json, manifest.json or time series)"


def cmd_export(args: argparse.Namespace) -> int:
    from sil.export.mcap import ExportError, export_mcap

    try:
        path, counts = export_mcap(args.run_dir, args.out, force=args.force)
    except ExportError as e:
        return _fail(str(e))
    print(f"{path}: {sum(counts.values())} messages on {len(counts)} topics")
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    from sil.scenario import ScenarioError, validate_all

    if os.path.isdir(args.scenario):  # a run folder: is it complete?
        code, line = _run_folder_line(args.scenario)
        if code != EXIT_OK:
            return _fail(line, code)
        print(line)
        return EXIT_OK
    try:
        scs = validate_all(args.scenario, args.sets)
    except ScenarioError as e:
        return _fail(e)
    names = [s.variant for s in scs[1:]]
    print(f"ok: {scs[0].name}" + (f" (variants: {', '.join(names)})" if names else ""))
    return EXIT_OK


def has_display(env: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """Whether a native viewer window can open: on Linux and the BSDs an X11 (``DISPLAY``) or
    Wayland (``WAYLAND_DISPLAY``) display must be set; macOS and Windows always have one."""
    env = os.environ if env is None else env
    platform = sys.platform if platform is None else platform
    if platform.startswith(("darwin", "win", "cygwin")):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def cmd_plot(args: argparse.Namespace) -> int:
    from sil.view.figures import FigureInputError, write_figures

    try:
        paths = write_figures(args.run_dir)
    except FigureInputError as e:
        return _fail(e)
    for p in paths:
        print(p)
    return EXIT_OK


def cmd_view(args: argparse.Namespace) -> int:
    path = args.run_dir
    if os.path.isdir(path):
        code, line = _run_folder_line(path)
        if code != EXIT_OK and os.path.exists(os.path.join(path, "manifest.json")):
            return _fail(line, code)
        path = os.path.join(path, "recording.rrd")
    if not os.path.isfile(path):
        return _fail(f"{args.run_dir}: no recording.rrd (was the run made with --no-recording?)")
    if not args.web and not has_display():
        return _fail("view: no display here (DISPLAY and WAYLAND_DISPLAY are not set); use "
                     f"'rovertrac view {args.run_dir} --web' and open the address it prints in a browser")
    cmd = [sys.executable, "-m", "rerun", path]
    if args.web:  # loopback only (servers bind 0.0.0.0 by default)
        cmd += ["--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port", "9090", "--port", "9877"]
        print("web viewer: http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9877%2Fproxy")
    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt as e:
        return signals.exit_code(getattr(e, "signum", None))


def cmd_summarize(args: argparse.Namespace) -> int:
    """Complete a killed run's folder (sil.run.recover.recover); a complete one is left as it is."""
    from sil.run.recover import recover, state
    from sil.safety.rundir import RunFolderError
    from sil.scenario import ScenarioError

    kind, summary, _ = state(args.run_dir) if os.path.isdir(args.run_dir) else ("none", None, None)
    if kind == "complete":
        print(f"complete run, summary.json kept: {_one_line(summary)}")
        return EXIT_OK
    if kind == "comparison":
        return _fail(f"{args.run_dir}: a comparison folder: summarize its variant folders one by one")
    try:
        summary = recover(args.run_dir)
    except (RunFolderError, ScenarioError) as e:
        return _fail(e)
    print(_one_line(summary))
    print(f"outputs: {args.run_dir}")
    return EXIT_OK


def cmd_model_export(args: argparse.Namespace) -> int:
    from sil.scenario.adapters import plant_params, twin_settings
    from sil.scenario import ScenarioError, load_scenario
    from rovertrac.params import ParameterError

    try:
        sc = load_scenario(args.scenario, variant=args.variant, sets=args.sets)
    except ScenarioError as e:
        return _fail(e)
    if sc.spec.plant != "mujoco":
        return _fail(f"plant: 'model export' needs plant: mujoco, the scenario has {sc.spec.plant!r} (use --set plant=mujoco)")
    try:
        from sil.twin import export_xml

        label = sc.name + (f", variant {sc.variant}" if sc.variant else "")
        export_xml(plant_params(sc), twin_settings(sc), args.out_xml,
                   header=f"Model of scenario {label} ({args.scenario})" + (f", with --set {' '.join(args.sets)}" if args.sets else ""))
    except ParameterError as e:
        return _fail(e)
    print(f"wrote {args.out_xml}")
    return EXIT_OK


def cmd_sweep(args: argparse.Namespace) -> int:
    import contextlib

    from sil.campaign.sweep import FINAL, default_out, indices_to_execute, local_pool, run_campaign
    from sil.campaign.report import build_report
    from sil.campaign.spec import MAX_RUNS, SweepError, count_runs, load_sweep, plan

    try:
        if args.workers is not None and args.workers < 1:
            raise SweepError("--workers", f"must be >= 1, got {args.workers}")
        spec, scenario = load_sweep(args.sweep_file)
        count_runs(spec, len(spec.variants or ()) or 1)  # a sweep beyond the limit: refused before anything starts
    except SweepError as e:
        return _fail(e)
    # the local pool's workers start (and import what a run needs) while this process plans
    n = min(args.workers or os.cpu_count() or 1, MAX_RUNS)
    early = not args.dry_run and args.engine == "local"
    try:
        with (local_pool(n) if early else contextlib.nullcontext(None)) as pool:
            pl = plan(spec, scenario)
            out = args.out or default_out(pl)
            if args.dry_run:
                todo = indices_to_execute(pl, out)
                print(pl.table(), end="")
                print(f"{len(pl.runs)} runs, {len(todo)} to run into {out}")
                return EXIT_OK
            import threading

            from sil.campaign.report import warm_imports

            # the report's imports while the head waits for the runs (not after them)
            threading.Thread(target=warm_imports, args=(not args.no_figures,), daemon=True).start()
            res = run_campaign(pl, out, engine=args.engine, workers=args.workers, address=args.address,
                               recording=args.recording, progress=not args.quiet, sweep_file=args.sweep_file,
                               pool=pool)
    except SweepError as e:
        return _fail(e)
    build_report(out, figures=not (args.no_figures or res.interrupted))
    failed = [rid for rid, st in res.status.items() if st not in FINAL and st != "interrupted"]
    print(f"executed {len(res.executed)} runs, skipped {len(res.skipped)} complete ones"
          + (f", {len(failed)} failed" if failed else ""))
    for rid in failed:
        print(f"failed run {rid}: {res.status[rid]}: {res.reason[rid]}", file=sys.stderr)
    print(f"outputs: {out} (sweep.parquet, sweep.md" + (")" if args.no_figures or res.interrupted else ", figures/)"))
    if res.interrupted:
        return _fail("interrupted: run the same command again to resume", EXIT_INTERRUPTED)
    return EXIT_FAILED if failed else EXIT_OK


def cmd_sweep_report(args: argparse.Namespace) -> int:
    from sil.campaign.report import build_report
    from sil.campaign.spec import SweepError

    try:
        table = build_report(args.dir, figures=not args.no_figures)
    except SweepError as e:
        return _fail(e)
    print(f"{table.num_rows} runs; wrote {os.path.join(args.dir, 'sweep.parquet')}, sweep.md"
          + ("" if args.no_figures else ", figures/"))
    return EXIT_OK


COMMANDS = {"run": cmd_run, "compare": cmd_compare, "validate": cmd_validate, "view": cmd_view,
            "summarize": cmd_summarize, "plot": cmd_plot, "model": cmd_model_export, "sweep": cmd_sweep,
            "sweep-report": cmd_sweep_report, "export": cmd_export}  # the subcommand's name -> its handler


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rovertrac`` console script; returns the exit code."""
    signals.install()  # SIGTERM and SIGHUP end a command the way Ctrl-C does, from here on
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:
        return int(e.code) if isinstance(e.code, int) else EXIT_INPUT
    except KeyboardInterrupt as e:
        return _fail("interrupted", signals.exit_code(getattr(e, "signum", None)))
    try:
        if args.cmd is None or (args.cmd == "model" and args.model_cmd is None):
            sys.stdout.write(args.help_text())  # a command group alone: its help, exit 2 (nothing was done)
            return EXIT_INPUT
        if args.cmd in COMMANDS:
            from sil.scenario import shipped

            for key in ("scenario", "sweep_file"):  # a shipped file from any folder (an installed wheel)
                if isinstance(getattr(args, key, None), str):
                    setattr(args, key, shipped.find(getattr(args, key)))
            return COMMANDS[args.cmd](args)
    except KeyboardInterrupt as e:
        return _fail("interrupted", signals.exit_code(getattr(e, "signum", None)))
    return _fail(f"unknown command {args.cmd!r}")


def console() -> int:
    """The ``rovertrac`` console script and ``python -m sil.cli``: :func:`main`, then, before the
    interpreter exits, every object it tracks moved to the collector's permanent generation
    (``gc.freeze``), so that the exit's last collections do not walk all the command's objects
    (the imported libraries' included). The exit is otherwise the usual one: the non-daemon
    threads joined, the ``atexit`` handlers (the Rerun SDK's among them) run, the standard
    streams flushed, the modules torn down; every file a command writes is closed before it
    returns. Measured (issue 22, ``tools/bench_startup.py --exit``): about 0.1 s off a short
    ``rovertrac run`` without figures and about 0.2 s off one with them. :func:`main` itself,
    which the tests call in their own process, does not freeze anything."""
    import gc

    rc = main()
    gc.freeze()
    return rc


if __name__ == "__main__":
    raise SystemExit(console())

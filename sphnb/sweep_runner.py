"""The one runner of sphnb's studies: a sweep's variants, the validation cases and the
convergence benchmarks all run as tasks of `run_variant`, one after another in this process
or on a dask.distributed cluster (`run_tasks`), and a sweep's table and plots.

Each task runs one case in its own directory; on a cluster, a worker runs one task at a time
with the task's numba thread count. A task

- returns the stored result at once when the directory's `result.json` has the task's key
  (the digest of its resolved case and sphnb's version), unless it is `fresh`;
- resumes from the directory's checkpoint when `variant.json` says the checkpoint is this
  task's (an interrupted sweep, or a worker lost mid-run that Dask retries on another):
  a resumed run is bit-identical to an uninterrupted one;
- compiles the case's code first where numba's cache lacks it, and warms it up, so that its
  wall time is the run's alone;
- records a run that stops (a health check, the energy monitor, a bad case) with its message,
  and the study goes on.

`run_sweep` runs a sweep file's variants on an embedded local cluster (workers x threads per
run within the cores) unless given a scheduler address, shows progress (done, running,
failed, an ETA and the dashboard's address), and writes the table (`results.csv`,
`results.json`) and the plots (`plots/`) into the sweep's directory, also after Ctrl-C,
with every finished result.
"""
from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np

from . import __version__
from .sweep import RUN_METRICS, case_digest, variants

RESULT = "result.json"
VARIANT = "variant.json"
RETRIES = 2  # a task that raises runs again this many times (a lost worker's task is rescheduled by Dask itself)


def _json_value(value):
    """numpy arrays and scalars in JSON: lists and floats."""
    return value.tolist() if hasattr(value, "tolist") else float(value)


def _write_json(path, content):
    """Write JSON through a temporary file and a rename: a reader sees the old file or the new."""
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(content, indent=1, default=_json_value))
    os.replace(tmp, path)


def read_result(directory, digest):
    """The stored result of a finished run of the variant with this key, or None."""
    try:
        row = json.loads((Path(directory) / RESULT).read_text())
    except (OSError, ValueError):
        return None
    return row if row.get("digest") == digest and row.get("version") == __version__ else None


def _task(case_path, overrides, directory, digest, threads, metrics, label, index=0, repeat=0, settings=(),
          fresh=False, warm_up=True):
    """What a worker needs to run one case (plain data). threads None: the runner's choice (this
    process's numba threads, or the local workers' share of the cores)."""
    return {"case_path": str(case_path), "overrides": list(overrides), "directory": str(directory), "digest": digest,
            "threads": threads, "metrics": list(metrics), "index": index, "repeat": repeat,
            "settings": [list(s) for s in settings], "label": label, "fresh": bool(fresh), "warm_up": bool(warm_up)}


def task_of(sweep, variant):
    """The task of one variant of a sweep."""
    return _task(sweep.case_path, variant.overrides, variant.directory, variant.digest, sweep.threads, sweep.metrics,
                 variant.label, variant.index, variant.repeat, variant.settings)


def make_task(case_path, overrides, directory, metrics=("steps", "wall_time"), threads=None, label="", index=0,
              fresh=True, warm_up=True, case=None):
    """A task outside a sweep file: `case_path` under `overrides`, run in `directory` with
    `threads` numba threads (default: the runner's choice). `fresh` runs it even where a result
    with its key is stored (a benchmark measures again) and starts it over rather than resume;
    `warm_up` (a run of no length first) keeps code loading out of its wall time. `case`: the
    resolved case, if the caller has it (its digest is the task's key)."""
    from .case import load_case

    case = case if case is not None else load_case(case_path, overrides=list(overrides))
    return _task(case_path, overrides, directory, case_digest(case), threads, metrics, label or str(directory), index,
                 fresh=fresh, warm_up=warm_up)


def _row_of(task):
    """The fields a result row takes from its task."""
    return {key: task[key] for key in ("index", "repeat", "settings", "label", "digest", "directory")}


def run_variant(task):
    """Run one variant to its end (on a worker): its result row, also written to result.json."""
    import numba

    from .case import CaseError, load_case
    from .limits import ConfigurationError
    from .monitors import SimulationError
    from .output import CheckpointError, OutputError
    from .solver import Simulation

    out = Path(task["directory"])
    fresh = task.get("fresh", False)
    done = None if fresh else read_result(out, task["digest"])
    if done is not None:
        return {**done, "skipped": True}
    if task["threads"]:  # else this process's threads (a local worker's: its share of the cores)
        numba.set_num_threads(max(1, min(task["threads"], numba.config.NUMBA_NUM_THREADS)))
    out.mkdir(parents=True, exist_ok=True)
    mine = not fresh and _checkpoint_is_mine(out, task["digest"])
    _write_json(out / VARIANT, {"digest": task["digest"], "version": __version__, "overrides": task["overrides"]})
    row = _row_of(task)
    row.update(version=__version__, status="ok", message="", resumed=False, skipped=False)
    sim = None
    t0 = time.perf_counter()
    try:
        case = load_case(task["case_path"], overrides=task["overrides"])
        _compile_first(task, case, out)
        if task.get("warm_up", True):
            _warm_up(case, out)
        t0 = time.perf_counter()  # the run's own wall time, its compilation and code loading apart
        checkpoint = out / "checkpoint.h5"
        if mine and checkpoint.is_file():
            sim = Simulation.from_checkpoint(checkpoint)
            row["resumed"] = True
            sim.run()
        else:
            sim = Simulation.from_case(case, out_dir=out)
            sim.run(overwrite=True)
    except (SimulationError, ConfigurationError, CaseError, CheckpointError, OutputError, OSError, ValueError) as err:
        where = f"stopped at t = {sim.state.t:.6g} s: " if sim is not None else ""
        row.update(status="failed", message=where + " ".join(str(err).split()))
    row["wall_time"] = time.perf_counter() - t0
    row["run_path"] = str(sim.run_path) if sim is not None else ""
    row["metrics"] = measure(task["metrics"], sim, row) if sim is not None else {}
    _write_json(out / RESULT, row)
    return row


def _warm_up(case, out):
    """A run of no length in out/warm-up: the process loads the case's compiled code (and builds
    a scene) before the timed run. A case that cannot take its first step fails again in the run."""
    import shutil

    from .solver import Simulation

    scratch = out / "warm-up"
    try:
        Simulation.from_case(case, out_dir=scratch).run(t_end=1e-9 * case.time.end, overwrite=True)
    except Exception:  # noqa: BLE001 - the run itself reports what is wrong with the case
        pass
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


#: a run of no length of a case (path, overrides as JSON, scratch directory): compiles its feature set into numba's cache
COMPILE_SCRIPT = """
import json, sys
from sphnb.case import load_case
from sphnb.solver import Simulation
case = load_case(sys.argv[1], overrides=json.loads(sys.argv[2]))
Simulation.from_case(case, out_dir=sys.argv[3]).run(t_end=1e-9 * case.time.end, overwrite=True)
"""


def _compile_first(task, case, out):
    """Compile the case's code, where numba's cache does not hold it yet, in a child process with a
    run of no length: the worker then loads it from the cache, as every later run does (code
    compiled in the process that runs it measured up to 1.7 times slower, docs/performance.md), and
    the run's wall time is its own."""
    import shutil
    import subprocess
    import sys

    from .compiled import is_compiled
    from .features import features_for

    if is_compiled(features_for(case)):
        return
    scratch = out / "compile"
    try:
        subprocess.run([sys.executable, "-c", COMPILE_SCRIPT, task["case_path"], json.dumps(task["overrides"]),
                        str(scratch)], capture_output=True, check=False, timeout=3600)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _checkpoint_is_mine(out, digest):
    try:
        return json.loads((out / VARIANT).read_text()).get("digest") == digest
    except (OSError, ValueError):
        return False


def measure(metrics, sim, row):
    """The sweep's metrics of a (finished or stopped) run: NaN where a metric has no value."""
    from .plots import time_series

    values = {}
    series = None
    cached = {}  # validation case -> its metrics, computed once
    for name in metrics:
        if name in RUN_METRICS:
            values[name] = _run_metric(name, sim, row)
            continue
        head, _, rest = name.partition(":")
        if head == "validation" and "." not in rest:
            # every metric of a validation case, for a run that finished (sphnb.validation's records)
            if row["status"] == "ok":
                values.update({f"{name}.{k}": v for k, v in _validation_metrics(rest, sim, cached).items()})
            continue
        try:
            if head == "validation":
                values[name] = _validation_metric(rest, sim, cached)
                continue
            if series is None:
                series = time_series(sim.run_path)
            values[name] = _reduce(head, _attribute(rest, series, sim.case))
        except (KeyError, ValueError, OSError, ArithmeticError):
            values[name] = math.nan
    return values


def _run_metric(name, sim, row):
    return {"steps": sim.state.step, "advective_steps": sim.advective_steps, "wall_time": row["wall_time"],
            "loop_time": sim.loop_seconds, "particles": sim.state.n, "fluid_particles": sim.scene.n_fluid,
            "t_end": sim.state.t}[name]


def _attribute(name, series, case):
    """A frame attribute over time; crater_depth[.GAUGE] is the fluid's undisturbed level minus the
    gauge's surface height (the `impact` gauge by default)."""
    if name == "crater_depth" or name.startswith("crater_depth."):
        gauge = name.partition(".")[2] or "impact"
        level = max(block.upper[case.vertical] for block in case.fluids)
        return level - series[f"gauge.{gauge}.height"]
    return series[name]


def _reduce(how, values):
    values = np.asarray(values, dtype=float)
    if how == "final":
        return float(values[-1])
    if how == "max":
        return float(np.nanmax(values))
    if how == "min":
        return float(np.nanmin(values))
    return float(np.nanmax(np.abs(values / values[0] - 1.0)))  # drift


def _validation_metric(text, sim, cached):
    case_name, metric = text.split(".", 1)
    return float(_validation_metrics(case_name, sim, cached)[metric])


def _validation_metrics(case_name, sim, cached):
    from .validation import CASES

    if case_name not in cached:
        cached[case_name] = CASES[case_name].metric(sim.run_path, sim.case)
    return cached[case_name]


# ------------------------------------------------------------------ the cluster


def local_workers(threads):
    """Workers of the embedded cluster: as many as the cores hold at `threads` numba threads each."""
    return _share_of_cores(threads)


def local_threads(workers):
    """numba threads per run on `workers` local workers: the cores shared out, at least one."""
    return _share_of_cores(workers)


def _share_of_cores(n):
    return max(1, (os.cpu_count() or 1) // max(1, n))


def run_sweep(sweep, scheduler=None, workers=None, echo=print):
    """Run every variant of the sweep not yet finished; returns the rows of every variant (the
    table, also written to the sweep's directory). KeyboardInterrupt stops it after writing the
    table of what finished."""
    runs = variants(sweep)
    sweep.directory.mkdir(parents=True, exist_ok=True)
    rows = [read_result(v.directory, v.digest) for v in runs]
    todo = [k for k, row in enumerate(rows) if row is None]
    echo(f"sweep {sweep.name}: {len(runs)} runs, {len(runs) - len(todo)} already done, {len(todo)} to run")
    found = [None] * len(todo)
    try:
        if todo:
            run_tasks([task_of(sweep, runs[k]) for k in todo], workers=workers or local_workers(sweep.threads),
                      scheduler=scheduler, echo=echo, rows=found, key_prefix=f"sphnb-{sweep.name}")
    finally:
        for k, row in zip(todo, found):
            rows[k] = row
        write_table(sweep, runs, {v.directory.name: row for v, row in zip(runs, rows)})
    return rows


def run_tasks(tasks, workers=0, scheduler=None, echo=print, on_row=None, rows=None, key_prefix="sphnb"):
    """Run tasks (`make_task`, `task_of`) and return their result rows, in the tasks' order.

    workers = 0 without a scheduler: one after another in this process (the validation driver's
    and the benchmarks' default: each run has the machine to itself). Otherwise on a Dask cluster:
    an embedded local one of `workers` worker processes, one task at a time each, or the one at
    `scheduler`. `echo` gets a progress line per finished task (None: quiet), `on_row(k, row)`
    each row as it comes. `rows` (a list as long as `tasks`) is filled in place, so a caller
    keeps what finished when KeyboardInterrupt stops the run; a task whose result reached its
    directory but not this process is read back from there."""
    rows = [None] * len(tasks) if rows is None else rows
    try:
        if not workers and not scheduler:
            progress = _Progress(len(tasks), 1, echo)
            for k, task in enumerate(tasks):
                rows[k] = run_variant(task)
                progress.finished(rows[k], task["label"])
                if on_row:
                    on_row(k, rows[k])
        else:
            _run_on_cluster(tasks, workers, scheduler, echo, on_row, rows, key_prefix)
    finally:
        for k, task in enumerate(tasks):
            rows[k] = rows[k] or read_result(task["directory"], task["digest"])
    return rows


def _run_on_cluster(tasks, workers, scheduler, echo, on_row, rows, key_prefix):
    import logging

    from dask.distributed import Client, LocalCluster, as_completed

    logging.getLogger("distributed").setLevel(logging.ERROR)  # the nannies' notes on closing workers
    # numba's thread pool of a local worker: the tasks' own count, else the worker's share of the cores
    threads = max((task["threads"] or 0 for task in tasks), default=0) or local_threads(workers)
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        # each worker process starts numba with the tasks' thread count (its pool is made at import),
        # and ignores Ctrl-C, which this process handles: it closes the cluster after the caller's table
        with _workers_ignore_interrupts():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   env={"NUMBA_NUM_THREADS": str(threads)})
        client = Client(cluster)
    try:
        if echo:
            echo(f"dask dashboard: {client.dashboard_link}")
        futures = {client.submit(run_variant, task, key=f"{key_prefix}-{Path(task['directory']).name}-{task['digest']}-{k}",
                                 retries=RETRIES, pure=False): k for k, task in enumerate(tasks)}
        progress = _Progress(len(tasks), len(client.scheduler_info()["workers"]), echo)
        for future in as_completed(futures):
            k = futures[future]
            try:
                row = future.result()
            except Exception as err:  # the task itself failed (not the run: that is a result), e.g. a worker lost too often
                row = _row_of(tasks[k])
                row.update(status="failed", message=" ".join(f"{type(err).__name__}: {err}".split()), metrics={})
            rows[k] = row
            progress.finished(row, tasks[k]["label"])
            if on_row:
                on_row(k, row)
    except KeyboardInterrupt:
        if echo:
            echo("interrupted: the finished runs are kept; run again to go on")
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@contextlib.contextmanager
def _workers_ignore_interrupts():
    """SIGINT ignored while the worker processes start: they inherit it (Python then installs no
    KeyboardInterrupt handler of its own), so a Ctrl-C at the terminal, which reaches the whole
    process group, stops only this process's loop. They also inherit Dask's log level for them
    (errors only, unless the environment sets one): a cancelled task is not news."""
    os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "error")
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _Progress:
    """A line per finished task: done of all, running, failed, and an ETA from the mean so far."""

    def __init__(self, total, slots, echo):
        self.total, self.slots, self.echo = total, slots, echo
        self.start = time.perf_counter()
        self.done = self.failed = 0

    def finished(self, row, label):
        self.done += 1
        self.failed += row.get("status") != "ok"
        if not self.echo:
            return
        elapsed = time.perf_counter() - self.start
        left = self.total - self.done
        eta = elapsed / self.done * left
        self.echo(f"[{self.done}/{self.total}] {row['status']:6s} {label}  ({min(left, self.slots)} running, "
                  f"{self.failed} failed, ETA {eta:.0f} s)")


# ------------------------------------------------------------------ the table and plots


def table_rows(sweep, runs, rows):
    """One flat row per variant: its settings, status, wall time and metrics (None: not run)."""
    keys = [k for axis in sweep.axes for k in axis.keys]
    out = []
    for v in runs:
        row = rows.get(v.directory.name)
        flat = {"index": v.index, "repeat": v.repeat, **dict(v.settings)}
        flat["status"] = row["status"] if row else "not run"
        flat["message"] = row.get("message", "") if row else ""
        flat["wall_time"] = row.get("wall_time", math.nan) if row else math.nan
        for m in sweep.metrics:
            flat[m] = (row or {}).get("metrics", {}).get(m, math.nan)
        flat["directory"] = str(v.directory)
        out.append({k: flat[k] for k in ["index", "repeat", *keys, "status", "message", "wall_time", *sweep.metrics,
                                         "directory"] if k in flat})
    return out


def write_table(sweep, runs, rows):
    table = table_rows(sweep, runs, rows)
    with open(sweep.directory / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    _write_json(sweep.directory / "results.json", {"sweep": sweep.name, "source": sweep.source, "rows": table})
    try:
        write_plots(sweep, table)
    except ImportError:  # matplotlib is a dependency; a broken install loses only the pictures
        pass
    return table


def observed_order(spacings, values):
    """The observed order of convergence from the three finest of a resolution ladder with a
    constant ratio r: p = ln(|m1 - m2| / |m2 - m3|) / ln r (m3 the finest); None without one."""
    pairs = sorted((s, m) for s, m in zip(spacings, values) if math.isfinite(m))
    if len(pairs) < 3:
        return None
    (s3, m3), (s2, m2), (s1, m1) = pairs[:3]
    r1, r2 = s1 / s2, s2 / s3
    if not (r1 > 1.0 and abs(r1 / r2 - 1.0) < 1e-6) or m2 == m3 or m1 == m2:
        return None
    return math.log(abs(m1 - m2) / abs(m2 - m3)) / math.log(r1)


def write_plots(sweep, table):
    """Each metric against each numeric swept key (log-log with the observed order for the
    lattice spacing), and each metric against wall time, one series per value of the other keys."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = sweep.directory / "plots"
    folder.mkdir(exist_ok=True)
    ok = [r for r in table if r["status"] == "ok"]
    keys = [k for axis in sweep.axes for k in axis.keys]
    metrics = [m for m in sweep.metrics if m != "wall_time"]
    for m in metrics:
        for key in keys:
            if not all(isinstance(r[key], (int, float)) and not isinstance(r[key], bool) for r in ok) or not ok:
                continue
            others = [k for k in keys if k != key]
            fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=110)
            for group, members in _groups(ok, others).items():
                xs = [r[key] for r in members]
                ys = [r[m] for r in members]
                label = group or None
                if key == "lattice.spacing":
                    p = observed_order(xs, ys)
                    label = (label + ", " if label else "") + (f"observed order {p:.2f}" if p is not None else "")
                ax.plot(xs, ys, "o-", label=label or None)
            _save(plt, fig, ax, folder / f"{_file_name(m)}_vs_{_file_name(key)}.png", key, m, key == "lattice.spacing")
        fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=110)
        for group, members in _groups(ok, [k for k in keys if k != "lattice.spacing"]).items():
            ax.plot([r["wall_time"] for r in members], [r[m] for r in members], "o-", label=group or None)
        _save(plt, fig, ax, folder / f"{_file_name(m)}_vs_wall_time.png", "wall time (s)", m, True)


def _save(plt, fig, ax, path, xlabel, ylabel, log_x):
    if log_x:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _groups(rows, keys):
    groups = {}
    for r in rows:
        label = ", ".join(f"{k}={r[k]}" for k in keys)
        groups.setdefault(label, []).append(r)
    return groups


def _file_name(text):
    return "".join(c if c.isalnum() else "_" for c in text)

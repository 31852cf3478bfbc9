"""What the benchmark scripts share: the command line, the markdown table, the JSON record."""
import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def parser(doc, json_name=None, case=None, **numbers):
    """An argument parser with the script's docstring as its help; `case` and `json_name` add
    --case and --json with those defaults (the JSON under benchmarks/results/), each keyword
    of `numbers` a numeric option of that default (warm=0.45 gives --warm, a float)."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    if case is not None:
        ap.add_argument("--case", default=str(ROOT / case))
    for name, default in numbers.items():
        ap.add_argument(f"--{name}", type=type(default), default=default)
    if json_name is not None:
        ap.add_argument("--json", default=str(ROOT / "benchmarks/results" / f"{json_name}.json"))
    return ap


def runner_options(ap):
    """--workers and --scheduler: the runs of a benchmark on a Dask cluster (sphnb.sweep_runner)
    instead of one after another in this process (the default, for wall times of a quiet machine)."""
    ap.add_argument("--workers", type=int, default=0,
                    help="run on an embedded Dask cluster of this many worker processes (0: one after another here)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on the Dask cluster at ADDRESS")
    return ap


def run_tasks(tasks, args):
    """The rows of sphnb.sweep_runner's tasks, run as --workers and --scheduler say (on local
    workers, each run gets its share of the cores)."""
    from sphnb.sweep_runner import run_tasks as run

    return run(tasks, workers=args.workers, scheduler=args.scheduler, echo=print)


def run_record(row):
    """A benchmark's fields of a runner row: particles, steps, wall time, status (ok, or failed:
    why it stopped) and the run file. A stopped run is a result."""
    m = row.get("metrics", {})
    return {"n_particles": m.get("particles"), "steps": m.get("steps"), "wall_s": row.get("wall_time", float("nan")),
            "status": "ok" if row["status"] == "ok" else f"failed: {row['message']}", "run": row.get("run_path", "")}


def print_table(header, lines):
    """A markdown table: the header's cells, then one list of cells per line."""
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for cells in lines:
        print("| " + " | ".join(str(c) for c in cells) + " |")


def compare_successive(rows, key, difference):
    """rows[k][key] = difference(coarser, finer) for each run that finished after another that
    did (rows coarsest first)."""
    ok = [r for r in rows if r["status"] == "ok"]
    for coarse, fine in zip(ok, ok[1:]):
        fine[key] = difference(coarse, fine)


def write_json(path, content, indent=1):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(content, indent=indent, default=float))
    print(f"JSON: {path}")


def figure(figsize=(6.4, 4.2)):
    """(fig, ax) of a new matplotlib figure on the file-only backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=figsize)


def save_figure(fig, ax, path, xlabel, ylabel, dpi=110):
    """Label the axes, add the legend, write the figure to `path` and close it."""
    import matplotlib.pyplot as plt

    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)

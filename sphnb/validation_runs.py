"""The run-time-against-error driver of `sphnb validate`: every validation case (sphnb.validation)
at its resolutions and schemes, run through sphnb's runner (sphnb.sweep_runner), each run
yielding its error metrics and its wall time; the results as JSON, a Markdown table and a
log-log plot of error against wall time per case (and the dam-break fronts against the
experiment).
"""
import json
import math
from pathlib import Path

import numpy as np

from . import references as ref
from .validation import CASES, shipped_case


def validation_task(vcase, res, scheme, out_root, threads=None):
    """The runner's task (sphnb.sweep_runner) of one (case, resolution, scheme): its run goes to
    out_root/case/scheme/resolution, and it collects all of the case's metrics."""
    from .sweep_runner import make_task

    label, _, overrides = res
    overrides = list(overrides) + list(vcase.schemes[scheme])
    return make_task(shipped_case(vcase.config), overrides,
                     Path(out_root) / vcase.name / scheme.replace(" ", "_") / label,
                     metrics=("steps", "particles", "fluid_particles", f"validation:{vcase.name}"),
                     threads=threads, label=f"{vcase.name} {scheme} {label}")


def validation_record(vcase, res, scheme, row):
    """The validation record of one (case, resolution, scheme) from its runner row."""
    label, dx, _ = res
    metrics = row.get("metrics", {})
    prefix = f"validation:{vcase.name}."
    record = {"case": vcase.name, "scheme": scheme, "resolution": label, "dx": dx,
              "n_particles": metrics.get("particles", 0), "n_fluid": metrics.get("fluid_particles", 0),
              "wall_s": row.get("wall_time", math.nan), "steps": metrics.get("steps", 0),
              "status": "ok" if row["status"] == "ok" else f"failed: {row['message']}"}  # an unstable variant is a result
    record["metrics"] = {k[len(prefix):]: v for k, v in metrics.items() if k.startswith(prefix)}
    record["error"] = record["metrics"].get(vcase.primary, math.nan)
    return record


def run_one(vcase, res, scheme, out_root, threads=None):
    """Run one (case, resolution, scheme) in this process; return its record with metrics and wall time."""
    from .sweep_runner import run_tasks

    row, = run_tasks([validation_task(vcase, res, scheme, out_root, threads)], echo=None)
    return validation_record(vcase, res, scheme, row)


def convergence_order(records):
    """Least-squares slope of log(error) against log(dx) over the successful runs."""
    pts = [(r["dx"], r["error"]) for r in records if r["status"] == "ok" and r["error"] > 0 and math.isfinite(r["error"])]
    if len(pts) < 2:
        return math.nan
    dx, err = np.log(np.array(pts)).T
    return float(np.polyfit(dx, err, 1)[0])


def markdown_table(vcase, records):
    extra = list(vcase.extra)
    lines = [f"### {vcase.name}: {vcase.description}", "",
             f"| scheme | resolution | particles | steps | wall (s) | {vcase.primary} | " +
             "".join(f"{k} | " for k in extra) + "status |",
             "|---|---|---|---|---|---|" + "---|" * len(extra) + "---|"]
    for r in records:
        cells = "".join(f"{r['metrics'][k]:.4g} | " if k in r["metrics"] else " | " for k in extra)
        lines.append(f"| {r['scheme']} | {r['resolution']} | {r['n_particles']} | {r['steps']} | {r['wall_s']:.1f} | "
                     f"{r['error']:.4g} | {cells}{r['status'].split(':')[0]} |")
    orders = {s: convergence_order([r for r in records if r["scheme"] == s]) for s in vcase.schemes}
    lines += ["", "Observed convergence order (slope of log error against log dx): " +
              ", ".join(f"{s} {o:.2f}" for s, o in orders.items()) + "."]
    if math.isfinite(vcase.target):
        lines.append(f"Target: {vcase.primary} < {vcase.target:g}.")
    return "\n".join(lines) + "\n", orders


def plot_error_against_time(vcase, records, png):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.0), dpi=120)
    for scheme in vcase.schemes:
        rs = [r for r in records if r["scheme"] == scheme and r["status"] == "ok" and r["error"] > 0
              and math.isfinite(r["error"])]
        if rs:
            ax.loglog([r["wall_s"] for r in rs], [r["error"] for r in rs], "o-", label=scheme)
            for r in rs:
                ax.annotate(r["resolution"], (r["wall_s"], r["error"]), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
    if math.isfinite(vcase.target):
        ax.axhline(vcase.target, color="grey", ls="--", lw=0.8, label="target")
    from matplotlib.ticker import NullFormatter

    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel(vcase.primary)
    ax.set_title(f"{vcase.name}: error against run time")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)


def plot_dam_break_front(records, png):
    """Surge front x/a against t sqrt(2g/a): every successful dam-break run, with the
    Martin & Moyce (1952) points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rs = [r for r in records if r["case"] == "dam_break" and r["status"] == "ok" and "front_T" in r["metrics"]]
    if not rs:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 4.0), dpi=120)
    styles = {"riemann-limited": "-", "riemann": ":", "classic": "--"}
    for r in rs:
        m = r["metrics"]
        ax.plot(m["front_T"], m["front_Z"], styles.get(r["scheme"], "-"), lw=1,
                label=f"{r['scheme']}, {r['resolution']}")
    ax.plot(ref.MARTIN_MOYCE_FRONT_T, ref.MARTIN_MOYCE_FRONT_Z, "ko", ms=4, label="Martin & Moyce (1952)")
    ax.set_xlim(0, 3.5)
    ax.set_ylim(1, 5)
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("front x/a")
    ax.set_title("dam break: surge front against the experiment")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return png


def replot(json_path):
    """Redraw the per-case plots next to a validation.json without running anything."""
    json_path = Path(json_path)
    records = json.loads(json_path.read_text())["records"]
    for name in sorted({r["case"] for r in records}):
        plot_error_against_time(CASES[name], [r for r in records if r["case"] == name],
                                json_path.parent / f"{name}.png")
    plot_dam_break_front(records, json_path.parent / "dam_break_front.png")


def validate(names, out_root, level="full", log=print, workers=0, scheduler=None, threads=None, schemes=None):
    """Run the named cases (under each of their schemes, or only those of theirs named in
    `schemes`) and update the report in <out_root> (validation.json, validation.md, one PNG per
    case). Records of cases not run this time are kept from an existing validation.json, so
    re-running one case refreshes only its part. The runs go through sphnb.sweep_runner: one
    after another here (workers = 0), or on a Dask cluster of `workers` local processes or at
    `scheduler`."""
    from .sweep_runner import run_tasks

    out_root = Path(out_root)
    out_root.mkdir(parents=True, exist_ok=True)
    plan = []  # (validation case, resolution, scheme) of each run
    for name in names:
        vcase = CASES[name]
        resolutions = vcase.resolutions[:1] if level == "quick" else vcase.resolutions
        plan += [(vcase, res, scheme) for scheme in vcase.schemes if not schemes or scheme in schemes
                 for res in resolutions]
    tasks = [validation_task(vcase, res, scheme, out_root / "runs", threads) for vcase, res, scheme in plan]
    new_records = [None] * len(plan)

    def logged(k, row):
        vcase, res, scheme = plan[k]
        r = new_records[k] = validation_record(vcase, res, scheme, row)
        log(f"{vcase.name:20s} {scheme:20s} {r['resolution']:10s} {r['wall_s']:7.1f} s  "
            f"{vcase.primary} = {r['error']:.4g}  {r['status'].split(':')[0]}")

    run_tasks(tasks, workers=workers, scheduler=scheduler, echo=None, on_row=logged, key_prefix="sphnb-validate")
    kept = []
    report = out_root / "validation.json"
    if report.exists():
        try:
            kept = [r for r in json.loads(report.read_text())["records"] if r.get("case") not in names]
        except (ValueError, KeyError, TypeError):
            log(f"{report}: not a validation report; it is replaced")
    return write_report(out_root, kept + new_records)


def write_report(out_root, records):
    """Write validation.json, validation.md and the per-case PNGs for `records`, cases
    in the order of CASES; returns (records, orders)."""
    out_root = Path(out_root)
    md, orders, ordered = ["# sphnb validation: error against run time", ""], {}, []
    for name, vcase in CASES.items():
        rs = [r for r in records if r["case"] == name]
        if not rs:
            continue
        table, orders[name] = markdown_table(vcase, rs)
        md.append(table)
        png = out_root / f"{name}.png"
        plot_error_against_time(vcase, rs, png)
        md.append(f"![{name}]({png.name})\n")
        ordered += rs
    if plot_dam_break_front(ordered, out_root / "dam_break_front.png"):
        md.append("![dam break front](dam_break_front.png)\n")
    (out_root / "validation.json").write_text(json.dumps({"records": ordered, "orders": orders}, indent=1,
                                                         default=float))
    (out_root / "validation.md").write_text("\n".join(md))
    return ordered, orders

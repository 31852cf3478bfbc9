"""The Martin & Moyce dam break (configs/validation/dam_break.toml) at a/dx = 20, 40, 80 and 160.

    python benchmarks/dam_break_convergence.py [--ratios 20,40,80,160] [--out runs/dam_break_convergence]
                                               [--set KEY=VALUE ...] [--runs RUN.h5,RUN.h5,...]
                                               [--workers N | --scheduler ADDRESS]

Runs the case with the default scheme (or the given overrides) to T = t sqrt(2g/a) = 4 at each
resolution, or, with --runs, reads run files made earlier (coarsest first). For each it reports
the front's RMS error against the experiment up to T = 3 relative to the data range, the
delay of the simulated front that fits the data best and the RMS left after it (the gate:
the experiment's column was not released instantly), the residual column height, the
smallest distance between two fluid particles over every frame, and the RMS difference of
the front to the next coarser resolution (on the experiment's T points up to 3, relative to
the data range), which must shrink for the front to converge. Prints a table, writes JSON. The runs go
through sphnb's sweep runner: one after another here, or with --workers on a local Dask cluster.
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from common import compare_successive, parser, print_table, run_record, run_tasks, runner_options, write_json  # noqa: E402
from sphnb.case import load_case, parse_case  # noqa: E402
from sphnb.output import read_run_attrs  # noqa: E402
from sphnb.sweep_runner import make_task  # noqa: E402
from sphnb.validation import dam_break_metrics, front_difference  # noqa: E402

A = 0.25  # the column width of the validation case (m)


def main():
    ap = parser(__doc__)
    ap.add_argument("--ratios", default="20,40,80,160")
    ap.add_argument("--out", default="runs/dam_break_convergence")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--runs", default=None, help="analyse these run files (coarsest first) instead of running")
    ap.add_argument("--json", default=None, help="default OUT/dam_break_convergence.json")
    runner_options(ap)
    a = ap.parse_args()
    out = Path(a.out)
    rows = []
    if a.runs:
        for path in a.runs.split(","):
            case = parse_case(read_run_attrs(path)["case_toml"], source=path)
            rows.append({"a_over_dx": round(A / case.nearest_spacing), "run": path, "status": "ok", "steps": None,
                         "wall_s": None, **dam_break_metrics(path, case)})
    else:
        ratios = [int(r) for r in a.ratios.split(",")]
        config = ROOT / "configs/validation/dam_break.toml"
        overrides = {ratio: [f"lattice.spacing={A / ratio:.9g}"] + list(a.set) for ratio in ratios}
        cases = {ratio: load_case(config, overrides=overrides[ratio]) for ratio in ratios}
        found = run_tasks([make_task(config, overrides[ratio], out / f"a_dx={ratio}", metrics=("steps",),
                                     case=cases[ratio], label=f"a/dx={ratio}") for ratio in ratios], a)
        for ratio, found_row in zip(ratios, found):  # a failed resolution is a result
            record = run_record(found_row)
            row = {"a_over_dx": ratio, "run": record["run"], "status": record["status"], "steps": record["steps"],
                   "wall_s": record["wall_s"]}
            if row["status"] == "ok":
                row.update(dam_break_metrics(row["run"], cases[ratio]))
            rows.append(row)
    # the RMS difference of the fronts over the data's range
    compare_successive(rows, "front_difference_to_coarser", lambda coarse, fine: front_difference(coarse, fine)[0])
    print_table(["a/dx", "front RMS / range", "bias (x/a)", "best delay (T)", "RMS / range after it",
                 "column RMS (h/2a)", "min gap / dx", "front difference to the coarser / range", "steps", "wall (s)"],
                [table_line(r) for r in rows])
    write_json(a.json or out / "dam_break_convergence.json", rows)


def table_line(r):
    if r["status"] != "ok":
        return [r["a_over_dx"], r["status"][:100]]
    diff = r.get("front_difference_to_coarser")
    return [r["a_over_dx"], f"{100 * r['front_rms_relative']:.1f} %", f"{r['front_mean_bias']:+.3f}",
            f"{r['front_best_delay_T']:.3f}", f"{100 * r['front_rms_relative_delayed']:.2f} %", f"{r['height_rms']:.4f}",
            f"{r['min_gap_over_dx']:.2f}", "" if diff is None else f"{100 * diff:.2f} %",
            "" if r["steps"] is None else r["steps"], "" if r["wall_s"] is None else f"{r['wall_s']:.0f}"]


if __name__ == "__main__":
    main()

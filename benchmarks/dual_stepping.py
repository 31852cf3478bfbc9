"""Single against dual-criteria stepping on the paper's splash: wall time against the splash's metrics.

    python benchmarks/dual_stepping.py [--spacing 0.02] [--cfls 0.15,0.25] [--rounds 2] [--out runs/dual_stepping]
                                       [--set KEY=VALUE ...]

Runs the case (configs/splash.toml; h scaled with the spacing and a frame every 0.01 s, as in
benchmarks/splash_convergence.py) with `time.stepping = "single"` and with `"dual"` at each
advective CFL of --cfls, the variants interleaved round by round on warm code. For each it
reports the steps, the advective steps and sub-steps per advective step, the wall time of every
round and the time inside the compiled loop (the run's wall time less its 351 frames and its
checkpoints), and the splash's metrics (splash_convergence.analyse): the deepest crater, the early
crater speed, the central jet, the smallest gap between fluid particles over the run, the
largest area drift, with the change of crater and jet against single stepping. It prints a
table and writes JSON (benchmarks/results/dual_stepping.json by default).
"""
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import parser, print_table, write_json  # noqa: E402
from splash_convergence import analyse, overrides_for  # noqa: E402

from sphnb.case import load_case  # noqa: E402
from sphnb.sweep_runner import make_task, run_tasks  # noqa: E402


def variants(cfls):
    out = {"single": ['time.stepping="single"']}
    for c in cfls:
        out[f"dual {c:g}"] = ['time.stepping="dual"', f"time.advective_cfl={c}"]
    return out


def main():
    ap = parser(__doc__, json_name="dual_stepping", case="configs/splash.toml", spacing=0.02, rounds=2)
    ap.add_argument("--cfls", default="0.15,0.25")
    ap.add_argument("--out", default="runs/dual_stepping")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a case override for every run")
    a = ap.parse_args()
    runs = variants([float(c) for c in a.cfls.split(",")])
    rows = {label: {"variant": label, "wall_s": [], "loop_s": []} for label in runs}
    for r in range(a.rounds):
        for label, sets in runs.items():
            overrides = overrides_for(a.spacing, list(a.set) + sets)
            case = load_case(a.case, overrides=overrides)
            # one run at a time, the variants interleaved: the rounds see the same machine
            found, = run_tasks([make_task(a.case, overrides, Path(a.out) / label.replace(" ", "_"), case=case,
                                          metrics=("steps", "advective_steps", "loop_time"), warm_up=r == 0)],
                               echo=None)
            m = found["metrics"]
            row = rows[label]
            row["wall_s"].append(found["wall_time"])
            row["loop_s"].append(m.get("loop_time", math.nan))
            row.update(steps=m.get("steps"), advective_steps=m.get("advective_steps"),
                       status="ok" if found["status"] == "ok" else f"failed: {found['message']}")
            if found["status"] == "ok" and r == 0:
                row.update({k: v for k, v in analyse(found["run_path"], case).items() if not isinstance(v, list)})
            print(json.dumps({k: v for k, v in row.items()}, default=float), flush=True)
    single = rows["single"]
    lines = []
    for row in rows.values():
        cells = [row["variant"], row["steps"], row["advective_steps"], f"{row['steps'] / max(row['advective_steps'], 1):.2f}",
                 ", ".join(f"{w:.1f}" for w in row["wall_s"]), ", ".join(f"{w:.1f}" for w in row["loop_s"]),
                 f"{min(single['loop_s']) / min(row['loop_s']):.2f}"]
        if row["status"] != "ok":
            lines.append(cells + [row["status"][:80]])
            continue
        if "crater_depth_max" in single:
            row["crater_change"] = row["crater_depth_max"] / single["crater_depth_max"] - 1.0
            row["jet_change"] = row["jet_height"] / single["jet_height"] - 1.0
        lines.append(cells + [f"{row['crater_depth_max']:.5f}", f"{100 * row.get('crater_change', 0.0):+.2f} %",
                              f"{row['crater_speed_over_half_impact']:.4f}", f"{row['jet_height']:.4f}",
                              f"{100 * row.get('jet_change', 0.0):+.2f} %", f"{row['min_gap_over_dx']:.3f}",
                              f"{100 * row['area_drift_max']:.3f} %"])
    print()
    print_table(["stepping", "steps", "advective steps", "sub-steps each", "wall (s), by round", "in the loop (s)",
                 "loop speed-up (best)",
                 "deepest crater (m)", "against single", "crater speed / (U/2)", "jet (m)", "against single",
                 "min gap / dx", "area drift"], lines)
    write_json(a.json, {"case": a.case, "spacing": a.spacing, "rounds": a.rounds, "settings": a.set,
                        "rows": list(rows.values())})


if __name__ == "__main__":
    main()

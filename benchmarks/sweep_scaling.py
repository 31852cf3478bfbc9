"""A 6-run sweep on a local Dask cluster of 2 one-thread workers against the same runs one after another on 1 thread.

    python benchmarks/sweep_scaling.py [--end 0.5] [--rounds 2] [--out runs/sweep_scaling]

The runs: the coarse splash (dx = 0.04 m, h = 1.84 nearest spacings) to --end s at six values
of the artificial viscosity alpha. Each round runs them one after another in this process on
one numba thread (sphnb.sweep_runner.run_variant, as a worker would), then as `sphnb sweep`
does, on an embedded cluster of 2 workers (each start of the cluster counted); both on cached
code (a first run of no length compiles it). Prints a table and writes JSON
(benchmarks/results/sweep_scaling.json): the wall time of each, and their ratio.
"""
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import parser, print_table, write_json  # noqa: E402

from sphnb.sweep import load_sweep, variants  # noqa: E402
from sphnb.sweep_runner import run_sweep, run_variant, task_of  # noqa: E402

ALPHAS = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]


def sweep_text(directory, end):
    return f"""[sweep]
name = "sweep_scaling"
case = "splash"
set = ["lattice.spacing=0.04", "smoothing.ratio=1.84", "time.end={end}", "output.times=[]", "output.interval=0.1"]
metrics = ["steps", "wall_time", "loop_time"]
directory = "{directory}"

[[axis]]
key = "physics.alpha"
values = {ALPHAS}
"""


def main():
    ap = parser(__doc__, json_name="sweep_scaling", end=0.5, rounds=2)
    ap.add_argument("--out", default="runs/sweep_scaling")
    a = ap.parse_args()
    out = Path(a.out)
    rows = []
    for r in range(a.rounds):
        timings = {}
        for mode in ("one after another", "2 workers"):
            directory = out / f"{mode.replace(' ', '_')}_{r}"
            shutil.rmtree(directory, ignore_errors=True)
            directory.mkdir(parents=True)
            path = directory.with_suffix(".toml")
            path.write_text(sweep_text(directory, a.end))
            sweep = load_sweep(path)
            t0 = time.perf_counter()
            if mode == "one after another":
                import numba

                numba.set_num_threads(1)
                results = [run_variant(task_of(sweep, v)) for v in variants(sweep)]
            else:
                results = run_sweep(sweep, workers=2, echo=lambda line: None)
            timings[mode] = time.perf_counter() - t0
            assert all(res["status"] == "ok" for res in results), [res["message"] for res in results]
            timings[f"{mode} steps"] = sum(res["metrics"]["steps"] for res in results)
        timings["ratio"] = timings["2 workers"] / timings["one after another"]
        rows.append(timings)
        print(timings, flush=True)
    print_table(["round", "one after another, 1 thread (s)", "2 workers, 1 thread each (s)", "ratio", "steps in all"],
                [[k + 1, f"{t['one after another']:.1f}", f"{t['2 workers']:.1f}", f"{t['ratio']:.3f}",
                  t["2 workers steps"]] for k, t in enumerate(rows)])
    write_json(a.json, {"runs": len(ALPHAS), "end": a.end, "rounds": rows})


if __name__ == "__main__":
    main()

"""The Martin & Moyce dam break in 3-D against the same column in 2-D.

    python benchmarks/dam_break_3d.py [--spacing 0.0125] [--out runs/dam_break_3d]
                                      [--slab RUN.h5] [--column RUN.h5] [--threads N]

Three runs at one lattice spacing (the square and cubic lattices, h = 1.3 dx, the default
scheme), each to T = t sqrt(2g/a) = 3 or beyond:
- the 2-D column, configs/validation/dam_break.toml;
- the slab, configs/validation/dam_break_slab3d.toml: the same column extruded across a channel
  periodic in y, 0.2 m deep, which must reproduce the
  2-D front: the target is an RMS difference of x/a within 1 % of Martin & Moyce's data
  range (the front is compared at the experiment's times up to T = 3);
- the fully 3-D square column, configs/validation/dam_break_column3d.toml (a x a x 2a in the
  corner of a 1 m x 1 m box), which spreads along x and y: its front along x is reported against
  the 2-D one.
`--slab` and `--column` reuse run files already written (e.g. by `sphnb validate`) instead of
running them again. Prints a table and writes OUT/dam_break_3d.json.
"""
import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphnb import references as ref  # noqa: E402
from sphnb.case import load_case  # noqa: E402
from sphnb.output import list_frames, read_frame  # noqa: E402
from sphnb.sweep_runner import make_task, run_tasks  # noqa: E402
from sphnb.validation import dam_break_metrics, front_difference  # noqa: E402

CASES = (("2-D column", "validation/dam_break.toml"), ("3-D slab, periodic across", "validation/dam_break_slab3d.toml"),
         ("3-D square column", "validation/dam_break_column3d.toml"))


def case_at(config, spacing):
    return load_case(ROOT / "configs" / config, overrides=[f"lattice.spacing={spacing}"])


def run_case(config, spacing, case, out):
    """Run a case through sphnb's runner: (run file, wall time, particles, steps)."""
    row, = run_tasks([make_task(ROOT / "configs" / config, [f"lattice.spacing={spacing}"], out,
                                metrics=("steps", "particles"), case=case, warm_up=False)], echo=None)
    if row["status"] != "ok":
        raise SystemExit(f"{case.name}: {row['message']}")
    return Path(row["run_path"]), row["wall_time"], row["metrics"]["particles"], row["metrics"]["steps"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spacing", type=float, default=0.0125)
    ap.add_argument("--out", default="runs/dam_break_3d")
    ap.add_argument("--slab", help="an existing run file of the slab at this spacing")
    ap.add_argument("--column", help="an existing run file of the square column at this spacing")
    ap.add_argument("--threads", type=int)
    a = ap.parse_args()
    if a.threads:
        import numba
        numba.set_num_threads(a.threads)
    given = {CASES[1][1]: a.slab, CASES[2][1]: a.column}
    rows = []
    for label, config in CASES:
        case = case_at(config, a.spacing)
        if given.get(config):
            path = Path(given[config])
            frames = list_frames(path)
            wall, n, steps = math.nan, len(read_frame(path, 0)["x"]), frames[-1][2]
        else:
            path, wall, n, steps = run_case(config, a.spacing, case, Path(a.out) / Path(config).stem)
        m = dam_break_metrics(path, case)
        rows.append({"case": label, "config": config, "run": str(path), "particles": n, "steps": steps,
                     "wall_s": wall, **m})
        print(f"  {label}: front RMS against Martin & Moyce {100 * m['front_rms_relative']:.2f} % of the range",
              file=sys.stderr)
    two_d = rows[0]
    for r in rows[1:]:
        r["front_rms_to_2d_relative"], r["front_max_difference_to_2d"] = front_difference(two_d, r)
    print(f"Martin & Moyce column, a = 0.25 m, lattice spacing {a.spacing:g} m (a / dx = {0.25 / a.spacing:.0f})")
    print()
    print("| case | particles | steps | wall (s) | front RMS vs data / range | front RMS vs 2-D / range |"
          " largest front difference vs 2-D (x/a) | x/a at T = 1 / 2 / 3 |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        at = [np.interp(T, r["front_T"], r["front_Z"]) for T in (1.0, 2.0, 3.0)]
        vs = (f"{100 * r['front_rms_to_2d_relative']:.2f} % | {r['front_max_difference_to_2d']:.3f}"
              if "front_rms_to_2d_relative" in r else "- | -")
        print(f"| {r['case']} | {r['particles'] or '-'} | {r['steps'] or '-'} | "
              f"{'-' if math.isnan(r['wall_s']) else format(r['wall_s'], '.0f')} | "
              f"{100 * r['front_rms_relative']:.2f} % | {vs} | " + " / ".join(f"{z:.2f}" for z in at) + " |")
    print("| Martin & Moyce | | | | | | | " + " / ".join(
        f"{np.interp(T, ref.MARTIN_MOYCE_FRONT_T, ref.MARTIN_MOYCE_FRONT_Z):.2f}" for T in (1.0, 2.0, 3.0)) + " |")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "dam_break_3d.json").write_text(json.dumps({"spacing": a.spacing, "rows": rows}, indent=2))
    print(f"JSON: {out / 'dam_break_3d.json'}")


if __name__ == "__main__":
    main()

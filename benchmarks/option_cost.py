"""What each free-surface option costs per step: whole steps of one case with the option on and off.

    python benchmarks/option_cost.py [--case configs/splash.toml] [--rounds 8] [--steps 40] [--warm 0.45]
                                     [--variants 0,1,2]

Every variant is warmed to the same simulated time, then the variants take turns advancing
`--steps` steps, `--rounds` times over, so that a slow spell of the shared machine lands on all
of them; the table gives each variant's best and median milliseconds per step and the ratio of
its best to the first row's. Writes JSON (default benchmarks/results/option_cost.json).
"""
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from common import parser, print_table, write_json  # noqa: E402

from sphnb.case import load_case  # noqa: E402
from sphnb.solver import Simulation  # noqa: E402

VARIANTS = [
    ("defaults (Verlet, free slip, kernel correction, declumping)", []),
    ("predictor-corrector", ["time.integrator=predictor-corrector", "time.cfl=0.3"]),
    ("no declumping", ["physics.declumping=0"]),
    ("no kernel correction", ["physics.kernel_correction=false"]),
    ("no-slip walls", ["tank.free_slip=false"]),
    ("neither (the default before them)", ["physics.kernel_correction=false", "tank.free_slip=false"]),
    ("+ density diffusion 0.1", ["physics.density_diffusion=0.1"]),
    ("+ shifting 4", ["physics.shifting=4"]),
]


def main():
    ap = parser(__doc__, "option_cost", case="configs/splash.toml", rounds=8, steps=40, warm=0.45)
    ap.add_argument("--variants", default=None, help="rows of the variant list to time (default all; 0 first)")
    a = ap.parse_args()
    variants = VARIANTS if a.variants is None else [VARIANTS[int(k)] for k in a.variants.split(",")]
    tmp = tempfile.TemporaryDirectory()
    sims = []
    for k, (label, overrides) in enumerate(variants):
        sim = Simulation.from_case(load_case(a.case, overrides=overrides), out_dir=Path(tmp.name) / str(k))
        sim.initialise()
        sim.advance(a.warm, 10 ** 7)
        sims.append((label, sim))
    times = {label: [] for label, _ in sims}
    for _ in range(a.rounds):
        for label, sim in sims:
            t0 = time.perf_counter()
            sim.advance(1e9, a.steps)
            times[label].append(1e3 * (time.perf_counter() - t0) / a.steps)
    base = min(times[variants[0][0]])
    rows = []
    print(f"{Path(a.case).name}, {sims[0][1].state.n} particles, {a.rounds} rounds of {a.steps} steps")
    for label, _ in sims:
        best, med = min(times[label]), float(np.median(times[label]))
        rows.append({"variant": label, "best_ms": best, "median_ms": med, "ratio": best / base, "all_ms": times[label]})
    print_table(["variant", "best ms/step", "median ms/step", "best / defaults"],
                [[r["variant"], f"{r['best_ms']:.2f}", f"{r['median_ms']:.2f}", f"{r['ratio']:.3f}"] for r in rows])
    write_json(a.json, {"case": a.case, "rounds": a.rounds, "steps": a.steps, "rows": rows})


if __name__ == "__main__":
    main()

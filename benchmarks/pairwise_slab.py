"""The pairwise model's mechanical surface tension, and its clumping, against its strength and range.

    python benchmarks/pairwise_slab.py [--out runs/pairwise_slab] [--jobs 2] [--json FILE] [--plot FILE.png]
                                       [--droplets-only]

Slab rows: the validation case `flat_slab` (a flat slab 0.2 m thick across a periodic tank, at
rest, c0 = 16 m/s, mu = 0.2 Pa s, to 2 s) at dx = 0.01 m for pair ranges R = h, 1.5h and 2h and
a nominal sigma (which sets the lattice-calibrated strength s) from 0.01 to 16 N/m: the slab's
surface tension from the virial route, its pair and pressure shares, at the start and averaged
over the second half (sphnb.validation.slab_tension_metrics), in N/m. A calibration on the
relaxed slab's stress would need, for each sigma, the strength at which that tension equals it.

Droplet rows: a free droplet (R = 0.1 m, spacing 0.01 m, sigma = 1 N/m, c0 = 10 m/s, no
viscosity, at rest, to 1 s) for each lattice, h and range (the staggered lattice at h = 1.84
nearest spacings is the paper's splash): the pairs' rest distance R/3 and the smallest gap over the
frames in nearest-neighbour spacings, and the largest kinetic energy over sigma times the perimeter.
Prints the tables and writes JSON (one thread per run, --jobs at a time on a local Dask cluster
through sphnb's sweep runner); --droplets-only runs
the droplet rows and keeps the slab rows of the JSON record.
"""
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import figure, parser, print_table, save_figure, write_json  # noqa: E402

SIGMAS = (0.01, 0.0625, 0.25, 1.0, 4.0, 16.0)
RANGES = (1.0, 1.5, 2.0)
# (lattice, h / nearest spacing, R / h); the staggered lattice at h = 1.84 nearest spacings is the paper's splash
DROPLETS = [("square", 1.5, 1.0), ("square", 1.3, 1.0), ("staggered", 1.84, 1.0), ("square", 1.5, 1.5),
            ("square", 1.3, 2.0), ("square", 1.5, 1.75), ("square", 1.5, 2.0), ("staggered", 1.84, 2.0)]
FREE_DROPLET = ["physics.surface_tension_model=pairwise", "physics.surface_tension=1", "physics.c0=10",
                "physics.viscosity=0", "time.end=1.0", "lattice.spacing=0.01", "output.interval=0.05",
                "droplet.0.velocity_gradient=[[0.0, 0.0], [0.0, 0.0]]"]


def slab_task(sigma, r_range, spacing, out):
    """The validation case flat_slab at one strength, range and spacing: (its resolution, scheme, task)."""
    from sphnb import validation as V
    from sphnb import validation_runs as R

    label = f"sigma={sigma:g} R={r_range:g}h dx={spacing:g}"
    res = (label.replace(" ", "_"), spacing, [f"lattice.spacing={spacing}", f"physics.surface_tension={sigma}"])
    scheme = f"pairwise, range {r_range:g}h"  # the scheme sets the range
    return res, scheme, R.validation_task(V.CASES["flat_slab"], res, scheme, out, threads=1)


def slab_row(sigma, r_range, spacing, res, scheme, found):
    from sphnb import validation as V
    from sphnb import validation_runs as R

    record = R.validation_record(V.CASES["flat_slab"], res, scheme, found)
    m = record["metrics"]
    row = {"sigma": sigma, "range_h": r_range, "dx": spacing, "status": record["status"], "wall_s": record["wall_s"]}
    for key in ("tension", "pair_share", "pressure_share", "tension_start"):
        row[key] = m.get(key, math.nan) * sigma  # N/m
    return row


def droplet_case(kind, ratio, r_range):
    from sphnb import validation as V

    overrides = FREE_DROPLET + [f"lattice.kind={kind}", f"smoothing.ratio={ratio}",
                                f"physics.surface_tension_range={r_range}"]
    return V.shipped_case("validation/oscillating_droplet.toml"), overrides


def droplet_row(kind, ratio, r_range, found):
    import numpy as np

    from sphnb import validation as V
    from sphnb.case import load_case
    from sphnb.diagnostics import nearest_distance

    path, overrides = droplet_case(kind, ratio, r_range)
    case = load_case(path, overrides=overrides)
    nearest = case.nearest_spacing
    gaps, kinetic = [], []
    for t, f in V.frames(found["run_path"]):
        fluid = f["kind"] == 0
        gaps.append(float(np.min(nearest_distance(f["x"][fluid]))) / nearest)
        kinetic.append(float(f["attrs"]["kinetic_energy"]))
    perimeter = 2.0 * math.pi * case.droplets[0].radius
    return {"lattice": kind, "h_over_spacing": ratio, "range_h": r_range,
            "rest_over_nearest": r_range * case.h / 3.0 / nearest,
            "status": "ok" if found["status"] == "ok" else found["message"],
            "min_gap_over_nearest": min(gaps),
            "kinetic_max_over_sigma_L": max(kinetic) / (case.physics.surface_tension * perimeter)}


def plot(rows, path):
    fig, ax = figure()
    for r_range in RANGES:
        pts = sorted((r["sigma"], r["tension"]) for r in rows if r["range_h"] == r_range and r["dx"] == 0.01)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=f"R = {r_range:g} h")
    ax.plot(SIGMAS, SIGMAS, "k--", lw=0.8, label="tension = nominal sigma")
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=0.01)
    save_figure(fig, ax, path, "nominal sigma of the lattice calibration (N/m)", "relaxed slab's tension (N/m)")


def main():
    ap = parser(__doc__, json_name="pairwise_slab", jobs=2)
    ap.add_argument("--out", default="runs/pairwise_slab")
    ap.add_argument("--plot", default=str(ROOT / "docs/figures/pairwise_slab.png"))
    ap.add_argument("--droplets-only", action="store_true")
    args = ap.parse_args()
    from sphnb.sweep_runner import make_task, run_tasks

    slab_jobs = [(s, r, 0.01) for r in RANGES for s in SIGMAS] + [(1.0, 2.0, 0.005)]
    slab_plan = [] if args.droplets_only else [slab_task(*job, args.out) for job in slab_jobs]
    droplet_tasks = [make_task(*droplet_case(kind, ratio, r), Path(args.out) / "droplet" / f"{kind}_h{ratio:g}_R{r:g}",
                               metrics=("steps", "t_end"), threads=1) for kind, ratio, r in DROPLETS]
    # every run on one thread, --jobs at a time, on sphnb's runner (a local Dask cluster)
    found = run_tasks([task for _, _, task in slab_plan] + droplet_tasks, workers=args.jobs, echo=print)
    if args.droplets_only:
        slabs = json.loads(Path(args.json).read_text())["slab"]
    else:
        slabs = [slab_row(*job, res, scheme, row) for job, (res, scheme, _), row in zip(slab_jobs, slab_plan, found)]
    droplets = [droplet_row(kind, ratio, r, row) for (kind, ratio, r), row in zip(DROPLETS, found[len(slab_plan):])]
    print_table(["R / h", "dx (m)", "nominal sigma (N/m)", "tension at start", "relaxed tension", "pair share",
                 "pressure share", "wall (s)", "status"],
                [[f"{r['range_h']:g}", f"{r['dx']:g}", f"{r['sigma']:g}", f"{r['tension_start']:.4g}",
                  f"{r['tension']:.4g}", f"{r['pair_share']:.4g}", f"{r['pressure_share']:.4g}", f"{r['wall_s']:.1f}",
                  r["status"]] for r in slabs])
    print()
    print_table(["lattice", "h / nearest spacing", "R / h", "rest R/3 (nearest spacings)", "smallest gap (nearest spacings)",
                 "largest KE / (sigma L)", "status"],
                [[r["lattice"], f"{r['h_over_spacing']:g}", f"{r['range_h']:g}", f"{r['rest_over_nearest']:.3f}",
                  f"{r['min_gap_over_nearest']:.3f}", f"{r['kinetic_max_over_sigma_L']:.4g}", r["status"]]
                 for r in droplets])
    write_json(args.json, {"slab": slabs, "droplet": droplets})
    plot(slabs, args.plot)


if __name__ == "__main__":
    main()

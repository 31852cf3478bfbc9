"""The capillary-scale splash (configs/capillary_splash.toml): a 2 mm water drop hitting a deep
pool at 1.5 m/s (We 62, Fr 115), where surface tension shapes the crater and the jet.

    python benchmarks/capillary_splash.py [--spacings 0.0001,0.00007] [--sigmas 0,0.0728,0.1456]
                                          [--out runs/capillary_splash] [--set KEY=VALUE ...] [--reuse]
                                          [--workers N | --scheduler ADDRESS]

Every sigma runs at the first (coarsest) spacing, and the case's own sigma at every spacing
(h = 1.84 x the staggered lattice's nearest-neighbour distance, as in the case file). From the
`impact` gauge (the free-surface height on the drop's axis) each run reports the crater depth
below the undisturbed level against time, its deepest point and when, the jet that follows
(the highest the axis surface rises above the level, and when), the early crater speed (the
drop's lowest particle 0.1 to 0.9 D/U after contact) against U/2, the smallest particle gap
and the largest drift of the fluid area. A run the energy monitor stops is reported with the
time it reached. It prints a table, writes JSON with the curves to OUT/capillary_splash.json
and plots the crater-depth curves to OUT/capillary_splash_crater.png. The runs go through sphnb's
sweep runner: one after another here, or with --workers on a local Dask cluster.
"""
import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import figure, run_record, run_tasks, runner_options, save_figure  # noqa: E402
from splash_convergence import analyse, rms_between  # noqa: E402

from sphnb.case import load_case  # noqa: E402
from sphnb.sweep_runner import make_task  # noqa: E402

CONFIG = ROOT / "configs" / "capillary_splash.toml"


def overrides_for(spacing, sigma, settings):
    nearest = spacing / math.sqrt(2.0)  # the staggered lattice
    return [f"lattice.spacing={spacing}", f"smoothing.h={1.84 * nearest:.9g}",
            f"physics.surface_tension={sigma}"] + list(settings)


def plot(rows, path):
    fig, ax = figure((6.4, 4.0))
    for r in rows:
        if "t" not in r:
            continue
        t_ms = [1e3 * (t - r["t_contact"]) for t in r["t"]]
        ax.plot(t_ms, [1e3 * d for d in r["crater_depth"]],
                label=f"sigma = {r['sigma']:g} N/m, dx = {1e3 * r['spacing'] / math.sqrt(2):.3g} mm")
    ax.axhline(0.0, color="0.6", lw=0.8)
    save_figure(fig, ax, path, "t - t_contact (ms)", "crater depth on the axis (mm; < 0: jet)", dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spacings", default="0.0001,0.00007")
    ap.add_argument("--sigmas", default="0,0.0728,0.1456")
    ap.add_argument("--out", default="runs/capillary_splash")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a case override for every run")
    ap.add_argument("--reuse", action="store_true",
                    help="keep the runs already finished in OUT (the same case and sphnb version) instead of running "
                         "them again, and resume interrupted ones")
    runner_options(ap)
    a = ap.parse_args()
    out = Path(a.out)
    spacings = [float(v) for v in a.spacings.split(",")]
    sigmas = [float(v) for v in a.sigmas.split(",")]
    own_sigma = load_case(CONFIG).physics.surface_tension
    runs = [(spacings[0], s) for s in sigmas] + [(dx, own_sigma) for dx in spacings[1:]]
    cases = [load_case(CONFIG, overrides=overrides_for(spacing, sigma, a.set)) for spacing, sigma in runs]
    tasks = [make_task(CONFIG, overrides_for(spacing, sigma, a.set), out / f"sigma={sigma:g}" / f"dx={spacing:g}",
                       metrics=("steps", "particles", "t_end"), case=case, fresh=not a.reuse,
                       label=f"sigma={sigma:g} dx={spacing:g}") for (spacing, sigma), case in zip(runs, cases)]
    rows = []
    for (spacing, sigma), case, found in zip(runs, cases, run_tasks(tasks, a)):
        record = run_record(found)  # a stopped run is a result: analyse what it wrote
        row = {"spacing": spacing, "sigma": sigma, **record,
               "status": "ok" if found["status"] == "ok" else found["message"].split(";")[0],
               "t_reached": found.get("metrics", {}).get("t_end", math.nan)}
        drop = case.droplets[0]
        d_over_u = 2.0 * drop.radius / math.hypot(*drop.velocity)
        row.update(analyse(row["run"], case, window=(0.1 * d_over_u, 0.9 * d_over_u)))
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if not isinstance(v, list)}), flush=True)
    base = next((r for r in rows if r["sigma"] == own_sigma and r["spacing"] == spacings[0]), None)
    for r in rows:
        if r is not base and base is not None:
            r["crater_rms_to_physical_sigma_coarse"] = rms_between(r, base, r["t_contact"])
    print()
    print("| spacing (mm) | sigma (N/m) | particles | steps | wall (s) | reached (ms) | deepest crater (mm) | at (ms) "
          "| crater speed / (U/2) | jet above level (mm) | at (ms) | RMS to sigma = "
          f"{own_sigma:g} at {1e3 * spacings[0]:g} (mm) | min gap / dx | area drift |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        rms = r.get("crater_rms_to_physical_sigma_coarse")
        print(f"| {1e3 * r['spacing']:g} | {r['sigma']:g} | {r['n_particles']} | {r['steps']} | {r['wall_s']:.0f} | "
              f"{1e3 * r['t_reached']:.1f} | {1e3 * r['crater_depth_max']:.3f} | {1e3 * r['crater_time']:.2f} | "
              f"{r['crater_speed_over_half_impact']:.3f} | {1e3 * r['jet_height']:.3f} | {1e3 * r['jet_time']:.2f} | "
              f"{'' if rms is None else f'{1e3 * rms:.3f}'} | {r['min_gap_over_dx']:.3f} | "
              f"{100 * r['area_drift_max']:.3f} % |")
    for r in rows:
        if r["status"] != "ok":
            print(f"sigma = {r['sigma']:g}, spacing {r['spacing']:g}: {r['status']}")
    out.mkdir(parents=True, exist_ok=True)
    (out / "capillary_splash.json").write_text(json.dumps(rows, indent=1, default=float))
    plot(rows, out / "capillary_splash_crater.png")
    print(f"JSON: {out / 'capillary_splash.json'}; crater curves: {out / 'capillary_splash_crater.png'}")


if __name__ == "__main__":
    main()

"""The paper's splash (configs/splash.toml) to 3.5 s at three lattice spacings, h scaled with it.

    python benchmarks/splash_convergence.py [--spacings 0.028,0.02,0.014] [--out runs/splash_convergence]
                                            [--set KEY=VALUE ...] [--workers N | --scheduler ADDRESS]
    python benchmarks/splash_convergence.py --case configs/splash3d.toml --spacings 0.05,0.04 \
                                            --set time.end=0.8
    python benchmarks/splash_convergence.py --case configs/splash3d.toml --runs A.h5,B.h5   # analyse only

For each spacing (of the case's lattice; in 2-D h = 1.84 x the nearest-neighbour distance, as in
the paper; a 3-D case keeps its own h / dx) it runs the whole case with a frame every 0.01 s (the
3-D case keeps its own frame times, which are that dense over the crater's first 0.1 s) and
reports, from the `impact` gauge (the free-surface height on the droplet's axis):
- the crater depth below the undisturbed level against time, its deepest point and when;
- the early crater speed (the droplet's lowest particle, 0.01 to 0.08 s after contact)
  against U/2, U the impact speed (Berberovic et al. 2009 measured about U/2 for a drop
  falling into a deep pool of the same liquid);
- the central jet: the highest the surface on the axis rises after the crater, and when;
- the RMS difference of the crater-depth curves of successive resolutions;
- the smallest distance between two fluid particles over every frame, the largest drift of
  the fluid area, the steps and the wall time.
It prints a table and writes JSON (and the per-frame curves) to OUT/splash_convergence.json.
The runs go through sphnb's sweep runner: one after another here, or with --workers on a local
Dask cluster (several at once: their wall times then share the machine).
"""
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from common import compare_successive, parser, print_table, run_record, run_tasks, runner_options, write_json  # noqa: E402

from sphnb import references as ref  # noqa: E402
from sphnb.case import load_case  # noqa: E402
from sphnb.diagnostics import nearest_distance  # noqa: E402
from sphnb.options import FLUID  # noqa: E402
from sphnb.output import list_frames, read_frame  # noqa: E402
from sphnb.sweep_runner import make_task  # noqa: E402


def overrides_for(spacing, settings, dimension=2):
    if dimension == 3:
        return [f"lattice.spacing={spacing}", "output.checkpoint_interval=0.5"] + list(settings)
    nearest = spacing / math.sqrt(2.0)  # the staggered lattice
    return [f"lattice.spacing={spacing}", f"smoothing.h={1.84 * nearest:.9g}", "output.interval=0.01",
            "output.checkpoint_interval=0.5"] + list(settings)


def analyse(path, case, window=(0.01, 0.08)):
    """The crater and jet of a run from its `impact` gauge; the crater speed is fitted to the
    droplet's lowest particle over `window` (s after contact)."""
    up = case.vertical
    pool_top = case.fluids[0].upper[up]
    drop = case.droplets[0]
    g = case.gravity_magnitude
    fall = drop.centre[up] - drop.radius - pool_top
    t_contact = ref.splash_contact_time(fall, g, -drop.velocity[up])
    impact = ref.splash_impact_speed(fall, g, -drop.velocity[up])
    ts, depth, gap, pen_t, pen_y = [], [], math.inf, [], []
    first = None
    areas = []
    for name, t, _ in list_frames(path):
        f = read_frame(path, name)
        fluid = f["kind"] == FLUID
        if first is None:
            first = f
            in_drop = fluid & (f["x"][:, up] > pool_top + 0.5 * case.nearest_spacing)
            drop_ids = set(f["id"][in_drop].tolist())
        gap = min(gap, nearest_distance(f["x"][fluid]))
        areas.append(f["attrs"]["fluid_area"])
        ts.append(t)
        depth.append(pool_top - f["attrs"]["gauge.impact.height"])
        if t_contact + window[0] <= t <= t_contact + window[1]:
            mine = np.isin(f["id"], list(drop_ids))
            pen_t.append(t)
            pen_y.append(float(np.min(f["x"][mine, up])))
    ts, depth = np.asarray(ts), np.asarray(depth)
    after = ts > t_contact
    k = int(np.nanargmax(np.where(after, depth, -np.inf)))
    later = ts > ts[k]
    jet = np.where(later, -depth, -np.inf)  # height of the surface on the axis above the level
    j = int(np.nanargmax(jet)) if np.any(np.isfinite(jet) & later) else None
    speed = -float(np.polyfit(pen_t, pen_y, 1)[0]) if len(pen_t) >= 3 else math.nan
    areas = np.asarray(areas)
    return {"t_contact": t_contact, "impact_speed": impact,
            "crater_depth_max": float(depth[k]), "crater_time": float(ts[k] - t_contact),
            "crater_speed_over_half_impact": speed / (0.5 * impact),
            "jet_height": math.nan if j is None else float(jet[j]),
            "jet_time": math.nan if j is None else float(ts[j] - t_contact),
            "min_gap_over_dx": gap / case.nearest_spacing,
            "area_drift_max": float(np.max(np.abs(areas / areas[0] - 1.0))),
            "t": ts.tolist(), "crater_depth": depth.tolist()}


def rms_between(a, b, t_from):
    """RMS difference of two crater-depth curves on the frames both have after t_from."""
    ta, da = np.asarray(a["t"]), np.asarray(a["crater_depth"])
    tb, db = np.asarray(b["t"]), np.asarray(b["crater_depth"])
    sel = (ta > t_from) & np.isfinite(da)
    common = np.interp(ta[sel], tb, db)
    ok = np.isfinite(common)
    return float(np.sqrt(np.mean((da[sel][ok] - common[ok]) ** 2)))


def main():
    ap = parser(__doc__, case="configs/splash.toml")
    ap.add_argument("--spacings", default="0.028,0.02,0.014")
    ap.add_argument("--runs", help="comma-separated run files (one per spacing, in order) to analyse instead of running")
    ap.add_argument("--out", default="runs/splash_convergence")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a case override for every run")
    runner_options(ap)
    a = ap.parse_args()
    out = Path(a.out)
    rows = []
    dimension = load_case(a.case).dimension
    spacings = [float(v) for v in a.spacings.split(",")]
    cases = [load_case(a.case, overrides=overrides_for(s, a.set, dimension)) for s in spacings]
    if a.runs:
        records = [{"n_particles": len(read_frame(path, 0)["x"]), "steps": list_frames(path)[-1][2], "wall_s": math.nan,
                    "status": "ok", "run": path} for path in a.runs.split(",")]
    else:  # a failed resolution is a result
        records = [run_record(row) for row in run_tasks(
            [make_task(a.case, overrides_for(s, a.set, dimension), out / f"dx={s:g}", metrics=("steps", "particles"),
                       case=case, label=f"dx={s:g}") for s, case in zip(spacings, cases)], a)]
    for s, case, record in zip(spacings, cases, records):
        row = {"spacing": s, **record}
        if row["status"] == "ok":
            row.update(analyse(row["run"], case))
        rows.append(row)
        print(json.dumps({k: v for k, v in row.items() if not isinstance(v, list)}), flush=True)
    compare_successive(rows, "crater_rms_to_previous",
                       lambda coarse, fine: rms_between(fine, coarse, fine["t_contact"]))
    print()
    print_table(["spacing (m)", "particles", "steps", "wall (s)", "deepest crater (m)", "at t - t_contact (s)",
                 "crater speed / (U/2)", "jet above level (m)", "at (s)", "crater curve RMS to the coarser (m)",
                 "min gap / dx", "area drift"], [table_line(r) for r in rows])
    write_json(out / "splash_convergence.json", rows)


def table_line(r):
    run = [f"{r['spacing']:g}", r["n_particles"], r["steps"], f"{r['wall_s']:.0f}"]
    if r["status"] != "ok":
        return run + [r["status"][:80]]
    prev = r.get("crater_rms_to_previous")
    return run + [f"{r['crater_depth_max']:.3f}", f"{r['crater_time']:.3f}", f"{r['crater_speed_over_half_impact']:.3f}",
                  f"{r['jet_height']:.3f}", f"{r['jet_time']:.3f}", "" if prev is None else f"{prev:.4f}",
                  f"{r['min_gap_over_dx']:.3f}", f"{100 * r['area_drift_max']:.3f} %"]


if __name__ == "__main__":
    main()

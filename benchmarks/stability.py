"""Numerical stress tests: the stable CFL range, long runs and hard impacts.

    python benchmarks/stability.py cfl [--cfl 0.3,0.4,...] [--schemes ...] [--set KEY=VALUE ...]
                                       [--cases splash:dx=0.02,...]
    python benchmarks/stability.py long        # hydrostatic tank 20 s, splash 10 s
    python benchmarks/stability.py impacts     # fast droplets, strong cohesion, high Mach, disorder
    python benchmarks/stability.py still       # a fluid at rest under pressure: what each scheme stirs up

For every scheme and CFL number the validation driver (sphnb.validation) runs the
dam break at a/dx = 20 (to T = 3) and the coarse splash (dx = 0.04 m, to 0.6 s).
A run counts as stable when it finishes without a health-check failure and its
total energy (kinetic + potential + elastic) never rises above the start by more
than 0.5 % of the start's kinetic + potential energy above the floor. The table
gives, for each, the accuracy metric at that CFL as well, so the default can be
chosen inside the stable range where the error has not moved. Writes JSON.
"""
import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(ROOT / "benchmarks"))

from common import run_tasks, runner_options  # noqa: E402

from sphnb.case import load_case  # noqa: E402
from sphnb.sweep_runner import make_task  # noqa: E402
from sphnb.validation import CASES, frames  # noqa: E402
from sphnb.validation_runs import validation_record, validation_task  # noqa: E402

SCHEME_ORDER = ("riemann-reconstructed", "riemann-limited", "riemann", "classic")
# (validation case, resolution label, accuracy metric, extra overrides)
CFL_CASES = [
    ("dam_break", "dx=0.0125", "front_rms_relative", []),
    ("splash", "dx=0.04", "penetration_over_half_impact", []),
]


def energy_growth(path, case):
    """Largest rise of the stored total energy (the solver's own diagnostics, kinetic +
    potential + elastic) above its start, relative to the start's kinetic energy plus
    its potential energy above the lowest fluid particle (as Simulation.energy_scale)."""
    g = case.gravity_magnitude
    totals, scale = [], None
    for t, f in frames(path):
        totals.append(f["attrs"]["total_energy"])
        if scale is None:
            fl = f["kind"] == 0
            y = f["x"][fl][:, 1]
            scale = f["attrs"]["kinetic_energy"] + g * float(np.sum(f["m"][fl] * (y - y.min())))
    totals = np.asarray(totals)
    return float((totals.max() - totals[0]) / scale) if scale else math.nan


def cfl_sweep(cfls, schemes, out, settings=(), cases=None, runner=None):
    """Every (case, scheme, CFL); `settings` are case overrides added to every run (a variant);
    `cases` (name, resolution label) pairs replace CFL_CASES' resolutions (name alone: all of that
    case's resolutions in CFL_CASES). `runner`: where the runs go (--workers, --scheduler)."""
    chosen = CFL_CASES
    if cases:
        by_name = {c[0]: c for c in CFL_CASES}
        chosen = [(name, label or by_name[name][1], by_name[name][2], by_name[name][3]) for name, label in cases]
    plan = []
    for name, label, metric, extra in chosen:
        extra = list(extra) + list(settings)
        vcase = CASES[name]
        res = next(r for r in vcase.resolutions if r[0] == label)
        plan += [(vcase, (res[0], res[1], list(res[2]) + extra + [f"time.cfl={cfl}"]), scheme, cfl, metric)
                 for scheme in schemes for cfl in cfls]
    found = run_tasks([validation_task(vcase, res, scheme, out / f"{cfl}") for vcase, res, scheme, cfl, _ in plan],
                      runner)
    rows = []
    for (vcase, res, scheme, cfl, metric), row in zip(plan, found):
        r = validation_record(vcase, res, scheme, row)
        ok = r["status"] == "ok"
        growth = math.nan
        if ok:
            case = load_case(ROOT / "configs" / vcase.config, overrides=list(res[2]) + list(vcase.schemes[scheme]))
            growth = energy_growth(row["run_path"], case)
        stable = ok and growth < 0.005
        rows.append({"case": vcase.name, "resolution": res[0], "scheme": scheme, "cfl": cfl,
                     "settings": list(settings),
                     "status": r["status"], "steps": r["steps"], "wall_s": r["wall_s"],
                     "energy_growth": growth, "stable": stable,
                     "metric": metric, "value": r["metrics"].get(metric, math.nan)})
        print(f"{vcase.name:10s} {scheme:16s} cfl {cfl:4.2f}  {'stable' if stable else 'UNSTABLE':8s} "
              f"steps {r['steps']:6d}  {metric} {rows[-1]['value']:.4g}  energy rise {growth:.2e}  "
              f"{r['status'].split(':')[0]}", flush=True)
    return rows


def run_cases(specs, runner):
    """Run (config, overrides, directory) cases through the sweep runner (no warm-up run: these
    runs are not timed against each other); per case (status line, case, run path, wall time, steps)."""
    cases = [load_case(ROOT / "configs" / config, overrides=overrides) for config, overrides, _ in specs]
    found = run_tasks([make_task(ROOT / "configs" / config, overrides, directory, metrics=("steps",), case=case,
                                 warm_up=False, label=Path(directory).name)
                       for (config, overrides, directory), case in zip(specs, cases)], runner)
    return [("ok" if row["status"] == "ok" else f"stopped: {row['message']}", case, row["run_path"],
             row.get("wall_time", math.nan), row.get("metrics", {}).get("steps", 0)) for case, row in zip(cases, found)]


def long_runs(out, runner=None):
    rows = []
    specs = [
        ("hydrostatic tank, dx = 0.02 m, 20 s", "validation/hydrostatic.toml",
         ["lattice.spacing=0.02", "time.end=20", "output.interval=0.5"], 1.0),
        ("splash, dx = 0.04 m, 10 s", "splash.toml",
         ["lattice.spacing=0.04", "smoothing.ratio=1.84", "time.end=10", "output.times=[]", "output.interval=0.25"],
         1.0 + math.pi * 0.16 ** 2 / 2.0),
    ]
    found = run_cases([(config, overrides, out / label.split(",")[0].replace(" ", "_"))
                       for label, config, overrides, _ in specs], runner)
    for (label, _, _, level), (status, case, path, wall, steps) in zip(specs, found):
        h = health_over_frames(path, case, level)
        rows.append({"run": label, "status": status, "wall_s": wall, "steps": steps, **h})
        print(f"{label}: {status.split(':')[0]}, {wall:.0f} s wall; " +
              ", ".join(f"{k} {v:.4g}" for k, v in h.items() if isinstance(v, float)), flush=True)
    return rows


def health_over_frames(path, case, level=None):
    """Finite frames, clumping (minimum pair distance / nearest spacing), fluid particles
    outside the tank, fluid area drift, and the free-surface level against `level`
    (the median height of the topmost particle in each 2h-wide column, final frame) and
    the highest particle above that level (a particle creeping up a wall shows there)."""
    dx = case.nearest_spacing
    area0, worst_area, min_gap, outside, finite = None, 0.0, math.inf, 0, True
    last = None
    for t, f in frames(path):
        fl = f["kind"] == 0
        x, rho, m = f["x"][fl], f["rho"][fl], f["m"][fl]
        finite &= bool(np.all(np.isfinite(x)) and np.all(np.isfinite(rho)) and np.all(np.isfinite(f["v"][fl])))
        area = float(np.sum(m / rho))
        area0 = area if area0 is None else area0
        worst_area = max(worst_area, abs(area / area0 - 1.0))
        outside = max(outside, int(np.sum((x[:, 0] < 0) | (x[:, 0] > case.tank.width) | (x[:, 1] < 0))))
        min_gap = min(min_gap, nearest_gap(x) / dx)
        last = (t, x, f["v"][fl])
    out = {"frames_finite": finite, "area_drift_max": worst_area, "min_gap_over_dx": min_gap,
           "max_particles_outside": outside, "t_last": last[0],
           "kinetic_per_mass_last": float(0.5 * np.mean(np.sum(last[2] ** 2, 1)))}
    if level is not None:
        x = last[1]
        width = 2 * case.h
        cols = np.floor(x[:, 0] / width).astype(int)
        tops = [x[cols == c, 1].max() for c in np.unique(cols)]
        out["surface_level_error"] = float(np.median(tops) + 0.5 * dx - level)
        out["highest_above_level"] = float(x[:, 1].max() - level)
    return out


def nearest_gap(x):
    """Smallest distance between two particles (a sort-and-sweep over x)."""
    order = np.argsort(x[:, 0])
    xs = x[order]
    best = math.inf
    for k in range(1, 12):  # compare each particle with the next few in x
        d = np.hypot(*(xs[k:] - xs[:-k]).T)
        best = min(best, float(d.min()))
    return best


IMPACTS = [
    ("baseline (the paper's case at dx = 0.04 m)", []),
    ("droplet at 5 m/s", ["droplet.0.velocity=[0.0, -5.0]"]),
    ("droplet at 10 m/s", ["droplet.0.velocity=[0.0, -10.0]"]),
    ("droplet at 20 m/s", ["droplet.0.velocity=[0.0, -20.0]"]),
    ("surface tension x10", ["physics.surface_tension=0.728"]),
    ("surface tension x100", ["physics.surface_tension=7.28"]),
    ("c0 = 5 x impact speed (Mach 0.2)", ["physics.c0=18.3"]),
    ("c0 = 3 x impact speed (Mach 0.33)", ["physics.c0=11.0"]),
    ("lattice perturbed by 0.2 dx", ["lattice.perturbation=0.2"]),
    ("lattice perturbed by 0.4 dx", ["lattice.perturbation=0.4"]),
]


def impacts(out, runner=None):
    rows = []
    base = ["lattice.spacing=0.04", "smoothing.ratio=1.84", "time.end=1.0", "output.times=[]", "output.interval=0.05"]
    found = run_cases([("splash.toml", base + overrides, out / label.replace(" ", "_")) for label, overrides in IMPACTS],
                      runner)
    for (label, _), (status, case, path, wall, steps) in zip(IMPACTS, found):
        h = health_over_frames(path, case)
        rows.append({"run": label, "status": status, "wall_s": wall, "steps": steps, **h})
        print(f"{label}: {status[:160]}; {wall:.1f} s wall, {steps} steps; " +
              ", ".join(f"{k} {v:.4g}" for k, v in h.items() if isinstance(v, (float, int))), flush=True)
    return rows


# (label, overrides) of the `still` runs: the four schemes, then the additions that act on
# particle order or density, on the limited scheme (the one that needs them)
LIMITED = "physics.scheme=\"riemann-limited\""
STILL_VARIANTS = [
    ("riemann-reconstructed (default)", []),
    ("riemann-limited", [LIMITED]),
    ("riemann", ["physics.scheme=\"riemann\""]),
    ("classic", ["physics.scheme=\"classic\""]),
    ("limited, no kernel correction", [LIMITED, "physics.kernel_correction=false"]),
    ("limited + density diffusion 0.1", [LIMITED, "physics.density_diffusion=0.1"]),
    ("limited, unperturbed", [LIMITED, "lattice.perturbation=0.0"]),
]
STILL_TIMES = (0.1, 0.2, 0.5, 1.0)


def still(out, spacings=(0.02, 0.01), runner=None):
    """configs/validation/pressurised_box.toml for every variant and spacing: the rms speed at
    STILL_TIMES and the change of the total energy (dissipated, or lost by the stored
    energy) against the kinetic energy released."""
    rows = []
    plan = [(dx, label, overrides) for dx in spacings for label, overrides in STILL_VARIANTS]
    found = run_cases([("validation/pressurised_box.toml", [f"lattice.spacing={dx}"] + overrides,
                        out / f"{label.split(' ')[0]}_{k}") for k, (dx, label, overrides) in enumerate(plan)], runner)
    for (dx, label, _), (status, case, path, wall, steps) in zip(plan, found):
        speeds, first, last = {}, None, None
        for t, f in frames(path):
            first = first or f["attrs"]
            last = f["attrs"]
            for ts in STILL_TIMES:
                if abs(t - ts) < 1e-9:
                    v = f["v"][f["kind"] == 0]
                    speeds[ts] = float(np.sqrt(np.mean(np.sum(v ** 2, 1))))
        kinetic = float(last["kinetic_energy"])
        released = float(first["elastic_energy"]) - float(last["elastic_energy"])
        rows.append({"variant": label, "dx": dx, "status": status, "steps": steps, "wall_s": wall,
                     "rms_speed": {str(k): v for k, v in speeds.items()},
                     "kinetic_end": kinetic, "elastic_released": released})
        print(f"dx {dx:5.3f} {label:34s} " + " ".join(f"{speeds.get(ts, math.nan):.1e}" for ts in STILL_TIMES)
              + f"  K {kinetic:.3g}  stored energy released {released:.3g} J/m  {status[:60]}", flush=True)
    return rows


def write_json(path, rows):
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(rows, indent=1, default=float))
    print(f"JSON: {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["cfl", "long", "impacts", "still"])
    ap.add_argument("--cfl", default="0.3,0.4,0.5,0.6,0.8,1.0")
    ap.add_argument("--schemes", default=",".join(SCHEME_ORDER))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="cfl: a case override for every run (repeatable), e.g. --set tank.free_slip=true")
    ap.add_argument("--cases", default=None,
                    help="cfl: NAME[:LABEL],... of dam_break and splash at a resolution of their validation "
                         "case, e.g. splash:dx=0.02 (default: dam_break:dx=0.0125,splash:dx=0.04)")
    ap.add_argument("--json", default=None, help="default benchmarks/results/stability_<what>.json")
    runner_options(ap)
    a = ap.parse_args()
    a.json = a.json or str(ROOT / f"benchmarks/results/stability_{a.what}.json")
    if a.what in ("long", "impacts"):
        with tempfile.TemporaryDirectory() as tmp:
            rows = (long_runs if a.what == "long" else impacts)(Path(tmp), a)
        print()
        keys = ["status", "wall_s", "area_drift_max", "min_gap_over_dx", "max_particles_outside", "frames_finite"]
        if a.what == "long":
            keys[2:2] = ["surface_level_error", "highest_above_level"]
        print("| run | " + " | ".join(keys) + " |")
        print("|---|" + "---|" * len(keys))
        for r in rows:
            cells = []
            for k in keys:
                v = r.get(k)
                cells.append(v.split(" (")[0][:140] if isinstance(v, str) else f"{v:.3g}" if isinstance(v, float)
                             else str(v))
            print(f"| {r['run']} | " + " | ".join(cells) + " |")
        write_json(a.json, rows)
        return
    if a.what == "still":
        with tempfile.TemporaryDirectory() as tmp:
            rows = still(Path(tmp), runner=a)
        print()
        print("| dx (m) | variant | " + " | ".join(f"rms speed t = {t:g} s (m/s)" for t in STILL_TIMES) +
              " | kinetic energy at 1 s (J/m) | stored energy released (J/m) |")
        print("|---|---|" + "---|" * (len(STILL_TIMES) + 2))
        for r in rows:
            print(f"| {r['dx']:g} | {r['variant']} | " +
                  " | ".join(f"{r['rms_speed'].get(str(t), math.nan):.2e}" for t in STILL_TIMES) +
                  f" | {r['kinetic_end']:.3g} | {r['elastic_released']:.3g} |")
        write_json(a.json, rows)
        return
    cfls = [float(c) for c in a.cfl.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        cases = [tuple((c.split(":", 1) + [None])[:2]) for c in a.cases.split(",")] if a.cases else None
        rows = cfl_sweep(cfls, a.schemes.split(","), Path(tmp), a.set, cases, a)
    print()
    if a.set:
        print("settings: " + ", ".join(a.set))
    print("| case | scheme | largest stable CFL | " + " | ".join(f"CFL {c:g}" for c in cfls) + " |")
    print("|---|---|---|" + "---|" * len(cfls))
    for name, label, metric in sorted({(r["case"], r["resolution"], r["metric"]) for r in rows},
                                      key=lambda k: [c[0] for c in CFL_CASES].index(k[0])):
        for scheme in a.schemes.split(","):
            rs = [r for r in rows if r["case"] == name and r["resolution"] == label and r["scheme"] == scheme]
            # the largest CFL below which every tried value was stable
            limit = max([c for c in cfls if all(r["stable"] for r in rs if r["cfl"] <= c)], default=math.nan)
            cells = [f"{r['value']:.3g}" if r["stable"] else "unstable" for r in rs]
            print(f"| {name} {label} ({metric}) | {scheme} | {limit:g} | " + " | ".join(cells) + " |")
    write_json(a.json, rows)


if __name__ == "__main__":
    main()

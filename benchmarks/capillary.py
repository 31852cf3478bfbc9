"""Capillary checks of the continuum surface force: the static gates (sphnb.gates) and the
Laplace, mode-2 and sessile-drop runs, each against its theory.

    python benchmarks/capillary.py [--gates-only] [--out runs/capillary] [--reuse] [--json FILE]
                                   [--jobs 2] [--plot FILE.png]

Gates (no run): sigma from the balance pressure of a ring droplet (R = 0.1 m, h = 1.5 dx) at
R/dx = 15 to 120, still and jittered by 0.05 dx; sigma from the slope of that pressure against
1/R over R = 0.1, 0.15 and 0.2 m; the mode-2 stiffness omega^2 against 6 sigma / (rho R^3).
Runs (one thread each, --jobs at a time): the validation cases `laplace` (two radii, two sigma), `oscillating_droplet`
(mode 2 at 12 to 13 % amplitude over five periods, with mu = 1.6 Pa s for the viscous decay, and mode 3),
`sessile_drop` (60, 90, 120 degrees), and the 3-D `laplace_3d` and `oscillating_droplet_3d`. With --reuse a run whose directory holds a finished
run file is analysed, not run again; a run the energy monitor stops is analysed up to its stop.
Prints the tables and writes JSON.
"""
import argparse
import dataclasses
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import figure, print_table, save_figure, write_json  # noqa: E402

from sphnb import gates  # noqa: E402
from sphnb import validation as V  # noqa: E402
from sphnb import validation_runs as R  # noqa: E402
from sphnb.case import load_case  # noqa: E402
from sphnb.output import list_frames  # noqa: E402

RADIUS = 0.1
# mode 3 instead of mode 2: its potential flow at 0.186 m/s on the surface (an amplitude of 12 to 13 % of R),
# five periods of 0.406 s
MODE_3 = ["droplet.0.velocity_gradient=[[0,0],[0,0]]", "droplet.0.mode=3", "droplet.0.mode_speed=0.186",
          "time.end=2.1"]
RUNS = [  # (validation case, label, overrides), the longest first
    ("laplace", "R=0.1 sigma=1 R/dx=30", ["lattice.spacing=0.0033333", "droplet.0.radius=0.1"]),
    ("oscillating_droplet", "R/dx=40", ["lattice.spacing=0.0025"]),
    ("laplace", "R=0.15 sigma=4 R/dx=30", ["lattice.spacing=0.005", "physics.surface_tension=4.0"]),
    ("laplace", "R=0.15 sigma=1 R/dx=30", ["lattice.spacing=0.005"]),
    ("laplace_3d", "R/dx=7.5", ["lattice.spacing=0.02"]),
    ("oscillating_droplet_3d", "R/dx=8", ["lattice.spacing=0.0125"]),
    ("laplace", "R=0.1 sigma=1 R/dx=15", ["lattice.spacing=0.0066667", "droplet.0.radius=0.1"]),
    ("laplace", "R=0.15 sigma=1 R/dx=15", ["lattice.spacing=0.01"]),
    ("laplace", "R=0.15 sigma=4 R/dx=15", ["lattice.spacing=0.01", "physics.surface_tension=4.0"]),
    ("laplace_3d", "R/dx=5", ["lattice.spacing=0.03"]),
    ("oscillating_droplet", "R/dx=10", ["lattice.spacing=0.01"]),
    ("oscillating_droplet", "R/dx=20", ["lattice.spacing=0.005"]),
    ("oscillating_droplet", "R/dx=20 mu=1.6", ["lattice.spacing=0.005", "physics.viscosity=1.6"]),
    ("oscillating_droplet", "mode 3 R/dx=10", ["lattice.spacing=0.01"] + MODE_3),
    ("oscillating_droplet", "mode 3 R/dx=20", ["lattice.spacing=0.005"] + MODE_3),
    ("sessile_drop", "60 deg dx=0.01", ["lattice.spacing=0.01", "tank.contact_angle=60"]),
    ("sessile_drop", "90 deg dx=0.01", ["lattice.spacing=0.01", "tank.contact_angle=90"]),
    ("sessile_drop", "120 deg dx=0.01", ["lattice.spacing=0.01", "tank.contact_angle=120"]),
    ("sessile_drop", "60 deg dx=0.005", ["lattice.spacing=0.005", "tank.contact_angle=60"]),
    ("sessile_drop", "120 deg dx=0.005", ["lattice.spacing=0.005", "tank.contact_angle=120"]),
]


def gate_rows():
    rows = []
    for per_radius in (15, 30, 60, 120):
        dx = RADIUS / per_radius
        case = gates.gate_case(RADIUS, dx)
        still = gates.recovered_sigma(case, *gates.ring_droplet(RADIUS, dx))
        jittered = gates.recovered_sigma(case, *gates.ring_droplet(RADIUS, dx, jitter=0.05))
        slope = gates.sigma_from_slope([RADIUS, 1.5 * RADIUS, 2.0 * RADIUS], dx)
        row = {"R/dx": per_radius, "sigma (ring)": still, "sigma (jittered 0.05 dx)": jittered,
               "jitter moves it": jittered / still - 1.0, "sigma (slope, R/dx from)": slope}
        if per_radius <= 40:
            omega2, theory = gates.mode2_stiffness(case, *gates.ring_droplet(RADIUS, dx))
            row["mode-2 omega^2 / theory"] = omega2 / theory
        rows.append(row)
    for per_radius in (20, 40):  # the mode-2 stiffness where the targets name it
        if not any(r["R/dx"] == per_radius for r in rows):
            dx = RADIUS / per_radius
            omega2, theory = gates.mode2_stiffness(gates.gate_case(RADIUS, dx), *gates.ring_droplet(RADIUS, dx))
            rows.append({"R/dx": per_radius, "mode-2 omega^2 / theory": omega2 / theory})
    return sorted(rows, key=lambda r: r["R/dx"])


def finished(run_dir, case):
    """The run file in run_dir of a run that reached the case's end, or None."""
    for f in Path(run_dir).glob("*.h5"):
        if f.name != "checkpoint.h5":
            frames = list_frames(f)
            if frames and frames[-1][1] >= (1.0 - 1e-9) * case.time.end:
                return f
    return None


def run_row(name, label, overrides, out, reuse):
    """One run's row: run it (or, with `reuse`, analyse its finished run file)."""
    vcase = dataclasses.replace(V.CASES[name], schemes={"csf": []})
    key = label.replace(" ", "_").replace("/", "")
    case = load_case(V.shipped_case(vcase.config), overrides=overrides)
    path = finished(out / name / "csf" / key, case) if reuse else None
    if path is not None:
        metrics, status, wall = vcase.metric(path, case), "ok (reused)", float("nan")
    else:
        record = R.run_one(vcase, (key, 0.0, overrides), "csf", out)
        metrics, status, wall = record["metrics"], record["status"], record["wall_s"]
        if not metrics:  # a stopped run is a result: what it recorded up to the stop
            path = next((f for f in (out / name / "csf" / key).glob("*.h5") if f.name != "checkpoint.h5"), None)
            metrics = vcase.metric(path, case) if path is not None and list_frames(path) else {}
    row = {"case": name, "run": label, "status": status, "wall_s": wall}
    row.update({k: v for k, v in metrics.items() if not isinstance(v, list)})
    return row


def _one_thread_row(args):
    import numba
    numba.set_num_threads(1)
    return run_row(*args)


def run_rows(out, reuse, jobs, only=None):
    """The runs of RUNS (those whose label contains `only`, if given), `jobs` at a time, one thread each."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    rows = []
    # fresh interpreters: a fork of a process whose numba threads have run is unsafe
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        chosen = [(n, l, o, out, reuse) for n, l, o in RUNS if only is None or only in l]
        for row in pool.map(_one_thread_row, chosen):
            rows.append(row)
            print(json.dumps(row, default=float), flush=True)
    return rows


def plot_laplace(runs, record, path):
    """The Laplace error against wall time: CSF from these runs (sigma = 1 N/m, R = 0.15 m),
    the pairwise variants from a validation record (`sphnb validate laplace`'s validation.json)."""
    fig, ax = figure()
    csf = [r for r in runs if r["case"] == "laplace" and r["run"].startswith("R=0.15 sigma=1") and r["status"] == "ok"]
    ax.loglog([r["wall_s"] for r in csf], [r["sigma_error"] for r in csf], "o-", label="csf")
    if record is not None:
        records = json.loads(Path(record).read_text())["records"]
        for scheme in sorted({r["scheme"] for r in records if r["case"] == "laplace"} - {"csf"}):
            rows = [r for r in records if r["case"] == "laplace" and r["scheme"] == scheme and r["status"] == "ok"]
            ax.loglog([r["wall_s"] for r in rows], [r["error"] for r in rows], "s--", label=scheme)
    ax.set_title("static droplet (Laplace), R/dx = 15 to 60")
    save_figure(fig, ax, path, "wall time at one thread (s)", "|sigma recovered / sigma - 1|")
    print(f"plot: {path}")


def table(columns, rows):
    """A markdown table of dict rows, numbers to five significant digits."""
    def cell(v):
        return f"{v:.5g}" if isinstance(v, float) else ("" if v is None else str(v))
    print_table(columns, [[cell(r.get(c)) for c in columns] for r in rows])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gates-only", action="store_true")
    ap.add_argument("--out", default="runs/capillary")
    ap.add_argument("--reuse", action="store_true", help="analyse finished runs in OUT instead of running them")
    ap.add_argument("--json", default=None)
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time, one thread each")
    ap.add_argument("--only", default=None, metavar="TEXT",
                    help="run only the runs whose label contains TEXT, replacing their rows in an existing JSON")
    ap.add_argument("--plot", default=None, help="write the Laplace error against wall time to this PNG")
    ap.add_argument("--record", default=str(ROOT / "docs" / "validation" / "validation.json"),
                    help="a validation record whose pairwise Laplace runs the plot adds")
    a = ap.parse_args()
    result = {"gates": gate_rows()}
    table(["R/dx", "sigma (ring)", "sigma (jittered 0.05 dx)", "jitter moves it", "sigma (slope, R/dx from)",
                 "mode-2 omega^2 / theory"], result["gates"])
    if not a.gates_only:
        result["runs"] = run_rows(Path(a.out), a.reuse, a.jobs, a.only)
        target = Path(a.json or Path(a.out) / "capillary.json")
        if a.only is not None and target.exists():  # the other runs' rows as they were
            new = {(r["case"], r["run"]) for r in result["runs"]}
            kept = [r for r in json.loads(target.read_text()).get("runs", []) if (r["case"], r["run"]) not in new]
            order = {(n, l): k for k, (n, l, _) in enumerate(RUNS)}
            result["runs"] = sorted(kept + result["runs"], key=lambda r: order.get((r["case"], r["run"]), len(RUNS)))
        laplace = ["sigma_recovered", "sigma_error", "spurious_speed", "capillary_speed"]
        mode2 = ["period_error", "amplitude_over_radius", "periods_recorded", "decay_rate", "viscous_decay_theory",
                 "energy_growth"]
        keys = {"laplace": laplace, "laplace_3d": laplace, "oscillating_droplet": mode2,
                "oscillating_droplet_3d": mode2,
                "sessile_drop": ["contact_angle", "prescribed_angle", "angle_error_deg", "max_speed_end"]}
        for name, columns in keys.items():
            print()
            table(["run", "status"] + columns, [r for r in result["runs"] if r["case"] == name])
    write_json(a.json or str(Path(a.out) / "capillary.json"), result)
    if a.plot and "runs" in result:
        plot_laplace(result["runs"], a.record if Path(a.record).exists() else None, a.plot)


if __name__ == "__main__":
    main()

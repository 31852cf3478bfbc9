"""Numerical stress tests: the stable range of the acoustic CFL number, per scheme and case.

    python benchmarks/stability.py cfl [--cfl 0.3,0.4,...] [--schemes ...]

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

from sphnb.case import load_case  # noqa: E402
from sphnb.validation import CASES, frames, run_one  # noqa: E402

SCHEMES = ("riemann-limited", "riemann", "classic")
# (validation case, resolution label, accuracy metric, extra overrides)
CFL_CASES = [
    ("dam_break", "dx=0.0125", "front_rms_relative", []),
    ("splash", "dx=0.04", "penetration_over_half_impact", []),
]


def energy_growth(path, case):
    """Largest rise of the total energy above its start, relative to the start's
    kinetic + potential energy measured from the lowest particle height."""
    rho0, g = case.physics.rho0, case.gravity_magnitude
    b = rho0 * case.physics.c0 ** 2 / case.physics.gamma
    gamma = case.physics.gamma
    totals, scale = [], None
    for t, f in frames(path):
        fl = f["kind"] == 0
        m, v, y, rho = f["m"][fl], f["v"][fl], f["x"][fl][:, 1], f["rho"][fl]
        e_el = b * (((rho / rho0) ** (gamma - 1) - 1) / (rho0 * (gamma - 1)) + 1 / rho - 1 / rho0)
        kin = 0.5 * np.sum(m * np.sum(v * v, 1))
        pot = g * np.sum(m * y)
        totals.append(kin + pot + np.sum(m * e_el))
        if scale is None:
            scale = kin + g * np.sum(m * (y - y.min()))
    totals = np.asarray(totals)
    return float((totals.max() - totals[0]) / scale) if scale else math.nan


def cfl_sweep(cfls, schemes, out):
    rows = []
    for name, label, metric, extra in CFL_CASES:
        vcase = CASES[name]
        res = next(r for r in vcase.resolutions if r[0] == label)
        for scheme in schemes:
            for cfl in cfls:
                r = run_one(vcase, (res[0], res[1], list(res[2]) + extra + [f"time.cfl={cfl}"]), scheme,
                            out / f"{cfl}")
                ok = r["status"] == "ok"
                growth = math.nan
                if ok:
                    case = load_case(ROOT / "configs" / vcase.config,
                                     overrides=list(res[2]) + extra + [f"time.cfl={cfl}"] +
                                     list(vcase.schemes[scheme]))
                    run_dir = out / f"{cfl}" / vcase.name / scheme / res[0]
                    path = next(p for p in run_dir.glob("*.h5") if p.name != "checkpoint.h5")
                    growth = energy_growth(path, case)
                stable = ok and growth < 0.005
                rows.append({"case": name, "resolution": label, "scheme": scheme, "cfl": cfl,
                             "status": r["status"], "steps": r["steps"], "wall_s": r["wall_s"],
                             "energy_growth": growth, "stable": stable,
                             "metric": metric, "value": r["metrics"].get(metric, math.nan)})
                print(f"{name:10s} {scheme:16s} cfl {cfl:4.2f}  {'stable' if stable else 'UNSTABLE':8s} "
                      f"steps {r['steps']:6d}  {metric} {rows[-1]['value']:.4g}  energy rise {growth:.2e}  "
                      f"{r['status'].split(':')[0]}", flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=["cfl"])
    ap.add_argument("--cfl", default="0.3,0.4,0.5,0.6,0.8,1.0")
    ap.add_argument("--schemes", default=",".join(SCHEMES))
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/stability_cfl.json"))
    a = ap.parse_args()
    cfls = [float(c) for c in a.cfl.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        rows = cfl_sweep(cfls, a.schemes.split(","), Path(tmp))
    print()
    print("| case | scheme | largest stable CFL | " + " | ".join(f"CFL {c:g}" for c in cfls) + " |")
    print("|---|---|---|" + "---|" * len(cfls))
    for name, label, metric, _ in CFL_CASES:
        for scheme in a.schemes.split(","):
            rs = [r for r in rows if r["case"] == name and r["scheme"] == scheme]
            # the largest CFL below which every tried value was stable
            limit = max([c for c in cfls if all(r["stable"] for r in rs if r["cfl"] <= c)], default=math.nan)
            cells = [f"{r['value']:.3g}" if r["stable"] else "unstable" for r in rs]
            print(f"| {name} {label} ({metric}) | {scheme} | {limit:g} | " + " | ".join(cells) + " |")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(rows, indent=1, default=float))
    print(f"JSON: {a.json}")


if __name__ == "__main__":
    main()

"""Throughput of the splash case: particle-steps per second, time per phase, compile times, memory.

    python benchmarks/throughput.py                      # configs/splash.toml, 1 and 2 threads
    python benchmarks/throughput.py --case configs/splash_square.toml --steps 500

Prints a Markdown table and writes JSON (default benchmarks/results/throughput.json).
Timings are medians of repeated calls on a state advanced past the start-up, so
they reflect a running splash, not the initial lattice. Phase times are the
fastest of repeated isolated calls; the total is the mean over the timed steps. Compare ratios within
one run: the machines are shared and noisy.
"""
import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba as nb
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphnb.case import load_case  # noqa: E402
from sphnb.solver import Simulation  # noqa: E402

STARTUP_SNIPPET = """
import time, sys
t0 = time.perf_counter()
from sphnb.case import load_case
from sphnb.solver import Simulation
sim = Simulation.from_case(load_case(sys.argv[1]), out_dir=sys.argv[2])
sim.initialise()
sim.advance(1.0, 2)
print(time.perf_counter() - t0)
"""


def startup_seconds(case_path, cache_dir):
    """Seconds from a fresh interpreter to two completed steps, with the given numba cache dir."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    with tempfile.TemporaryDirectory() as out:
        res = subprocess.run([sys.executable, "-c", STARTUP_SNIPPET, str(case_path), out], env=env,
                             capture_output=True, text=True, check=True, cwd=ROOT)
    return float(res.stdout.strip().splitlines()[-1])


def median_ms(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * min(times)  # the least disturbed call: the machines are shared


def phase_times(sim, repeat):
    """Time of each compiled phase on the current state (ms per call)."""
    it, s, w = sim.integrator, sim.state, sim.state.work
    passes = it.passes
    args = (s.x, s.v, s.rho, w["p"], w["c"], s.m, s.kind, w["cell"], w["cell_start"], sim.prm, s.acc, s.drho, s.xsph, w["nbr"])
    out = {
        "neighbour grid (bin, sort, reorder)": median_ms(lambda: it.initialise(*sim._args(), sim.ctl), repeat),
        "equation of state": median_ms(lambda: passes.equation_of_state(s.rho, s.kind, sim.prm, w["p"], w["c"]), repeat),
    }
    if sim.features.wall == 1:
        out["dummy wall pressure"] = median_ms(
            lambda: passes.dummy_wall_state(s.x, s.rho, w["p"], s.kind, w["cell"], w["cell_start"], sim.prm), repeat)
    out["fused pair loop (continuity, momentum, ST, XSPH)"] = median_ms(lambda: passes.fluid_rates(*args), repeat)
    if sim.features.shepard:
        shep = median_ms(lambda: passes.shepard_density(s.x, s.rho, s.m, s.kind, w["cell"], w["cell_start"],
                                                        sim.prm, w["tmp1"]), repeat)
        out[f"Shepard (1 in {sim.case.physics.shepard_interval} steps, amortised)"] = shep / sim.case.physics.shepard_interval
    return out


def neighbour_stats(sim):
    s = sim.state
    fluid = s.kind == 0
    x = s.x
    h2 = (2 * sim.case.h) ** 2
    # average neighbours of a sample of fluid particles
    idx = np.flatnonzero(fluid)[:: max(1, fluid.sum() // 500)]
    counts = [int(np.sum(np.einsum("ij,ij->i", x - x[i], x - x[i]) < h2)) - 1 for i in idx]
    return float(np.mean(counts))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=str(ROOT / "configs/splash.toml"))
    ap.add_argument("--steps", type=int, default=300, help="steps timed per thread count")
    ap.add_argument("--warm", type=float, default=0.45, help="simulated time advanced before timing (s)")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--no-compile", action="store_true", help="skip the cold/cached start-up measurement")
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/throughput.json"))
    a = ap.parse_args()

    case = load_case(a.case)
    result = {"case": a.case, "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
              "numba": nb.__version__, "numpy": np.__version__, "threading_layer": None, "runs": []}
    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation.from_case(case, out_dir=Path(tmp) / "run")
        sim.initialise()
        nb.set_num_threads(max(int(t) for t in a.threads.split(",")))
        t = time.perf_counter()
        while sim.state.t < a.warm - 1e-12:  # reach the running splash (after impact)
            status = sim.advance(a.warm, 100000)
            if status >= 10:
                raise SystemExit(f"the warm-up run failed with status {status}")
        warm_wall = time.perf_counter() - t
        result["threading_layer"] = nb.threading_layer()
        result["n_particles"] = sim.state.n
        result["n_fluid"] = int(np.count_nonzero(sim.state.kind == 0))
        result["neighbours_per_fluid_particle"] = neighbour_stats(sim)
        result["warm_up"] = {"t": a.warm, "steps": sim.state.step, "wall_s": warm_wall}
        for threads in [int(t) for t in a.threads.split(",")]:
            nb.set_num_threads(threads)
            phases = phase_times(sim, a.repeat)
            t = time.perf_counter()
            step0 = sim.state.step
            sim.advance(1e9, a.steps)
            wall = time.perf_counter() - t
            steps = sim.state.step - step0
            per_step = 1e3 * wall / steps
            phases["integration, checks and the rest"] = max(per_step - sum(phases.values()), 0.0)
            result["runs"].append({
                "threads": threads, "steps": steps, "ms_per_step": per_step,
                "particle_steps_per_s": sim.state.n * steps / wall, "phases_ms": phases,
            })
        state_bytes = sum(v.nbytes for v in sim.state.checkpoint_arrays().values()) + \
            sum(v.nbytes for v in sim.state.work.values())
        result["memory"] = {"state_and_buffers_bytes_per_particle": state_bytes / sim.state.n,
                            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    if not a.no_compile:
        with tempfile.TemporaryDirectory() as cache:
            result["startup_cold_s"] = startup_seconds(a.case, cache)
            result["startup_cached_s"] = startup_seconds(a.case, cache)

    # ---------------------------------------------------------------- report
    print(f"case {a.case}: {result['n_particles']} particles ({result['n_fluid']} fluid), "
          f"{result['neighbours_per_fluid_particle']:.1f} neighbours per fluid particle, "
          f"threading layer {result['threading_layer']}, {result['cpus']} CPUs")
    print()
    names = list(result["runs"][0]["phases_ms"])
    header = "| phase (ms per step) | " + " | ".join(f"{r['threads']} thread(s)" for r in result["runs"]) + " |"
    print(header)
    print("|" + "---|" * (len(result["runs"]) + 1))
    for n in names:
        print(f"| {n} | " + " | ".join(f"{r['phases_ms'][n]:.3f}" for r in result["runs"]) + " |")
    print("| **total per step** | " + " | ".join(f"**{r['ms_per_step']:.3f}**" for r in result["runs"]) + " |")
    print("| particle-steps per second | " + " | ".join(f"{r['particle_steps_per_s'] / 1e6:.2f} M" for r in result["runs"]) + " |")
    if len(result["runs"]) > 1:
        base = result["runs"][0]["ms_per_step"]
        print("| speed-up over the first | " + " | ".join(f"{base / r['ms_per_step']:.2f}x" for r in result["runs"]) + " |")
    print()
    mem = result["memory"]
    print(f"memory: {mem['state_and_buffers_bytes_per_particle']:.0f} bytes per particle in state and buffers; "
          f"peak RSS {mem['peak_rss_mib']:.0f} MiB")
    if "startup_cold_s" in result:
        print(f"start-up to the first steps: cold compile {result['startup_cold_s']:.1f} s, "
              f"from numba's cache {result['startup_cached_s']:.1f} s")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(result, indent=2))
    print(f"JSON: {a.json}")


if __name__ == "__main__":
    main()

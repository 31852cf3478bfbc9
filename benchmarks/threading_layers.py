"""numba threading layers on a shared machine: time per step idle and with a competing process.

    python benchmarks/threading_layers.py [--case configs/splash.toml] [--steps 200]

Each variant runs in a fresh interpreter (the threading layer and the OpenMP wait
policy are fixed at start-up): it advances the case to --warm seconds, then times
--steps steps on 2 threads, once with the machine to itself and once while a busy
loop occupies one core (what a shared laptop or CI runner does to a solver).
OpenMP threads that spin-wait for each other stall when a core is taken away; the
passive wait policy makes them sleep at once, GOMP_SPINCOUNT after that many spins
(libgomp's default is 300000 without OMP_WAIT_POLICY). sphnb sets GOMP_SPINCOUNT=3000
unless the user set either (sphnb/__init__.py). Prints a table and writes JSON.
"""
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from common import parser, print_table, write_json  # noqa: E402

SNIPPET = """
import sys, time, tempfile
import numba as nb
from sphnb.case import load_case
from sphnb.solver import Simulation
case, warm, steps = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
with tempfile.TemporaryDirectory() as out:
    sim = Simulation.from_case(load_case(case), out_dir=out)
    sim.initialise()
    nb.set_num_threads(2)
    sim.advance(warm, 10**6)
    open(sys.argv[4], "w").close()  # ready: the parent may start the competitor
    time.sleep(0.5)
    t = time.perf_counter()
    s0 = sim.state.step
    sim.advance(1e9, steps)
    wall = time.perf_counter() - t
    print(nb.threading_layer(), 1e3 * wall / (sim.state.step - s0))
"""

VARIANTS = {
    "omp, libgomp's default spinning": {"NUMBA_THREADING_LAYER": "omp", "GOMP_SPINCOUNT": "300000"},
    "omp, OMP_WAIT_POLICY=passive": {"NUMBA_THREADING_LAYER": "omp", "OMP_WAIT_POLICY": "PASSIVE"},
    "omp, GOMP_SPINCOUNT=3000": {"NUMBA_THREADING_LAYER": "omp", "GOMP_SPINCOUNT": "3000"},
    "omp, GOMP_SPINCOUNT=30000": {"NUMBA_THREADING_LAYER": "omp", "GOMP_SPINCOUNT": "30000"},
    "workqueue": {"NUMBA_THREADING_LAYER": "workqueue"},
}


def measure(case, warm, steps, env_extra, contended):
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT", "NUMBA_THREADING_LAYER")}
    env.update(env_extra)
    ready = Path(f"/tmp/sphnb-threading-ready-{os.getpid()}")
    ready.unlink(missing_ok=True)
    proc = subprocess.Popen([sys.executable, "-c", SNIPPET, case, str(warm), str(steps), str(ready)], env=env,
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    burner = None
    try:
        while not ready.exists() and proc.poll() is None:
            time.sleep(0.05)
        if contended:
            burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        out, _ = proc.communicate()
    finally:
        if burner is not None:
            burner.kill()
            burner.wait()
        ready.unlink(missing_ok=True)
    if proc.returncode != 0:
        raise SystemExit(f"variant {env_extra} failed")
    layer, ms = out.split()[-2:]
    return layer, float(ms)


def main():
    ap = parser(__doc__, "threading_layers", case="configs/splash.toml", warm=0.45, steps=400)
    ap.add_argument("--repeat", type=int, default=3, help="runs per variant and load; the median is reported")
    ap.add_argument("--variants", default="", help="only the variants whose names contain one of these "
                                                   "'|'-separated texts, e.g. 'SPINCOUNT=3000|workqueue'")
    a = ap.parse_args()
    rows = []
    wanted = [w for w in a.variants.split("|") if w]
    for name, env in VARIANTS.items():
        if wanted and not any(w in name for w in wanted):
            continue
        idle, busy = [], []
        for _ in range(a.repeat):  # interleaved, so a slow spell of the machine hits both
            layer, ms = measure(a.case, a.warm, a.steps, env, contended=False)
            idle.append(ms)
            busy.append(measure(a.case, a.warm, a.steps, env, contended=True)[1])
        rows.append({"variant": name, "layer": layer, "idle_ms_per_step": float(np.median(idle)),
                     "contended_ms_per_step": float(np.median(busy)), "idle_runs": idle, "contended_runs": busy})
    print(f"case {a.case}, 2 threads, {a.steps} steps after t = {a.warm} s, median of {a.repeat} runs; "
          "contended = one busy-loop process alongside")
    print()
    print_table(["variant", "layer", "idle (ms/step)", "contended (ms/step)", "contended / idle"],
                [[r["variant"], r["layer"], f"{r['idle_ms_per_step']:.2f}", f"{r['contended_ms_per_step']:.2f}",
                  f"{r['contended_ms_per_step'] / r['idle_ms_per_step']:.1f}x"] for r in rows])
    write_json(a.json, {"case": a.case, "steps": a.steps, "rows": rows}, indent=2)


if __name__ == "__main__":
    main()

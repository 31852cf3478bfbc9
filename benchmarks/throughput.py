"""Throughput: particle-steps per second, time per phase, compile times, memory.

    python benchmarks/throughput.py                      # configs/splash.toml, 1 and 2 threads
    python benchmarks/throughput.py --case configs/splash_square.toml --steps 500
    python benchmarks/throughput.py --scaling            # 10 thousand to 1 million particles: cost per
                                                         # particle-step, bytes per particle, peak RSS
    python benchmarks/throughput.py --gather-against-once  # each Verlet pair pass in both forms
    python benchmarks/throughput.py --suite              # three cases x three resolutions,
                                                         # cost exponent, features on and off
    python benchmarks/throughput.py --against aaf0e54    # whole steps of this tree against a
                                                         # git revision, interleaved
    python benchmarks/throughput.py --dimensions         # the 2-D and 3-D splashes side by side: cost
                                                         # per neighbour interaction, bytes per particle,
                                                         # and a million 3-D particles stepping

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
from sphnb.options import WallModel  # noqa: E402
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


# A/B worker: one long-lived interpreter per source tree, warmed up once, that times whole
# steps on request, so the driver can alternate the two trees segment by segment (only one
# runs at a time) and a slow spell of the shared machine lands on both.
AB_WORKER = """
import sys, time, tempfile
sys.path.insert(0, sys.argv[1])
import numba as nb
from sphnb.case import load_case
from sphnb.solver import Simulation
tmp = tempfile.TemporaryDirectory()
sim = Simulation.from_case(load_case(sys.argv[2]), out_dir=tmp.name + "/run")
sim.initialise()
warm = float(sys.argv[3])
while sim.state.t < warm - 1e-12:
    if sim.advance(warm, 100000) >= 10:
        raise SystemExit("warm-up failed")
print("ready", sim.state.n, flush=True)
for line in sys.stdin:
    threads, steps = map(int, line.split())
    nb.set_num_threads(threads)
    step0 = sim.state.step
    t = time.perf_counter()
    sim.advance(1e9, steps)
    print(1e3 * (time.perf_counter() - t) / (sim.state.step - step0), flush=True)
"""


def source_tree(ref, into):
    """The project's files at git revision `ref`, unpacked into the folder `into`."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return Path(into)


def compare_against(a):
    """Whole-step time of this tree against git revision a.against on one case: both warmed
    up to the same simulated time, both compiled once beforehand (code loaded from numba's
    disk cache runs as fast or faster than code compiled in the same process, so the
    trees are timed as a user's second run sees them), then a.rounds alternating segments
    of a.steps steps per thread count."""
    threads = [int(t) for t in a.threads.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        trees = {a.against: source_tree(a.against, Path(tmp)), "this tree": ROOT}
        case = str(Path(a.case).resolve())
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba-cache"))
        for tree in trees.values():  # fill the cache: the timed workers load compiled code
            subprocess.run([sys.executable, "-c", STARTUP_SNIPPET.replace("import time, sys", "import time, sys; sys.path.insert(0, sys.argv[3])"),
                            case, str(Path(tmp) / "startup"), str(tree)], env=env, check=True,
                           capture_output=True, cwd=tmp)
        workers = {}
        for name, tree in trees.items():
            w = subprocess.Popen([sys.executable, "-c", AB_WORKER, str(tree), case, str(a.warm)], env=env, cwd=tmp,
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
            ready = w.stdout.readline().split()
            if not ready or ready[0] != "ready":
                raise SystemExit(f"the worker for {name} did not start")
            workers[name] = (w, int(ready[1]))
        times = {(name, th): [] for name in trees for th in threads}
        for _ in range(a.rounds):
            for th in threads:
                for name, (w, _) in workers.items():
                    w.stdin.write(f"{th} {a.steps}\n")
                    w.stdin.flush()
                    times[name, th].append(float(w.stdout.readline()))
        for w, _ in workers.values():
            w.stdin.close()
            w.wait()
    print(f"case {a.case}, warmed up to t = {a.warm} s; {a.rounds} alternating segments of {a.steps} steps "
          f"per tree and thread count; {os.cpu_count()} CPUs")
    print()
    print("| tree | particles | threads | best ms per step | median ms per step | best vs " + a.against + " |")
    print("|---|---|---|---|---|---|")
    rows = []
    for th in threads:
        base = min(times[a.against, th])
        for name, (_, n) in workers.items():
            ts = times[name, th]
            rows.append({"tree": name, "particles": n, "threads": th, "best_ms": min(ts), "median_ms": float(np.median(ts)),
                         "all_ms": ts})
            print(f"| {name} | {n} | {th} | {min(ts):.3f} | {np.median(ts):.3f} | {min(ts) / base:.3f} |")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps({"case": a.case, "against": a.against, "warm": a.warm, "rows": rows}, indent=2))
    print(f"JSON: {a.json}")


def median_ms(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * min(times)  # the least disturbed call: the machines are shared


FUSED = "fused pair loop (continuity, momentum, ST, XSPH)"  # the predictor-corrector's one pair pass
PAIR_PASSES = ("momentum pass (pressure, viscosity, ST, XSPH)", "continuity pass")  # Verlet's two
MOMENTS = "volume moments (g_i, B_i, grad v_i)"


def pair_loop_ms(phases):
    """The time of the pair passes that compute the rates, whichever integrator runs them."""
    return phases[FUSED] if FUSED in phases else phases[PAIR_PASSES[0]] + phases[PAIR_PASSES[1]]


def phase_times(sim, repeat):
    """Time of each compiled phase on the current state (ms per call)."""
    it, s, prm, g = sim.integrator, sim.state, sim.prm, sim.grid_params
    P, W = s.particles, s.work
    passes = it.passes
    S = it.fields(P, W)
    carried = (P.v, P.rho) if sim.features.verlet else (W.vh, W.rhoh)  # what the sort carries along
    out = {
        "neighbour grid (bin, sort, reorder)": median_ms(lambda: it.sort_particles(P, W, g, *carried), repeat),
        "equation of state": median_ms(lambda: it.equation_of_state(P, W, prm), repeat),
    }
    if sim.features.wall == WallModel.DUMMY:
        out["dummy wall pressure"] = median_ms(lambda: passes.wall_state(S, prm, g, (W.p, P.rho, W.c), W.nbr), repeat)
    f = sim.features
    if f.volume_moments:
        out[MOMENTS] = median_ms(lambda: passes.volume_moments(S, prm, g, (W.moments,), W.nbr), repeat)
    if f.verlet:  # the default integrator's passes (integrate.make_integrator): continuity each pair once
        out[PAIR_PASSES[0]] = median_ms(lambda: passes.momentum_rates(S, prm, g, (P.acc, P.drift), W.nbr),
                                        repeat)
        out[PAIR_PASSES[1]] = median_ms(lambda: passes.continuity_once(S, prm, g, (P.drho,), W.nbr, W.schedule),
                                        repeat)
    else:
        out[FUSED] = median_ms(lambda: passes.fluid_rates(S, prm, g, (P.drho, P.acc, P.drift), W.nbr), repeat)
    if hasattr(passes, "surface_force"):
        out["surface force (CSF)"] = median_ms(lambda: passes.surface_force(S, prm, g, (P.acc,), W.nbr), repeat)
    if sim.features.shepard:
        shep = median_ms(lambda: passes.shepard_density(S, prm, g, (np.zeros(P.x.shape[0]),), W.nbr), repeat)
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


def measure(case, threads_list, steps, warm, repeat, segments=1, warm_steps=0):
    """Advance `case` to `warm` seconds (then `warm_steps` steps more), then time phases and
    `steps` whole steps per thread count (the fastest of `segments` consecutive runs of
    `steps` steps)."""
    result = {"runs": []}
    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation.from_case(case, out_dir=Path(tmp) / "run")
        sim.initialise()
        nb.set_num_threads(max(threads_list))
        t = time.perf_counter()
        while sim.state.t < warm - 1e-12:  # reach the running flow (for the splash: after impact)
            status = sim.advance(warm, 100000)
            if status >= 10:
                raise SystemExit(f"the warm-up run failed with status {status}")
        if warm_steps and sim.advance(1e9, warm_steps) >= 10:
            raise SystemExit("the warm-up steps failed")
        result["threading_layer"] = nb.threading_layer()
        result["n_particles"] = sim.state.n
        result["n_fluid"] = int(np.count_nonzero(sim.state.kind == 0))
        result["neighbours_per_fluid_particle"] = neighbour_stats(sim)
        result["warm_up"] = {"t": warm, "steps": sim.state.step, "wall_s": time.perf_counter() - t}
        for threads in threads_list:
            nb.set_num_threads(threads)
            phases = phase_times(sim, repeat)
            walls = []
            for _ in range(segments):  # the least disturbed of a few segments: the machine is shared
                t = time.perf_counter()
                step0 = sim.state.step
                sim.advance(1e9, steps)
                walls.append(time.perf_counter() - t)
                n_steps = sim.state.step - step0
            wall = min(walls)
            per_step = 1e3 * wall / n_steps
            phases["integration, checks and the rest"] = max(per_step - sum(phases.values()), 0.0)
            result["runs"].append({
                "threads": threads, "steps": n_steps, "ms_per_step": per_step,
                "particle_steps_per_s": sim.state.n * n_steps / wall,
                "ns_per_particle_step": 1e9 * wall / (n_steps * sim.state.n),
                "ns_per_fluid_particle_step": 1e9 * wall / (n_steps * result["n_fluid"]), "phases_ms": phases,
            })
        state_bytes = sim.state.nbytes()
        result["memory"] = {"state_and_buffers_bytes_per_particle": state_bytes / sim.state.n,
                            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    return result


# (label, case file, overrides, warm-up time): three resolutions of each case
SUITE = [
    *[(f"splash dx={s:g}", "configs/splash.toml", [f"lattice.spacing={s}", "smoothing.ratio=1.84"], 0.45)
      for s in (0.04, 0.028, 0.02)],
    *[(f"splash_square dx={s:g}", "configs/splash_square.toml", [f"lattice.spacing={s}"], 0.45)
      for s in (0.04, 0.028, 0.02)],
    *[(f"dam_break dx={s:g}", "configs/dam_break.toml", [f"lattice.spacing={s}"], 0.1)
      for s in (0.02, 0.014, 0.01)],
]
# the splash with terms switched off: none of them is compiled in (sphnb.passes)
FEATURES = [
    ("all terms (AV, surface tension, XSPH)", []),
    ("no surface tension", ["physics.surface_tension=0"]),
    ("no surface tension, no XSPH", ["physics.surface_tension=0", "physics.xsph=0"]),
    ("no surface tension, no XSPH, no AV", ["physics.surface_tension=0", "physics.xsph=0", "physics.alpha=0"]),
]


def feature_comparison(threads, repeat, rounds=3):
    """Pair-loop time of the splash (the passes that compute the rates: phase_times,
    pair_loop_ms) with terms switched off, timed in interleaved rounds (the best of each variant
    over all rounds), so a slow spell of the machine does not land on one variant only."""
    sims = []
    tmp = tempfile.TemporaryDirectory()
    nb.set_num_threads(threads)
    for label, overrides in FEATURES:
        sim = Simulation.from_case(load_case(ROOT / "configs/splash.toml", overrides=overrides),
                                   out_dir=Path(tmp.name) / str(len(sims)))
        sim.initialise()
        sim.advance(0.45, 100000)
        sims.append((label, sim))
    best = {label: np.inf for label, _ in sims}
    for _ in range(rounds):
        for label, sim in sims:
            best[label] = min(best[label], pair_loop_ms(phase_times(sim, repeat)))
    tmp.cleanup()
    return [{"label": label, "threads": threads, "pair_loop_ms": best[label]} for label, _ in sims]


# particle counts from 10 thousand to 1 million: the square-lattice splash (a 2 m tank, 1 m pool
# and the paper's droplet) at spacings from 14 mm to 1.4 mm, the same h/dx, so the same
# neighbours per particle; every size starts from the lattice and is timed after SCALING_WARM steps
SCALING_SPACINGS = (0.014, 0.0078, 0.0044, 0.0025, 0.0014)
SCALING_WARM = 20


def measure_in_child(case, overrides, out, warm, warm_steps, steps, threads, repeat):
    """`measure` of one case in a fresh process (so that its peak RSS is its own), read back from
    the JSON that process writes to `out`."""
    cmd = [sys.executable, __file__, "--case", str(case), "--warm", str(warm), "--warm-steps", str(warm_steps),
           "--steps", str(steps), "--threads", threads, "--repeat", str(repeat), "--no-compile", "--json", str(out)]
    for o in overrides:
        cmd += ["--set", o]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return json.loads(Path(out).read_text())


def scaling(a):
    """Cost per particle-step and memory against size, one fresh process per size (so that the
    peak RSS is that size's own), at every thread count."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for dx in SCALING_SPACINGS:
            out = Path(tmp) / f"{dx}.json"
            n_estimate = 1.07e6 * (0.0014 / dx) ** 2  # 1.07 million particles at 1.4 mm
            steps = max(10, min(a.steps, int(4e6 / n_estimate)))  # a few seconds per size
            r = measure_in_child(ROOT / "configs/splash_square.toml", [f"lattice.spacing={dx}"], out, 0,
                                 SCALING_WARM, steps, a.threads, 5)
            for run in r["runs"]:
                rows.append({"spacing": dx, "n_particles": r["n_particles"], "n_fluid": r["n_fluid"],
                             "neighbours": r["neighbours_per_fluid_particle"], "threads": run["threads"],
                             "steps": run["steps"], "ms_per_step": run["ms_per_step"],
                             "ns_per_particle_step": run["ns_per_particle_step"],
                             "bytes_per_particle": r["memory"]["state_and_buffers_bytes_per_particle"],
                             "peak_rss_mib": r["memory"]["peak_rss_mib"]})
            print(f"  measured dx = {dx}: {r['n_particles']} particles", file=sys.stderr)
    print(f"square-lattice splash from the lattice, {SCALING_WARM} steps of warm-up; {os.cpu_count()} CPUs")
    print()
    print("| spacing (mm) | particles | neighbours | threads | steps | ms per step | ns per particle-step | vs smallest |"
          " bytes per particle | peak RSS (MiB) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    spread = {}
    for r in rows:
        base = next(b for b in rows if b["threads"] == r["threads"])["ns_per_particle_step"]
        print(f"| {1e3 * r['spacing']:.1f} | {r['n_particles']} | {r['neighbours']:.1f} | {r['threads']} | {r['steps']} |"
              f" {r['ms_per_step']:.2f} | {r['ns_per_particle_step']:.0f} | {r['ns_per_particle_step'] / base:.2f} |"
              f" {r['bytes_per_particle']:.0f} | {r['peak_rss_mib']:.0f} |")
    for th in sorted({r["threads"] for r in rows}):
        ns = [r["ns_per_particle_step"] for r in rows if r["threads"] == th]
        spread[th] = max(ns) / min(ns) - 1.0
        print(f"\n{th} thread(s): cost per particle-step spread over the sizes {100 * spread[th]:.0f} % "
              f"(max / min - 1)", end="")
    print()
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps({"rows": rows, "spread": spread, "cpus": os.cpu_count()}, indent=2))
    print(f"JSON: {a.json}")


# the 3-D splash at the spacing that gives about a million particles (805 thousand fluid,
# 225 thousand wall): it must fit and step on a workstation
MILLION_3D_SPACING = 0.0215
DIMENSION_CASES = [
    ("2-D splash (paper)", "configs/splash.toml", [], 0.45, 0),
    ("3-D splash", "configs/splash3d.toml", [], 0.45, 0),
    ("3-D splash, a million particles", "configs/splash3d.toml", [f"lattice.spacing={MILLION_3D_SPACING}"], 0.0, 5),
]


def interactions_per_step(r):
    """Fluid particle-neighbour pairs a step visits (each fluid particle's neighbours, per pass)."""
    return r["n_fluid"] * r["neighbours_per_fluid_particle"]


def dimensions(a):
    """The 2-D and 3-D splashes, one fresh process each (so each peak RSS is its own): time per
    step, particle-steps per second and the cost per neighbour interaction (a step's time over
    its fluid particles' neighbours), and memory per particle; then a million 3-D particles."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, case, overrides, warm, warm_steps in DIMENSION_CASES:
            out = Path(tmp) / f"{len(rows)}.json"
            big = warm == 0.0
            r = measure_in_child(ROOT / case, overrides, out, warm, warm_steps, 5 if big else a.steps, a.threads,
                                 2 if big else a.repeat)
            for run in r["runs"]:
                wall_per_step = run["ms_per_step"] * 1e-3
                rows.append({"case": label, "n_particles": r["n_particles"], "n_fluid": r["n_fluid"],
                             "neighbours": r["neighbours_per_fluid_particle"], "threads": run["threads"],
                             "steps": run["steps"], "ms_per_step": run["ms_per_step"],
                             "particle_steps_per_s": run["particle_steps_per_s"],
                             "ns_per_interaction": 1e9 * wall_per_step / interactions_per_step(r),
                             "bytes_per_particle": r["memory"]["state_and_buffers_bytes_per_particle"],
                             "peak_rss_mib": r["memory"]["peak_rss_mib"], "phases_ms": run["phases_ms"]})
            print(f"  measured {label}: {r['n_particles']} particles", file=sys.stderr)
    print(f"the splash in 2-D and 3-D, timed after the impact (the million: from the lattice); {os.cpu_count()} CPUs")
    print()
    print("| case | particles (fluid) | neighbours per fluid particle | threads | ms per step |"
          " M particle-steps/s | ns per neighbour interaction | vs 2-D | bytes per particle | peak RSS (MiB) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        base = next(b for b in rows if b["threads"] == r["threads"])["ns_per_interaction"]
        print(f"| {r['case']} | {r['n_particles']} ({r['n_fluid']}) | {r['neighbours']:.1f} | {r['threads']} |"
              f" {r['ms_per_step']:.1f} | {r['particle_steps_per_s'] / 1e6:.3f} | {r['ns_per_interaction']:.2f} |"
              f" {r['ns_per_interaction'] / base:.2f} | {r['bytes_per_particle']:.0f} | {r['peak_rss_mib']:.0f} |")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps({"rows": rows, "cpus": os.cpu_count()}, indent=2))
    print(f"JSON: {a.json}")


def gather_against_once(a):
    """Each of Verlet's pair passes in its two forms, the gather pass (every particle sums its
    neighbours) and the each-pair-once pass, on the running case: best of interleaved calls at
    every thread count. Run it twice after a change: the first run compiles the gather passes
    (the integrator does not use them), and code compiled in the timing process can run slower
    than the same code loaded from the cache."""
    threads = [int(t) for t in a.threads.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation.from_case(load_case(a.case, overrides=a.set), out_dir=Path(tmp) / "run")
        sim.initialise()
        while sim.state.t < a.warm - 1e-12:
            if sim.advance(a.warm, 100000) >= 10:
                raise SystemExit("the warm-up run failed")
        it, s, prm, g = sim.integrator, sim.state, sim.prm, sim.grid_params
        P, W, ps = s.particles, s.work, it.passes
        S = it.fields(P, W)
        it.prepare(P, W, prm, g, W.nbr)
        n, dim = P.x.shape
        drho, acc, xsph, moments = np.zeros(n), np.zeros((n, dim)), np.zeros((n, dim)), W.moments.copy()
        scratch = np.zeros((n, max(1, ps.scratch_columns["momentum_once"])))
        calls = {
            ("volume moments", "gather"): lambda: ps.volume_moments(S, prm, g, (moments,), W.nbr),
            ("volume moments", "once"): lambda: ps.moments_once(S, prm, g, (moments,), W.nbr, W.schedule),
            ("momentum", "gather"): lambda: ps.momentum_rates(S, prm, g, (acc, xsph), W.nbr),
            ("momentum", "once"): lambda: ps.momentum_once(S, prm, g, (acc, xsph, scratch), W.nbr, W.schedule),
            ("continuity", "gather"): lambda: ps.continuity_rates(S, prm, g, (drho,), W.nbr),
            ("continuity", "once"): lambda: ps.continuity_once(S, prm, g, (drho,), W.nbr, W.schedule),
        }
        best = {}
        for th in threads:
            nb.set_num_threads(th)
            for f in calls.values():
                f()
            for _ in range(a.rounds):
                for key, f in calls.items():
                    best[key + (th,)] = min(best.get(key + (th,), np.inf), median_ms(f, 5))
    names = ("volume moments", "momentum", "continuity")
    print(f"case {a.case} at t = {a.warm} s: {n} particles; best of {a.rounds} interleaved rounds (ms per call)")
    print()
    print("| pass | " + " | ".join(f"gather, {th} thread(s) | once, {th} thread(s) | once / gather" for th in threads) + " |")
    print("|---|" + "---|---|---|" * len(threads))
    for name in names + ("all three",):
        cells = []
        for th in threads:
            gt = sum(best[(k, "gather", th)] for k in names) if name == "all three" else best[(name, "gather", th)]
            ot = sum(best[(k, "once", th)] for k in names) if name == "all three" else best[(name, "once", th)]
            cells += [f"{gt:.2f}", f"{ot:.2f}", f"{ot / gt:.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps({"case": a.case, "warm": a.warm, "n_particles": n,
                                        "ms": [{"pass": k[0], "form": k[1], "threads": k[2], "ms": v}
                                               for k, v in best.items()]}, indent=2))
    print(f"JSON: {a.json}")


def cost_exponent(rows):
    """Slope of log(ms per step) against log(particles)."""
    n = np.log([r["n_particles"] for r in rows])
    t = np.log([r["ms_per_step"] for r in rows])
    return float(np.polyfit(n, t, 1)[0])


def run_suite(a):
    threads = [int(t) for t in a.threads.split(",")]
    out = {"cpus": os.cpu_count(), "numba": nb.__version__, "rows": [], "features": [], "exponents": {}}
    for label, path, overrides, warm in SUITE:
        r = measure(load_case(ROOT / path, overrides=overrides), threads, a.steps, warm, a.repeat, segments=3)
        for run in r["runs"]:
            out["rows"].append({"label": label, "family": label.split()[0], "threads": run["threads"],
                                "n_particles": r["n_particles"], "ms_per_step": run["ms_per_step"],
                                "particle_steps_per_s": run["particle_steps_per_s"],
                                "n_fluid": r["n_fluid"], "ns_per_particle_step": run["ns_per_particle_step"],
                                "ns_per_fluid_particle_step": run["ns_per_fluid_particle_step"],
                                "pair_loop_ms": pair_loop_ms(run["phases_ms"]),
                                "bytes_per_particle": r["memory"]["state_and_buffers_bytes_per_particle"]})
        print(f"  measured {label}", file=sys.stderr)
    out["features"] = feature_comparison(max(threads), a.repeat)
    fams = sorted({r["family"] for r in out["rows"]}, key=[r["family"] for r in out["rows"]].index)
    for fam in fams:
        for th in threads:
            rows = [r for r in out["rows"] if r["family"] == fam and r["threads"] == th]
            ns = [r["ns_per_fluid_particle_step"] for r in rows]
            out["exponents"][f"{fam}, {th} thread(s)"] = {
                "exponent": cost_exponent(rows), "cost_spread": max(ns) / min(ns) - 1.0}

    print(f"{out['cpus']} CPUs, numba {out['numba']}, {a.steps} steps timed per entry after the warm-up")
    print()
    print("| case | particles (fluid) | threads | ms per step | pair loop (ms) | M particle-steps/s |"
          " ns per fluid particle-step | bytes per particle |")
    print("|---|---|---|---|---|---|---|---|")
    for r in out["rows"]:
        print(f"| {r['label']} | {r['n_particles']} ({r['n_fluid']}) | {r['threads']} | {r['ms_per_step']:.3f} |"
              f" {r['pair_loop_ms']:.3f} | {r['particle_steps_per_s'] / 1e6:.2f} |"
              f" {r['ns_per_fluid_particle_step']:.0f} | {r['bytes_per_particle']:.0f} |")
    print()
    print("| case, threads | cost exponent (ms/step ~ N^k) | spread of cost per fluid particle-step |")
    print("|---|---|---|")
    for k, v in out["exponents"].items():
        print(f"| {k} | {v['exponent']:.3f} | {100 * v['cost_spread']:.0f} % |")
    print()
    base = out["features"][0]
    print(f"| splash (dx = 0.02), {base['threads']} threads | pair loop (ms) | vs all terms |")
    print("|---|---|---|")
    for f in out["features"]:
        print(f"| {f['label']} | {f['pair_loop_ms']:.3f} | {f['pair_loop_ms'] / base['pair_loop_ms']:.2f} |")
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(out, indent=2))
    print(f"JSON: {a.json}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default=str(ROOT / "configs/splash.toml"))
    ap.add_argument("--suite", action="store_true", help="the case x resolution suite and the feature comparison")
    ap.add_argument("--scaling", action="store_true",
                    help="cost per particle-step and memory from 10 thousand to 1 million particles")
    ap.add_argument("--gather-against-once", action="store_true",
                    help="each pair pass of the Verlet step as a gather pass and as an each-pair-once pass")
    ap.add_argument("--dimensions", action="store_true",
                    help="the 2-D and 3-D splashes: cost per neighbour interaction, memory, a million 3-D particles")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a case-file override")
    ap.add_argument("--warm-steps", type=int, default=0, help="steps more after --warm, before timing")
    ap.add_argument("--steps", type=int, default=300, help="steps timed per thread count")
    ap.add_argument("--warm", type=float, default=0.45, help="simulated time advanced before timing (s)")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--against", metavar="REF", help="time whole steps against git revision REF, interleaved")
    ap.add_argument("--rounds", type=int, default=12, help="alternating segments per tree with --against; interleaved rounds with --gather-against-once")
    ap.add_argument("--no-compile", action="store_true", help="skip the cold/cached start-up measurement")
    ap.add_argument("--json", default=None, help="default benchmarks/results/throughput.json (suite.json with --suite)")
    a = ap.parse_args()
    if a.json is None:
        a.json = str(ROOT / "benchmarks/results" / ("suite.json" if a.suite else "scaling.json" if a.scaling else
                                                     "gather_against_once.json" if a.gather_against_once else
                                                     "against.json" if a.against else
                                                     "dimensions.json" if a.dimensions else "throughput.json"))
    if a.against:
        return compare_against(a)
    if a.suite:
        return run_suite(a)
    if a.scaling:
        return scaling(a)
    if a.gather_against_once:
        return gather_against_once(a)
    if a.dimensions:
        return dimensions(a)

    case = load_case(a.case, overrides=a.set)
    result = {"case": a.case, "machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
              "numba": nb.__version__, "numpy": np.__version__}
    result.update(measure(case, [int(t) for t in a.threads.split(",")], a.steps, a.warm, a.repeat,
                          warm_steps=a.warm_steps))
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

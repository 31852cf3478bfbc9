"""sphnb against PySPH 1.0b2 on PySPH's own 2-D dam break (pysph/examples/dam_break_2d.py).

    python benchmarks/peers.py [--threads 1,2] [--repeats 3] [--venv PATH] [--skip-pysph]
                               [--out benchmarks/results/peers.json]

PySPH is built from source into a cached virtual environment on first use (default
~/.cache/sphnb-peers/pysph-1.0b2; a few minutes) and reused while it imports pysph. Without
a working C compiler, or when the build fails, one line says why and where the build log
is, and the sphnb half still runs.

sphnb runs benchmarks/cases/pysph_dam_break_2d.toml (the example's column, tank, spacing,
h/dx, sound speed; sphnb's default scheme) and PySPH runs the example's DamBreak2D with its
defaults (wcsph scheme) through a small driver, both to t = 0.85 s. After one untimed
warm-up of each (numba and PySPH compile their code into their caches on first use), the
timed runs alternate sphnb, PySPH, sphnb, PySPH ... at each thread count, each a fresh
subprocess; the thread count goes to both in NUMBA_NUM_THREADS and OMP_NUM_THREADS (PySPH
runs with OpenMP on).

What is timed:
  * time to solution: the wall time of the whole subprocess (interpreter start, imports,
    set-up, the run, the output), measured by this script;
  * the loop: for sphnb the stepping time that `sphnb run` prints (its event loop, with the
    few frames and the final checkpoint); for PySPH `app.solve()` alone.
Reported per code and thread count: median and min over the repeats of both, the particle
counts, the steps, fluid particle-steps per second of the loop, and the surge front
Z = x/a against T = t sqrt(2g/a) at T = 1, 2, 3 and at the end, beside Martin & Moyce
(1952). The front is the largest x of the fluid within max(2 dx, 0.05 a) of the floor plus
half a spacing, measured from the wall face, as sphnb.validation.dam_break_metrics does.

Caveats: the machine is shared and loaded, so single times are noisy; compare the ratios
of interleaved runs, which the load hits alike, more than absolute times. The two codes
solve different discretisations (schemes, walls, time-step rules), so their step counts
and fronts differ.
"""
import argparse
import hashlib
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphnb import references as ref  # noqa: E402
from sphnb.case import load_case  # noqa: E402
from sphnb.options import FLUID  # noqa: E402
from sphnb.output import list_frames, read_frame, read_run_attrs  # noqa: E402

CASE = ROOT / "benchmarks/cases/pysph_dam_break_2d.toml"
WORK = ROOT / "runs/peers"  # git-ignored
PYSPH_VERSION = "1.0b2"
DEFAULT_VENV = Path.home() / ".cache/sphnb-peers" / f"pysph-{PYSPH_VERSION}"
BUILD_DEPS = ["setuptools", "wheel", "numpy", "cython", "mako", "cyarray", "compyle", "pytools", "beaker"]
END_TIME = 0.85
SAMPLE_T = (1.0, 2.0, 3.0)  # T = t sqrt(2g/a) at which the front is compared
# PySPH's innermost wall rows lie at x = 0 and y = 0 and its fluid starts one spacing
# inside them; the wall face is taken half a spacing inside (sphnb's face is at 0).
PYSPH_FACE = 0.015

# Runs in the PySPH venv: argv[1] is a JSON object of the options below.
DRIVER = r'''
import json, sys, time
from pysph.examples import dam_break_2d as example

opts = json.loads(sys.argv[1])


class Sampled(example.DamBreak2D):
    """The example, recording the fluid's positions at the first step past each sample time."""
    samples = []

    def post_step(self, solver):
        t = solver.t + solver.dt  # the solver advances t after the post-step callbacks
        if len(self.samples) < len(opts["sample_times"]) and t >= opts["sample_times"][len(self.samples)]:
            fluid = self.particles[0]
            self.samples.append({"t": t, "x": fluid.x.tolist(), "y": fluid.y.tolist()})


app = Sampled(fname="dam_break_2d", output_dir=opts["out"])
app.setup(["--tf", str(opts["tf"]), "--openmp", "--disable-output", "-q", "--directory", opts["out"]])
start = time.perf_counter()
app.solve()
solve_s = time.perf_counter() - start
fluid, wall = app.particles
out = {"solve_s": solve_s, "steps": app.solver.count, "t": app.solver.t, "n_fluid": fluid.get_number_of_particles(),
       "n_wall": wall.get_number_of_particles(), "final": {"x": fluid.x.tolist(), "y": fluid.y.tolist()},
       "samples": app.samples, "h_mean": float(fluid.h.mean()),
       "params": {"scheme": app.options.scheme, "dx": app.dx, "hdx": app.hdx, "h": app.h, "c0": example.co,
                  "alpha": example.alpha, "gamma": example.gamma, "cfl": app.options.cfl,
                  "container": [example.container_width, example.container_height],
                  "column": [example.fluid_column_width, example.fluid_column_height],
                  "openmp": "--openmp" in app.args, "kernel": type(app.solver.kernel).__name__,
                  "integrator": type(app.solver.integrator).__name__}}
print("PEERS_RESULT " + json.dumps(out))
'''


# ------------------------------------------------------------------ PySPH's venv


def imports_pysph(python):
    return python.exists() and subprocess.run([str(python), "-c", "import pysph.examples.dam_break_2d"],
                                              capture_output=True).returncode == 0


def logged(cmd, log):
    """Run cmd with its output appended to the open log; True if it succeeded."""
    log.write("$ " + " ".join(cmd) + "\n")
    log.flush()
    return subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT).returncode == 0


def compiler_problem(log):
    """Why no C compiler works here, or None: builds a one-line C file with $CC (default cc)."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc.split()[0]) is None:
        return f"no C compiler ({cc} not found)"
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "t.c"
        src.write_text("int main(void) { return 0; }\n")
        ok = logged(cc.split() + [str(src), "-o", str(Path(tmp) / "t")], log)
    return None if ok else f"the C compiler does not work ({cc} failed on a one-line C file)"


def install_pysph(venv, log_path):
    """The venv's python with PySPH importable, or (None, reason); the build output goes to log_path."""
    python = Path(venv) / "bin" / "python"
    if imports_pysph(python):
        return python, None
    steps = [([sys.executable, "-m", "venv", str(venv)], "cannot create the virtual environment"),
             ([str(python), "-m", "pip", "install", *BUILD_DEPS], "installing the build dependencies failed"),
             ([str(python), "-m", "pip", "install", "--no-build-isolation", f"pysph=={PYSPH_VERSION}"],
              f"building pysph {PYSPH_VERSION} failed")]
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log:
        problem = compiler_problem(log)
        if problem:
            return None, problem
        print(f"peers: building PySPH {PYSPH_VERSION} into {venv} (a few minutes; log {log_path})", flush=True)
        for cmd, failure in steps:
            if not logged(cmd, log):
                return None, failure
    return (python, None) if imports_pysph(python) else (None, "pysph does not import after the build")


# ------------------------------------------------------------------ the runs


def thread_env(threads):
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    env.pop("PYTHONPATH", None)
    return env


def timed(cmd, env, cwd):
    start = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    return time.perf_counter() - start, proc


def front(x, y, face, a, dx):
    """Z = x/a of the surge front: the largest x near the floor, plus half a spacing, from the wall face."""
    x, y = np.asarray(x) - face, np.asarray(y) - face
    bottom = y < max(2 * dx, 0.05 * a)
    return float((x[bottom].max() + 0.5 * dx) / a) if np.any(bottom) else 0.0


def reference_front(T):
    """Martin & Moyce's Z at T, or None outside their data."""
    ts, zs = ref.MARTIN_MOYCE_FRONT_T, ref.MARTIN_MOYCE_FRONT_Z
    return float(np.interp(T, ts, zs)) if ts[0] <= T <= ts[-1] else None


def front_points(samples, face, a, dx):
    """[{T, Z, Z_martin_moyce}] of (t, x, y) samples."""
    scale = math.sqrt(2 * ref.G / a)
    return [{"T": t * scale, "Z": front(x, y, face, a, dx), "Z_martin_moyce": reference_front(t * scale)}
            for t, x, y in samples]


def sphnb_sources():
    """A digest of sphnb's sources: the other engineer may change them during the benchmark."""
    digest = hashlib.sha1()
    for path in sorted((ROOT / "sphnb").rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def run_sphnb(threads, geometry, end_time=None):
    out = WORK / f"sphnb_{threads}"
    sources = sphnb_sources()
    cmd = [str(Path(sys.executable).parent / "sphnb"), "run", str(CASE), "--out", str(out), "--overwrite"]
    cmd += ["--end-time", str(end_time)] if end_time else []
    wall, proc = timed(cmd, thread_env(threads), ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"sphnb run failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    done = re.search(r"finished t = (\S+) s in (\d+) steps, (\S+) s wall", proc.stdout)
    path = out / "pysph_dam_break_2d.h5"
    samples = []
    for name, t, _ in list_frames(path)[1:]:
        f = read_frame(path, name)
        fluid = f["kind"] == FLUID
        samples.append((t, f["x"][fluid, 0], f["x"][fluid, 1]))
    points = front_points(samples, 0.0, *geometry)
    attrs = read_run_attrs(path)
    return {"code": "sphnb", "threads": threads, "process_s": wall, "loop_s": float(done.group(3)),
            "steps": int(done.group(2)), "t_end": float(done.group(1)), "n_fluid": int(attrs["n_fluid"]),
            "n_wall": int(attrs["n_particles"] - attrs["n_fluid"]),
            "recompiled": "compiling this case's feature set" in proc.stdout, "sphnb_sources": sources,
            "fronts": points[:-1], "front_end": points[-1]}


def run_pysph(python, threads, geometry, tf=END_TIME):
    out = WORK / f"pysph_{threads}"
    out.mkdir(parents=True, exist_ok=True)
    scale = math.sqrt(2 * ref.G / geometry[0])
    opts = {"tf": tf, "out": str(out), "sample_times": [T / scale for T in SAMPLE_T if T / scale < tf]}
    wall, proc = timed([str(python), "-c", DRIVER, json.dumps(opts)], thread_env(threads), out)
    line = next((s for s in proc.stdout.splitlines() if s.startswith("PEERS_RESULT ")), None)
    if proc.returncode != 0 or line is None:
        (WORK / "pysph_run.log").write_text(proc.stdout + proc.stderr)
        last = ([s for s in (proc.stderr or proc.stdout).splitlines() if s.strip()] or ["no output"])[-1]
        raise RuntimeError(f"the PySPH run failed (exit {proc.returncode}: {last.strip()}); "
                           f"see {WORK / 'pysph_run.log'}")
    r = json.loads(line[len("PEERS_RESULT "):])
    samples = [(s["t"], s["x"], s["y"]) for s in r["samples"]] + [(r["t"], r["final"]["x"], r["final"]["y"])]
    points = front_points(samples, PYSPH_FACE, *geometry)
    return {"code": "pysph", "threads": threads, "process_s": wall, "loop_s": r["solve_s"], "steps": r["steps"],
            "t_end": r["t"], "n_fluid": r["n_fluid"], "n_wall": r["n_wall"], "fronts": points[:-1],
            "front_end": points[-1], "h_mean": r["h_mean"], "params": r["params"]}


# ------------------------------------------------------------------ the report


def summarise(runs, code, threads):
    rs = [r for r in runs if r["code"] == code and r["threads"] == threads]
    if not rs:
        return None
    proc, loop = [r["process_s"] for r in rs], [r["loop_s"] for r in rs]
    last = rs[-1]
    return {"code": code, "threads": threads, "repeats": len(rs), "process_s_median": float(np.median(proc)),
            "process_s_min": min(proc), "loop_s_median": float(np.median(loop)), "loop_s_min": min(loop),
            "n_fluid": last["n_fluid"], "n_wall": last["n_wall"], "steps": last["steps"],
            "fluid_particle_steps_per_s": last["n_fluid"] * last["steps"] / float(np.median(loop)),
            "fronts": last["fronts"], "front_end": last["front_end"]}


def fronts_text(s):
    def one(p):
        mm = f"{p['Z_martin_moyce']:.2f}" if p["Z_martin_moyce"] is not None else "n/a"
        return f"{p['Z']:.2f} ({mm})"
    return " / ".join(one(p) for p in s["fronts"]) + f" / {s['front_end']['Z']:.2f} at T = {s['front_end']['T']:.2f}"


def table(summaries, ratios, tank_z):
    lines = [f"Front Z = x/a; the tank's far wall is at Z = {tank_z:g}; Martin & Moyce's data end at "
             f"T = {ref.MARTIN_MOYCE_FRONT_T[-1]:g}.", "","| code | threads | fluid + wall particles | steps | process s, median (min) | loop s, median (min) "
             "| fluid particle-steps/s | front Z at T = 1 / 2 / 3 (Martin & Moyce) / end |",
             "|---|---|---|---|---|---|---|---|"]
    for s in summaries:
        lines.append(f"| {s['code']} | {s['threads']} | {s['n_fluid']} + {s['n_wall']} | {s['steps']} "
                     f"| {s['process_s_median']:.1f} ({s['process_s_min']:.1f}) "
                     f"| {s['loop_s_median']:.1f} ({s['loop_s_min']:.1f}) | {s['fluid_particle_steps_per_s']:.3g} "
                     f"| {fronts_text(s)} |")
    if ratios:
        lines += ["", "| threads | sphnb / PySPH, time to solution | sphnb / PySPH, loop | PySPH / sphnb (speed-up) |",
                  "|---|---|---|---|"]
        lines += [f"| {r['threads']} | {r['process_ratio']:.3f} | {r['loop_ratio']:.3f} "
                  f"| {1 / r['process_ratio']:.2f}x |" for r in ratios]
    return "\n".join(lines)


def git_state():
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    return {"commit": git("rev-parse", "HEAD"), "sphnb_dirty": bool(git("status", "--porcelain", "sphnb"))}


def interleaved(pysph, threads, repeats, geometry):
    """The timed runs: sphnb, PySPH, sphnb, PySPH ... at each thread count. A failing PySPH
    run ends the PySPH half (returned as the reason); the sphnb half goes on."""
    runs, discarded, reason = [], [], None
    for n in threads:
        for k in range(repeats):
            for code in ("sphnb", "pysph") if pysph else ("sphnb",):
                before = os.getloadavg()[0]
                try:
                    r = run_sphnb(n, geometry) if code == "sphnb" else run_pysph(pysph, n, geometry)
                    if r.get("recompiled"):  # numba's cache was invalidated: time it again, compiled
                        print(f"peers: sphnb recompiled ({r['process_s']:.1f} s); running it again", flush=True)
                        discarded.append(dict(r, repeat=k))
                        r = run_sphnb(n, geometry)
                except RuntimeError as err:
                    if code == "sphnb":
                        raise
                    print(f"peers: PySPH unavailable: {err}", flush=True)
                    pysph, reason = None, str(err)
                    continue
                runs.append(dict(r, repeat=k, load_before=before, load_after=os.getloadavg()[0]))
                print(f"peers: {code} {n} thread(s), repeat {k + 1}/{repeats}: {r['process_s']:.1f} s process, "
                      f"{r['loop_s']:.1f} s loop, {r['steps']} steps", flush=True)
    return runs, discarded, reason


def speed_ratios(runs, threads):
    out = []
    for n in threads:
        s, p = summarise(runs, "sphnb", n), summarise(runs, "pysph", n)
        if s and p:
            out.append({"threads": n, "process_ratio": s["process_s_median"] / p["process_s_median"],
                        "loop_ratio": s["loop_s_median"] / p["loop_s_median"]})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--venv", type=Path, default=DEFAULT_VENV)
    ap.add_argument("--skip-pysph", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/peers.json")
    a = ap.parse_args()
    threads = [int(n) for n in a.threads.split(",")]
    case = load_case(CASE)
    geometry = (case.fluids[0].upper[0] - case.fluids[0].lower[0], case.nearest_spacing)  # a, dx
    pysph, reason = None, "skipped (--skip-pysph)"
    if not a.skip_pysph:
        log_path = WORK / "pysph_build.log"
        pysph, reason = install_pysph(a.venv, log_path)
        if pysph is None:
            print(f"peers: PySPH unavailable: {reason}; see {log_path}", flush=True)
    warmup = {"sphnb_s": run_sphnb(threads[0], geometry, end_time=0.01)["process_s"]}
    if pysph:
        try:
            warmup["pysph_s"] = run_pysph(pysph, threads[0], geometry, tf=0.005)["process_s"]
        except RuntimeError as err:
            print(f"peers: PySPH unavailable: {err}", flush=True)
            pysph, reason = None, str(err)
    print(f"peers: warm-up (untimed; includes compiling) {', '.join(f'{k} {v:.1f}' for k, v in warmup.items())}",
          flush=True)
    runs, discarded, failed = interleaved(pysph, threads, a.repeats, geometry)
    if len({r["sphnb_sources"] for r in runs if r["code"] == "sphnb"}) > 1:
        print("peers: warning: sphnb's sources changed during the benchmark (see sphnb_sources in the runs)")
    pysph, reason = (None, failed) if failed else (pysph, reason)
    summaries = [s for n in threads for c in ("sphnb", "pysph") if (s := summarise(runs, c, n))]
    ratios = speed_ratios(runs, threads)
    print(table(summaries, ratios, case.tank.width / geometry[0]))
    pysph_params = next((r["params"] for r in runs if r["code"] == "pysph"), None)
    result = {"case": str(CASE.relative_to(ROOT)), "end_time": END_TIME, "sample_T": SAMPLE_T,
              "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
              "git": git_state(), "pysph": {"version": PYSPH_VERSION, "available": pysph is not None,
                                            "reason": None if pysph else reason, "venv": str(a.venv),
                                            "example_parameters": pysph_params},
              "timed": {"process_s": "wall time of the whole subprocess",
                        "loop_s": "sphnb: the stepping time `sphnb run` prints; PySPH: app.solve()"},
              "warmup": warmup, "summary": summaries, "ratios": ratios, "runs": runs,
              "discarded_recompiled_runs": discarded}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()

"""Kill-and-resume trials: SIGKILL a real `sphnb run` at random moments, resume, compare.

    python benchmarks/kill_resume.py [--trials 20] [--seed 1]

A reference run of the coarse splash (dx = 0.04 m) to --end seconds, with a checkpoint
every 0.002 s (about every 10 steps, so that many kills land inside a checkpoint
write), gives the final state. Each trial starts the same run, kills it with SIGKILL
after a random wall time, then checks that the newest checkpoint on disk loads and
that `sphnb resume` finishes the run with a final state bit-identical to the
reference. Prints the tally and writes JSON.
"""
import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sphnb.output import CheckpointError, load_checkpoint  # noqa: E402

SETTINGS = ["lattice.spacing=0.04", "smoothing.ratio=1.84", "output.times=[]", "output.interval=0.01",
            "output.checkpoint_interval=0.002"]


def sphnb(*args, **kw):
    return [sys.executable, "-m", "sphnb.cli", *map(str, args)]


def command(out, end):
    cmd = sphnb("run", ROOT / "configs/splash.toml", "--out", out, "--end-time", end, "-q", "--threads", "2")
    for s in SETTINGS:
        cmd += ["--set", s]
    return cmd


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--end", type=float, default=0.4)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/kill_resume.json"))
    a = ap.parse_args()
    rng = random.Random(a.seed)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        subprocess.run(command(tmp / "ref", a.end), check=True, env=env, cwd=ROOT)
        full_wall = time.perf_counter() - t0
        ref, ref_attrs = load_checkpoint(tmp / "ref" / "checkpoint.h5")
        tally = {"trials": 0, "killed_before_first_checkpoint": 0, "finished_before_kill": 0,
                 "checkpoint_loaded": 0, "resumed_identical": 0, "failures": []}
        for k in range(a.trials):
            out = tmp / f"trial{k}"
            delay = rng.uniform(0.3, full_wall)
            proc = subprocess.Popen(command(out, a.end), env=env, cwd=ROOT, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
            time.sleep(delay)
            finished = proc.poll() is not None
            if not finished:
                proc.send_signal(signal.SIGKILL)
            proc.wait()
            tally["trials"] += 1
            if finished:
                tally["finished_before_kill"] += 1
            ck = out / "checkpoint.h5"
            if not ck.exists():
                tally["killed_before_first_checkpoint"] += 1
                continue
            try:
                _, attrs = load_checkpoint(ck)
                tally["checkpoint_loaded"] += 1
            except CheckpointError as err:
                tally["failures"].append(f"trial {k}: checkpoint refused: {err}")
                continue
            if attrs["t"] < a.end - 1e-12:  # a run killed after its last checkpoint needs no resume
                r = subprocess.run(sphnb("resume", ck, "--end-time", a.end, "-q", "--threads", "2"), env=env,
                                   cwd=ROOT, capture_output=True, text=True)
                if r.returncode != 0:
                    tally["failures"].append(f"trial {k}: resume failed: {r.stderr.strip()[-300:]}")
                    continue
            else:
                tally["complete_at_kill"] = tally.get("complete_at_kill", 0) + 1
            final, fattrs = load_checkpoint(ck)
            same = set(final) == set(ref) and all(np.array_equal(final[n], ref[n]) for n in ref)
            if not same:
                print("differs:", fattrs["t"], fattrs["step"], ref_attrs["t"], ref_attrs["step"],
                      [n for n in ref if not np.array_equal(final[n], ref[n])])
            if same:
                tally["resumed_identical"] += 1
            else:
                tally["failures"].append(f"trial {k}: resumed state differs (killed at t = {attrs['t']:.4f} s)")
            print(f"trial {k:3d}: kill after {delay:5.2f} s wall, checkpoint t = {attrs['t']:.4f} s, "
                  f"resume {'identical' if same else 'DIFFERS'}", flush=True)
    print()
    print("| trials | killed before the first checkpoint | process had finished | final checkpoint already written |"
          " checkpoint loaded | final state bit-identical | failures |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {tally['trials']} | {tally['killed_before_first_checkpoint']} | {tally['finished_before_kill']} | "
          f"{tally.get('complete_at_kill', 0)} | {tally['checkpoint_loaded']} | {tally['resumed_identical']} | "
          f"{len(tally['failures'])} |")
    for f in tally["failures"]:
        print("  " + f)
    Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    Path(a.json).write_text(json.dumps(tally, indent=1))
    print(f"JSON: {a.json}")
    sys.exit(1 if tally["failures"] else 0)


if __name__ == "__main__":
    main()

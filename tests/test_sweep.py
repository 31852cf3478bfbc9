"""Sweeps (sphnb.sweep, sphnb.sweep_runner): sweep files, their runs on a real local Dask cluster
(2 workers, 1 thread each), skipping finished runs, resuming interrupted ones, recording failures."""
import json
import os

import pytest
from click.testing import CliRunner

from sphnb.cli import main
from sphnb.output import load_checkpoint
from sphnb.solver import Simulation
from sphnb.sweep import SweepError, load_sweep, points, variant_case, variants
from sphnb.sweep_runner import RESULT, VARIANT, observed_order, run_sweep

from conftest import same_state

# the coarse splash for 0.05 s (about 50 steps), whose code other tests compile too
BASE = ('["lattice.spacing=0.04", "smoothing.ratio=1.84", "time.end=0.05", "output.times=[]", '
        '"output.interval=0.025"]')
METRICS = '["steps", "wall_time", "loop_time", "drift:mass", "max:kinetic_energy", "final:t"]'


def sweep_file(tmp_path, axes, name="small", extra=""):
    text = (f'[sweep]\nname = "{name}"\ncase = "splash"\nset = {BASE}\nmetrics = {METRICS}\n'
            f'directory = "{tmp_path / name}"\n{extra}\n' + axes)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


C0_AXIS = '[[axis]]\nkey = "physics.c0"\nvalues = [1.5, 30.0, 36.5262]\n'


@pytest.mark.parametrize("text, message", [
    ('[sweep]\ncase = "splash"\nspeed = 2\n', "sweep.speed: unknown key"),
    ('[[axis]]\nkey = "physics.c0"\nvalues = [1]\n', "the [sweep] table is missing"),
    ('[sweep]\ncase = "nowhere.toml"\n', "sweep.case: 'nowhere.toml': no such case file"),
    ('[sweep]\ncase = "splash"\ncombine = "zip"\n[[axis]]\nkey = "physics.c0"\nvalues = [1, 2]\n'
     '[[axis]]\nkey = "physics.alpha"\nvalues = [0.1]\n', "zipped axes must have as many values each (2, 1)"),
    ('[sweep]\ncase = "splash"\nmetrics = ["depth"]\n', "sweep.metrics: 'depth' is not a metric"),
    ('[sweep]\ncase = "splash"\nmetrics = ["validation:nothing.x"]\n', "no validation case 'nothing'"),
    ('[sweep]\ncase = "splash"\nset = ["smoothing.ratio=1.84"]\n[[axis]]\nkey = "lattice.spacing"\n'
     'values = [0.04, -1.0]\n', "run 1 (lattice.spacing=-1.0): "),
    ('[sweep]\ncase = "splash"\n[[axis]]\nkeys = ["physics.c0", "physics.alpha"]\nvalues = [[1.0]]\n',
     "axis[0].values: each value must be a list of 2"),
    ('[sweep]\ncase = "splash"\n[[axis]]\nkey = "physics.c0"\nvalues = [1]\n[[axis]]\nkey = "physics.c0"\nvalues = [2]\n',
     "physics.c0 is set by two axes"),
    ('[sweep\n', "not valid TOML"),
])
def test_a_bad_sweep_file_gets_a_one_line_error_naming_it_and_the_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SweepError) as err:
        load_sweep(path)
    assert message in str(err.value) and str(err.value).startswith(str(path)) and "\n" not in str(err.value)
    for command in ("check", "sweep") if text.startswith("[sweep]\n") else ("sweep",):  # else check reads a case
        result = CliRunner().invoke(main, [command, str(path)])
        assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output


def test_axes_combine_as_a_product_or_zipped(tmp_path):
    axes = ('[[axis]]\nkey = "physics.alpha"\nvalues = [0.01, 0.02]\n'
            '[[axis]]\nkeys = ["physics.xsph", "physics.shepard_interval"]\nvalues = [[0.1, 10], [0.2, 20]]\n')
    product = load_sweep(sweep_file(tmp_path, axes, "product", 'repeats = 2'))
    assert len(points(product)) == 4 and len(variants(product)) == 8
    assert variants(product)[0].directory.name == "000-r0" and variants(product)[1].digest == variants(product)[0].digest
    zipped = load_sweep(sweep_file(tmp_path, axes, "zipped", 'combine = "zip"'))
    assert points(zipped) == [(("physics.alpha", 0.01), ("physics.xsph", 0.1), ("physics.shepard_interval", 10)),
                              (("physics.alpha", 0.02), ("physics.xsph", 0.2), ("physics.shepard_interval", 20))]
    case = variant_case(zipped, variants(zipped)[1])
    assert case.physics.alpha == 0.02 and case.physics.shepard_interval == 20 and case.time.end == 0.05
    assert len({v.digest for v in variants(product)}) == 4  # the key follows the resolved case


def test_check_lists_the_runs_and_their_cost(tmp_path):
    result = CliRunner().invoke(main, ["check", str(sweep_file(tmp_path, C0_AXIS))])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert lines[0].startswith("sweep         small: 3 runs of ") and "physics.c0=30.0: 3481 particles" in result.output
    assert lines[-1].startswith("cost          about")


def test_observed_order_of_a_resolution_ladder():
    assert observed_order([0.04, 0.02, 0.01], [1.0 + 0.04 ** 2, 1.0 + 0.02 ** 2, 1.0 + 0.01 ** 2]) == pytest.approx(2.0)
    assert observed_order([0.04, 0.03, 0.01], [1, 2, 3]) is None  # no constant ratio


def test_a_sweep_on_a_local_cluster_records_failures_skips_what_is_done_and_resumes(tmp_path):
    """Three runs on 2 workers: the one at c0 = 1.5 m/s fails at its first step and is recorded
    with its message while the others finish; the table holds every run; a second sweep runs
    nothing; a run interrupted after its checkpoint resumes from it, to the bits of the run made
    in one go."""
    path = sweep_file(tmp_path, C0_AXIS)
    sweep = load_sweep(path)
    rows = run_sweep(sweep, workers=2, echo=lambda line: None)
    assert [r["status"] for r in rows] == ["failed", "ok", "ok"]
    assert "density above the sane bound" in rows[0]["message"]
    for r in rows[1:]:
        m = r["metrics"]
        assert m["steps"] > 30 and m["drift:mass"] == 0.0 and m["final:t"] == pytest.approx(0.05) and m["loop_time"] > 0
    table = json.loads((sweep.directory / "results.json").read_text())["rows"]
    assert [r["physics.c0"] for r in table] == [1.5, 30.0, 36.5262]
    assert (sweep.directory / "results.csv").read_text().count("\n") == 4
    assert (sweep.directory / "plots" / "steps_vs_physics_c0.png").is_file()

    stamps = [os.stat(v.directory / RESULT).st_mtime_ns for v in variants(sweep)]
    said = []
    run_sweep(sweep, workers=2, echo=said.append)
    assert said[0] == "sweep small: 3 runs, 3 already done, 0 to run"
    assert stamps == [os.stat(v.directory / RESULT).st_mtime_ns for v in variants(sweep)]

    # interrupt the last run after its checkpoint at 0.025 s: what a killed worker leaves
    last = variants(sweep)[2]
    whole, _ = load_checkpoint(last.directory / "checkpoint.h5")
    (last.directory / RESULT).unlink()
    part = Simulation.from_case(variant_case(sweep, last), out_dir=last.directory)
    part.run(t_end=0.025, overwrite=True)
    (last.directory / VARIANT).write_text(json.dumps({"digest": last.digest}))
    rows = run_sweep(sweep, workers=2, echo=lambda line: None)
    assert rows[2]["status"] == "ok" and rows[2]["resumed"] and not rows[1].get("resumed")
    resumed, attrs = load_checkpoint(last.directory / "checkpoint.h5")
    assert attrs["t"] == pytest.approx(0.05) and same_state(whole, resumed)


def test_a_worker_killed_during_a_run_has_it_resumed_to_the_same_bits(tmp_path):
    """The coarse splash to 0.6 s on a cluster of 2 workers, checkpointing every 0.6 s of wall
    time: the worker running it is killed (SIGKILL) once its first checkpoint is written; Dask
    runs the task again on a worker, which resumes from the checkpoint, and the final state is
    the bits of the same run made in one go in this process."""
    import signal
    import threading
    import time

    from dask.distributed import Client, LocalCluster

    axis = '[[axis]]\nkey = "physics.c0"\nvalues = [36.5262]\n'
    path = sweep_file(tmp_path, axis, "killed", "checkpoint_minutes = 0.01")
    path.write_text(path.read_text().replace('"time.end=0.05"', '"time.end=0.6"'))
    sweep = load_sweep(path)
    run = variants(sweep)[0]
    reference = Simulation.from_case(variant_case(sweep, run), out_dir=tmp_path / "reference")
    reference.run()
    expected, _ = load_checkpoint(reference.checkpoint_path)

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        rows = []
        thread = threading.Thread(target=lambda: rows.extend(
            run_sweep(sweep, scheduler=cluster.scheduler_address, echo=lambda line: None)))
        thread.start()
        deadline = time.time() + 300
        while not (run.directory / "checkpoint.h5").is_file() and time.time() < deadline:
            time.sleep(0.02)
        busy = [w for w, keys in client.processing().items() if keys]
        pids = client.run(os.getpid, workers=busy)
        for pid in pids.values():
            os.kill(pid, signal.SIGKILL)
        thread.join(timeout=600)
    assert busy and rows and rows[0]["status"] == "ok" and rows[0]["resumed"], rows
    final, attrs = load_checkpoint(run.directory / "checkpoint.h5")
    assert attrs["t"] == pytest.approx(0.6) and same_state(expected, final)


def test_ctrl_c_stops_the_sweep_keeping_what_finished(tmp_path):
    """SIGINT to the whole process group of `sphnb sweep` (what Ctrl-C at a terminal does) once a
    run has finished: exit 130 with one line and no traceback from it or its workers, the table
    written with the finished run; the same command again finishes the rest."""
    import glob
    import signal
    import subprocess
    import sys
    import time

    path = sweep_file(tmp_path, '[[axis]]\nkey = "physics.alpha"\nvalues = [0.01, 0.02, 0.03, 0.04, 0.05]\n', "intr")
    path.write_text(path.read_text().replace('"time.end=0.05"', '"time.end=0.8"'))
    command = [sys.executable, "-m", "sphnb.cli", "sweep", str(path), "--workers", "2"]
    here = signal.getsignal(signal.SIGINT)  # a process started with SIGINT ignored keeps ignoring it: not a terminal's job

    def as_at_a_terminal():
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    p = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
                         preexec_fn=as_at_a_terminal)
    deadline = time.time() + 300
    while not glob.glob(str(tmp_path / "intr" / "*" / RESULT)) and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)
    out, _ = p.communicate(timeout=300)
    assert p.returncode == 130, (here, out)
    assert "Traceback" not in out and out.splitlines()[-1].startswith("sphnb: error: sweep interrupted")
    table = json.loads((tmp_path / "intr" / "results.json").read_text())["rows"]
    assert any(r["status"] == "ok" for r in table)
    again = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout + again.stderr
    table = json.loads((tmp_path / "intr" / "results.json").read_text())["rows"]
    assert [r["status"] for r in table] == ["ok"] * 5


def test_validation_runs_on_the_sweep_runner_alike_here_and_on_a_cluster(tmp_path):
    """`sphnb validate`'s runs are tasks of the sweep runner: the hydrostatic tank's quick run
    (dx = 0.04 m, the default scheme) in this process and, through the command line, on a local
    cluster of 2 workers gives the same record, metric for metric; each run leaves its result."""
    from sphnb.validation import CASES
    from sphnb.validation_runs import validate

    scheme = "riemann-reconstructed"
    here, _ = validate(["hydrostatic"], tmp_path / "here", level="quick", log=lambda line: None, threads=1,
                       schemes={scheme})
    result = CliRunner().invoke(main, ["validate", "hydrostatic", "--quick", "--threads", "1", "--workers", "2",
                                       "--scheme", scheme, "--out", str(tmp_path / "there")])
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output and f"{scheme} dx=0.04" in " ".join(result.output.split())
    there = json.loads((tmp_path / "there" / "validation.json").read_text())["records"]
    assert len(here) == 1 == len(there)
    a, b = here[0], there[0]
    assert a["status"] == "ok" and b["status"] == "ok" and a["scheme"] == scheme == b["scheme"]
    assert (a["steps"], a["n_particles"], a["n_fluid"]) == (b["steps"], b["n_particles"], b["n_fluid"])
    assert a["metrics"] == b["metrics"] and a["error"] == b["error"] < CASES["hydrostatic"].target
    assert a["wall_s"] > 0 and b["wall_s"] > 0
    for out in ("here", "there"):
        assert len(list((tmp_path / out / "runs").rglob(RESULT))) == 1
    bad = CliRunner().invoke(main, ["validate", "hydrostatic", "--scheme", "nonsense", "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "--scheme 'nonsense': not a scheme of hydrostatic" in bad.output
    assert "\n" not in bad.output.strip() and "Traceback" not in bad.output

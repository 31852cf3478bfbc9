"""The command line: bad input gives one line and exit status 2, never a traceback;
interrupts and kills lose nothing past the last checkpoint."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from sphnb.case import parse_case
from sphnb.cli import main
from sphnb.options import FLUID, REMOVED
from sphnb.output import list_frames, load_checkpoint, read_frame

from conftest import COARSE_SPLASH, CONFIGS, SQUARE_LATTICE, case_text, same_state, whole_and_cut

SPLASH = str(CONFIGS / "splash.toml")
CAPILLARY_SPLASH = str(CONFIGS / "capillary_splash.toml")
COARSE = [a for o in COARSE_SPLASH for a in ("--set", o)]


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def assert_one_line_error(result, code, *words):
    assert result.exit_code == code, result.output
    lines = [l for l in result.output.splitlines() if l.strip()]
    errors = [l for l in lines if l.startswith("sphnb: error:")]
    assert len(errors) == 1, result.output
    assert "Traceback" not in result.output
    for w in words:
        assert w in errors[0], errors[0]
    return errors[0]


def write(tmp_path, text, name="case.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = (CONFIGS / "splash.toml").read_text()


@pytest.mark.parametrize(
    "mutate,words",
    [
        (lambda t: t.replace("width = 2.0", "width = 2.0 =", 1), ["TOML syntax error", "line"]),
        (lambda t: t.replace("alpha = 0.02", "alpah = 0.02"), ["alpah", "alpha"]),
        (lambda t: t.replace("alpha = 0.02", 'alpha = "small"'), ["physics.alpha", "number"]),
        (lambda t: t.replace("xsph = 0.5", "xsph = 3.0"), ["physics.xsph", "range"]),
        (lambda t: t.replace('kind = "staggered"', 'kind = "hexagonal"'), ["lattice.kind", "staggered"]),
        (lambda t: t.replace("centre = [1.0, 1.84]", "centre = [1.0, 1.95]"), ["droplet"]),
        (lambda t: t.replace("centre = [1.0, 1.84]", "centre = [1.0, 1.1]"), ["droplet", "fluid"]),
        (lambda t: t.replace("radius = 0.16", "radius = 0.01"), ["droplet", "spacing"]),
        (lambda t: t.replace("end = 3.5", "end = 3.5\ndt = 0.001"), ["time.dt", "stable"]),
        (lambda t: t.replace("width = 2.0\n", ""), ["tank.width"]),
    ],
    ids=["syntax", "unknown-key", "type", "range", "choice", "outside-tank", "overlap", "too-small", "unstable-dt", "missing"],
)
def test_bad_case_files_give_one_line(tmp_path, mutate, words):
    case = write(tmp_path, mutate(GOOD))
    assert_one_line_error(invoke("run", case, "--out", tmp_path / "out"), 2, *words)
    assert_one_line_error(invoke("check", case), 2, *words)
    assert not (tmp_path / "out" / "splash.h5").exists()


def test_bad_options_and_files(tmp_path):
    assert_one_line_error(invoke("run", tmp_path / "nope.toml"), 2, "nope.toml")
    assert_one_line_error(invoke("run", SPLASH, "--set", "physics.alpah=1"), 2, "alpah", "alpha")
    assert_one_line_error(invoke("run", SPLASH, "--threads", "999"), 2, "--threads")
    garbage = write(tmp_path, "not hdf5 at all", "checkpoint.h5")
    assert_one_line_error(invoke("resume", garbage), 2, "checkpoint.h5")
    assert_one_line_error(invoke("info", garbage), 2, "checkpoint.h5")


def test_check_prints_the_plan():
    r = invoke("check", SPLASH)
    assert r.exit_code == 0, r.output
    assert "10401 fluid" in r.output and "c0 = 36.5262" in r.output and "steps" in r.output
    assert "pairwise, range 1 h -> pair strength s = 0.126379" in r.output
    assert "declumping 2, shifting off" in r.output and "free-slip walls; verlet at CFL 0.7" in r.output
    r = invoke("check", SPLASH, "--set", "physics.surface_tension_model=csf")
    assert r.exit_code == 0, r.output
    assert "sigma = 0.0728 N/m, csf (consistent with the pressure force)" in r.output
    # the paper's drop: D = 0.32 m at U = sqrt(2 g 0.68 m) = 3.653 m/s
    assert ("capillarity   droplet[0]: L = 0.32 m, U = 3.653 m/s -> We 5.86e+04, Bo 1.38e+04, "
            "Oh 0 (no viscosity set), Fr 4.25; surface tension negligible next to inertia and gravity") in r.output
    r = invoke("check", SPLASH, "--set", "physics.surface_tension=0")
    assert "capillarity" not in r.output


def test_check_reports_the_capillary_numbers_of_a_small_drop():
    """We = rho U^2 D / sigma, Bo = rho g D^2 / sigma, Oh = mu / sqrt(rho sigma D) of the
    capillary splash (D = 2 mm at 1.5 m/s, plus 0.3 mm of fall), against the numbers by hand."""
    import math

    r = invoke("check", CAPILLARY_SPLASH)
    assert r.exit_code == 0, r.output
    line = next(s for s in r.output.splitlines() if s.startswith("capillarity"))
    u = math.sqrt(1.5 ** 2 + 2 * 9.81 * 0.0003)
    we, bo = 1000 * u * u * 0.002 / 0.0728, 1000 * 9.81 * 0.002 ** 2 / 0.0728
    oh, fr = 1e-3 / math.sqrt(1000 * 0.0728 * 0.002), u * u / (9.81 * 0.002)
    assert f"U = {u:.4g} m/s -> We {we:.3g}, Bo {bo:.3g}, Oh {oh:.3g}, Fr {fr:.3g}" in line
    assert line.endswith("surface tension shapes the flow")


def test_run_resume_info_and_refusals(tmp_path):
    out = tmp_path / "run"
    r = invoke("run", SPLASH, *COARSE, "--out", out, "--end-time", "0.01", "--quiet")
    assert r.exit_code == 0, r.output
    ck = out / "checkpoint.h5"
    assert (out / "splash.h5").exists() and (out / "splash.xdmf").exists() and ck.exists()
    # a second run into the same directory is refused, nothing is touched
    before = ck.read_bytes()
    assert_one_line_error(invoke("run", SPLASH, *COARSE, "--out", out, "--end-time", "0.01"), 2, "--overwrite")
    assert ck.read_bytes() == before
    r = invoke("info", ck)
    assert r.exit_code == 0 and "t = 0.01" in r.output
    r = invoke("info", out / "splash.h5")
    assert r.exit_code == 0 and "frames        2" in r.output
    # resuming a finished run needs a later end time
    assert_one_line_error(invoke("resume", ck, "--end-time", "0.005"), 2, "already at")
    r = invoke("resume", ck, "--end-time", "0.02", "--quiet")
    assert r.exit_code == 0, r.output
    # a run file is not a checkpoint; a truncated checkpoint is refused
    assert_one_line_error(invoke("resume", out / "splash.h5"), 2, "run file")
    data = ck.read_bytes()
    (tmp_path / "cut.h5").write_bytes(data[: len(data) // 2])
    assert_one_line_error(invoke("resume", tmp_path / "cut.h5"), 2, "cut.h5")


def test_unstable_run_exits_3(tmp_path):
    r = invoke("run", SPLASH, *COARSE, "--set", "physics.c0=1.5", "--out", tmp_path, "--end-time", "1.0", "--quiet")
    assert_one_line_error(r, 3, "run stopped at step", "particle id")


def _sphnb(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "sphnb.cli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _wait_for(path, proc, timeout=120):
    t0 = time.time()
    while not path.exists():
        if proc.poll() is not None or time.time() - t0 > timeout:
            raise AssertionError(f"{path} never appeared: {proc.communicate()}")
        time.sleep(0.05)


def test_sigint_and_sigkill_then_resume_match_an_uninterrupted_run(tmp_path):
    """SIGINT writes a checkpoint and exits 130; SIGKILL keeps the last checkpoint;
    resuming either gives the same final state, bit for bit, as one clean run."""
    common = [*COARSE, "--set", "output.checkpoint_interval=0.01", "--set", "output.times=[]",
              "--end-time", "0.4", "--threads", "2", "--quiet"]
    clean = _sphnb("run", SPLASH, *common, "--out", tmp_path / "clean")
    assert clean.wait(300) == 0, clean.communicate()
    reference, _ = load_checkpoint(tmp_path / "clean" / "checkpoint.h5")

    # SIGINT in the middle
    out = tmp_path / "int"
    p = _sphnb("run", SPLASH, *common, "--out", out)
    _wait_for(out / "checkpoint.h5", p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    if p.returncode == 130:
        assert "interrupted by SIGINT" in err and "Traceback" not in err
        r = _sphnb("resume", out / "checkpoint.h5", "--threads", "2", "--end-time", "0.4", "--quiet")
        assert r.wait(300) == 0, r.communicate()
    else:  # the run had already finished
        assert p.returncode == 0, err
    state, attrs = load_checkpoint(out / "checkpoint.h5")
    assert attrs["t"] == pytest.approx(0.4) and same_state(state, reference)

    # SIGKILL in the middle: the checkpoint on disk is always a complete one
    out = tmp_path / "kill"
    p = _sphnb("run", SPLASH, *common, "--out", out)
    _wait_for(out / "checkpoint.h5", p)
    time.sleep(0.1)
    p.send_signal(signal.SIGKILL)
    p.communicate()
    _, attrs = load_checkpoint(out / "checkpoint.h5")
    assert attrs["t"] < 0.4, "the kill came after the run had finished"
    r = _sphnb("resume", out / "checkpoint.h5", "--threads", "2", "--end-time", "0.4", "--quiet")
    assert r.wait(300) == 0, r.communicate()
    state, _ = load_checkpoint(out / "checkpoint.h5")
    from sphnb.output import list_frames
    times = [t for _, t, _ in list_frames(out / "splash.h5")]
    assert times == sorted(times) and times[-1] == pytest.approx(0.4)
    assert same_state(state, reference)


def thrown(outflow):
    """A drop thrown at 2.8 m/s towards the right wall of a shallow pool."""
    return case_text("thrown", tank={"width": 1.0, "height": 0.4, "outflow": outflow}, lattice=SQUARE_LATTICE,
                     smoothing={"ratio": 1.3}, fluid=[{"lower": [0.0, 0.0], "upper": [1.0, 0.2]}],
                     droplet=[{"centre": [0.85, 0.32], "radius": 0.05, "velocity": [2.0, 2.0]}],
                     physics={"c0": 20.0}, time={"end": 0.15}, output={"interval": 0.05, "energy": True})


def test_outflow_stop_names_the_particle_and_remove_goes_on(tmp_path):
    """A droplet thrown over the right wall: `stop` ends the run with exit 3 and a message that
    names the particle and the option; `remove` takes it out, keeps every other particle,
    and accounts for the mass that left in each frame and in the final message."""
    stop = invoke("run", write(tmp_path, thrown("stop")), "--out", tmp_path / "stop", "--quiet")
    assert_one_line_error(stop, 3, "left the domain", "fluid particle id", 'tank.outflow = "remove"')

    out = tmp_path / "remove"
    r = invoke("run", write(tmp_path, thrown("remove"), "remove.toml"), "--out", out)
    assert r.exit_code == 0, r.output
    line = [l for l in r.output.splitlines() if l.startswith("finished")][0]
    frames = [read_frame(out / "thrown.h5", name) for name, _, _ in list_frames(out / "thrown.h5")]
    first, last = frames[0], frames[-1]
    removed = last["attrs"]["removed_particles"]
    assert 5 <= removed <= 25  # the droplet holds 21 particles; most go over the wall
    assert f"{removed} fluid particles" in line and "left the domain and were removed" in line
    n0 = np.count_nonzero(first["kind"] == FLUID)
    for f in frames:
        a = f["attrs"]
        kept = np.count_nonzero(f["kind"] == FLUID)
        assert kept + a["removed_particles"] == n0  # removed rows are not in the frames
        assert not np.any(f["kind"] == REMOVED)
        assert a["mass"] + a["removed_mass"] == pytest.approx(first["attrs"]["mass"], rel=1e-12)
        inside = f["x"][f["kind"] == FLUID]
        assert np.all((inside[:, 0] > -0.05) & (inside[:, 0] < 1.05))
    # the checkpoint keeps them, marked, so that a resumed run goes on without them
    arrays, _ = load_checkpoint(out / "checkpoint.h5")
    assert np.count_nonzero(arrays["kind"] == REMOVED) == removed
    # removal happens inside the compiled loop, at the same step however the run is cut
    case = parse_case(thrown("remove"))
    whole, cut = whole_and_cut(case, tmp_path, 0.15, 7)
    assert whole.removed() == cut.removed() == (removed, pytest.approx(last["attrs"]["removed_mass"]))
    assert same_state(whole.state.checkpoint_arrays(), cut.state.checkpoint_arrays())


def test_a_run_marks_its_feature_set_compiled(tmp_path):
    """After a run, its feature set counts as compiled (sphnb.compiled: the command line then no
    longer says it compiles); the marker names the feature set and these sources."""
    from sphnb import compiled
    from sphnb.case import load_case
    from sphnb.features import features_for

    features = features_for(load_case(SPLASH, overrides=COARSE_SPLASH))
    other = features_for(load_case(SPLASH, overrides=[*COARSE_SPLASH, "physics.xsph=0"]))
    assert compiled._marker(features) != compiled._marker(other)
    r = invoke("run", SPLASH, *COARSE, "--end-time", "0.001", "--out", tmp_path / "r", "--quiet")
    assert r.exit_code == 0, r.output
    assert compiled.is_compiled(features) and compiled._marker(features).exists()


@pytest.mark.slow
def test_a_first_run_on_a_cold_cache_matches_a_warm_rerun_bit_for_bit(tmp_path):
    """A fresh numba cache: the first `sphnb run` compiles its code in its own process, the
    second loads it from the cache; both end in the same state, bit for bit (sphnb.jit binds
    every call to its caller's own copy of the callee)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    args = ["run", SPLASH, *COARSE, "--set", "output.times=[]", "--end-time", "0.05", "--threads", "1", "--quiet"]
    states = []
    for name in ("cold", "warm"):
        done = subprocess.run([sys.executable, "-m", "sphnb.cli", *args, "--out", str(tmp_path / name)], env=env,
                              capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        states.append(load_checkpoint(tmp_path / name / "checkpoint.h5")[0])
    assert same_state(*states)


def test_validate_help_names_every_validation_case():
    from sphnb.validation import CASES

    r = invoke("validate", "--help")
    assert r.exit_code == 0
    help_text = " ".join(r.output.split())
    missing = [name for name in CASES if name not in help_text.replace(",", " ").replace(";", " ").replace(".", " ").split()]
    assert not missing, missing

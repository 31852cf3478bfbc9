"""Short runs that assert physics: conservation, free fall, hydrostatics, resume, failure handling."""
import numpy as np
import pytest

from sphnb.case import parse_case
from sphnb.diagnostics import bulk_diagnostics
from sphnb.options import FLUID
from sphnb.output import list_frames, load_checkpoint, read_frame
from sphnb.monitors import SimulationError
from sphnb.solver import Simulation

from conftest import COARSE_SPLASH, CONFIGS, SQUARE_LATTICE, assert_momentum_conserved, case_from, case_text, same_state, whole_and_cut

G = 9.81


def run(case, tmp_path, t_end=None, name="run"):
    sim = Simulation.from_case(case, out_dir=tmp_path / name)
    sim.run(t_end=t_end)
    return sim


def blob(scheme):
    """A square of fluid at rest in a large tank, without gravity, with every pair term."""
    return case_text("blob", tank={"width": 1.0, "height": 1.0}, lattice=SQUARE_LATTICE, smoothing={"ratio": 1.5},
                     fluid=[{"lower": [0.3, 0.3], "upper": [0.7, 0.7], "hydrostatic": False}],
                     physics={"gravity": [0.0, 0.0], "c0": 20.0, "scheme": scheme, "alpha": 0.05, "beta": 0.1,
                              "viscosity": 0.01, "surface_tension": 0.5, "surface_tension_model": "pairwise", "xsph": 0.5, "shepard_interval": 7},
                     time={"end": 0.02}, output={"energy": True})


# the plain Riemann solver with every pair term; the default (reconstructed) scheme and classic
# with the feature sets of the splash (no laminar viscosity) and of the classic dam break with
# the predictor-corrector (no surface tension either; tests/test_faults.py), which other tests
# compile anyway
# all three with the kernel correction (the default): (B_i + B_j)/2 is symmetric in the pair, so
# the corrected force stays antisymmetric; so do the reconstructed jump's (G_i + G_j) and its
# full-support test, which asks it of both particles
MOMENTUM_CASES = {"riemann": ("riemann", []),
                  "riemann-reconstructed": ("riemann-reconstructed", ["physics.viscosity=0"]),
                  "classic": ("classic", ["physics.viscosity=0", "physics.surface_tension=0",
                                          "time.integrator=predictor-corrector"])}


@pytest.mark.parametrize("label", list(MOMENTUM_CASES))
def test_linear_momentum_is_conserved_without_walls_and_gravity(label, tmp_path):
    """A free blob with random velocities: every pair term is antisymmetric, so
    sum m dv/dt = 0 and the total momentum stays constant to round-off."""
    scheme, overrides = MOMENTUM_CASES[label]
    case = parse_case(blob(scheme), overrides=overrides)
    sim = Simulation.from_case(case, out_dir=tmp_path)
    assert_momentum_conserved(sim, seed=3, jitter=0.002, advance=lambda sim: sim.advance(0.02, 10**6))


def test_droplet_centroid_falls_freely_until_contact(coarse_splash, tmp_path):
    """Before contact (t < 0.3723 s) the droplet centroid follows 1.84 - g t^2/2."""
    sim = run(coarse_splash, tmp_path, t_end=0.3316)
    frames = list_frames(sim.run_path)
    assert any(abs(t - 0.331507) < 1e-12 for _, t, _ in frames)
    first = read_frame(sim.run_path, 0)
    drop = first["x"][:, 1] > 1.5
    drop &= first["kind"] == 0
    spacing = coarse_splash.lattice.spacing
    y0 = np.average(first["x"][drop, 1], weights=first["m"][drop])
    assert y0 == pytest.approx(1.84, abs=1e-12)
    for name, t, _ in frames:
        f = read_frame(sim.run_path, name)
        y = np.average(f["x"][drop, 1], weights=f["m"][drop])
        assert abs(y - (1.84 - 0.5 * G * t * t)) < 1e-3 * spacing, (t, y)
    # the pool stayed at rest meanwhile
    last = read_frame(sim.run_path, -1)
    pool = (last["kind"] == 0) & ~drop
    assert np.max(np.abs(last["v"][pool])) < 0.05


def test_resume_is_bit_identical(coarse_splash, tmp_path):
    """Run to 0.05 s in one go, and in two parts through the checkpoint at 0.03 s.

    (0.03 is where 0.01 + 0.01 + 0.01 != 3 x 0.01 in floating point: event times
    must be computed the same way in both runs.)"""
    case = case_from("splash", *COARSE_SPLASH, "output.checkpoint_interval=0.01", "output.times=[]")
    whole = run(case, tmp_path, t_end=0.05, name="whole")
    part = Simulation.from_case(case, out_dir=tmp_path / "part")
    part.run(t_end=0.03)
    resumed = Simulation.from_checkpoint(part.checkpoint_path)
    assert resumed.state.t == pytest.approx(0.03)
    resumed.run(t_end=0.05)
    a, _ = load_checkpoint(whole.checkpoint_path)
    b, attrs = load_checkpoint(part.checkpoint_path)
    assert attrs["t"] == pytest.approx(0.05)
    assert same_state(a, b)
    # the resumed run file continues the same frame sequence
    assert [t for _, t, _ in list_frames(part.run_path)][-1] == pytest.approx(0.05)


def test_steps_do_not_depend_on_how_the_run_is_cut_into_calls(tmp_path):
    """One compiled call of many steps and one call per step give the same state, bit for bit.

    Every chunk boundary, resume and checkpoint cuts the time loop into calls; the step size
    must come from the same code in every case (two inlined copies of the step-size check can
    round the step one ulp apart: the free-slip splash, cut at step 65)."""
    case = case_from("splash", *COARSE_SPLASH, "output.times=[]")
    whole, cut = whole_and_cut(case, tmp_path, 0.06, 1)
    assert whole.state.step == cut.state.step > 60
    assert same_state(whole.state.checkpoint_arrays(), cut.state.checkpoint_arrays())


@pytest.mark.parametrize("c0, checkpointed", [(1.5, False), (3.0, True)])
def test_unstable_run_stops_with_a_message_and_keeps_the_checkpoint(tmp_path, c0, checkpointed):
    """A far too low sound speed: at c0 = 1.5 m/s the hydrostatic pool is already beyond the
    density bound at the first step, before any checkpoint; at c0 = 3 m/s the floor row is
    crushed past 1.5 rho0 after the checkpoints at 0.1 ... 0.5 s (measured: t = 0.583 s; with
    free-slip walls and the kernel correction c0 = 5 m/s holds). The message names
    the last good checkpoint exactly when one was written, and it loads."""
    case = case_from("splash", *COARSE_SPLASH, f"physics.c0={c0}", "output.checkpoint_interval=0.1",
                     "output.times=[]")
    sim = Simulation.from_case(case, out_dir=tmp_path)
    with pytest.raises(SimulationError) as err:
        sim.run(t_end=1.0)
    msg = str(err.value)
    assert "\n" not in msg
    assert "run stopped at step" in msg and "particle id" in msg
    assert sim.checkpoint_path.exists() == checkpointed
    assert (f"last good checkpoint: {sim.checkpoint_path}" in msg) == checkpointed
    if checkpointed:
        _, attrs = load_checkpoint(sim.checkpoint_path)
        assert 0.1 <= attrs["t"] < sim.state.t
    frames = list_frames(sim.run_path)
    assert frames and frames[0][1] == 0.0


@pytest.mark.parametrize("config", sorted(p.stem for p in CONFIGS.glob("*.toml")))
def test_every_shipped_config_runs(config, tmp_path):
    """Five steps of each shipped case from its equilibrium start: the fluid's mass is exact,
    the total energy moves by less than 0.2 % (measured at most 0.08 %, the capillary splash's
    surface energy) and the density extremes by less than 0.2 % of rho0 (measured 0.11 %)."""
    sim = Simulation.from_case(case_from(config, "time.max_steps=5"), out_dir=tmp_path)
    sim.initialise()
    energy = sim.energies()["total_energy"]
    start = bulk_diagnostics(sim.state.particles, sim.state.work.materials)
    sim.run()
    assert sim.state.step == 5
    d = sim.diagnostics()
    assert d["mass"] == start["mass"]
    assert abs(d["total_energy"] - energy) < 2e-3 * abs(energy)
    assert abs(d["max_density_ratio"] - start["max_density_ratio"]) < 2e-3
    assert abs(d["min_density_ratio"] - start["min_density_ratio"]) < 2e-3


def test_repulsive_boundary_particles_hold_the_fluid(tmp_path):
    """The paper's single row of repulsive particles keeps a resting pool inside the tank.

    It is the less accurate wall (interior pressure error about 13 % of rho0 g H
    here, against 0.7 % with dummy layers), so only containment is asserted."""
    case = case_from("hydrostatic", "tank.wall=repulsive", "lattice.spacing=0.04", "time.end=0.5")
    sim = run(case, tmp_path)
    f = read_frame(sim.run_path, -1)
    fluid = f["kind"] == 0
    assert np.count_nonzero(f["kind"] == 2) > 0 and np.count_nonzero(f["kind"] == 1) == 0
    x = f["x"][fluid]
    assert x[:, 1].min() > 0 and x[:, 0].min() > 0 and x[:, 0].max() < case.tank.width
    assert np.abs(f["v"][fluid]).max() < 0.5


def test_a_fluid_at_rest_under_pressure_is_not_stopped_by_the_energy_monitor(tmp_path):
    """A periodic box at rest at a uniform 10 kPa, no gravity: nothing moves, and the energy
    monitor must not stop it. A fluid at rest has no driving energy: without the monitor's
    round-off floor 1e-12 J/m of round-off would stop such a box (configs/validation/
    pressurised_box.toml at step 291). Nudged, the limited scheme used here does not keep it at rest (docs/stability.md,
    `benchmarks/stability.py still`; the default one does: tests/test_riemann.py). The Taylor-Green
    case with no vortex, with the coarse Taylor-Green test's scheme and no declumping, gives the
    box with a feature set the suite compiles anyway."""
    case = case_from("validation/taylor_green", "lattice.spacing=0.05", "fluid.0.amplitude=0.0",
                     "physics.background_pressure=10000.0", "time.end=0.5", "physics.scheme=riemann-limited",
                     "physics.declumping=0")
    sim = run(case, tmp_path)
    assert sim.state.t == pytest.approx(0.5)
    f = read_frame(sim.run_path, -1)
    v = f["v"][f["kind"] == FLUID]
    assert np.sqrt(np.mean(np.sum(v ** 2, 1))) < 1e-12


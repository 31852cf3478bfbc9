"""Particle shifting (physics.shifting_pair_weight, passes.shifting_velocity): it vanishes on
a perfect lattice, it evens out a disordered one without touching the velocities, and near a free surface it moves
particles along the surface only."""
import numpy as np
import pytest

from sphnb.case import parse_case
from sphnb.physics.kernel import wendland_values
from sphnb.physics.shifting import shifting_pair_weight
from sphnb.solver import Simulation

from conftest import SQUARE_LATTICE, case_text

def box_case(shifting):
    """A periodic box moving uniformly at 1 m/s, without gravity."""
    return case_text("shift_box", tank={"width": 0.4, "height": 0.4, "periodic": [True, True]},
                     lattice=SQUARE_LATTICE, smoothing={"ratio": 2.0},
                     fluid=[{"lower": [0.0, 0.0], "upper": [0.4, 0.4], "hydrostatic": False, "velocity": [1.0, 0.0]}],
                     physics={"gravity": [0.0, 0.0], "c0": 10.0, "scheme": "riemann-limited", "viscosity": 0.001,
                              "alpha": 0.0, "xsph": 0.0, "declumping": 0.0, "shepard_interval": 0,
                              "shifting": shifting},
                     time={"end": 0.1}, output={"interval": 0.1})


def kernel_sums(x, h, length):
    """C_i = sum_j V_j W_ij (self included) by brute force with minimum images, V = dx^2."""
    d = x[:, None, :] - x[None, :, :]
    d -= length * np.round(d / length)
    return wendland_values(np.sqrt((d ** 2).sum(-1)), h, 2).sum(1) * 0.02 ** 2


def box(tmp_path, shifting, perturb=0.0):
    sim = Simulation.from_case(parse_case(box_case(shifting)), out_dir=tmp_path)
    s = sim.state
    if perturb:
        rng = np.random.default_rng(7)
        s.x[:] = (s.x + rng.uniform(-perturb, perturb, s.x.shape)) % 0.4
    sim.initialise()
    return sim


def test_shift_vanishes_on_a_perfect_lattice(tmp_path):
    s = box(tmp_path, 4.0).state
    assert np.max(np.abs(s.drift)) < 1e-12


def test_pairing_weight():
    """1 + 0.2 (W/W(dx))^4: 1 far out, 1.2 at the lattice spacing."""
    assert shifting_pair_weight(0.0, 2.0) == 1.0
    assert shifting_pair_weight(2.0, 2.0) == pytest.approx(1.2)


def test_shifting_evens_out_a_disordered_lattice(tmp_path):
    """A lattice perturbed by +-0.3 dx that drifts uniformly: no pair force acts (v_ij = 0,
    p = 0), and declumping is off, so only the shift moves the particles relative to each other. With A = 4 it
    cut the spread of the kernel sums C_i from 0.039 to 0.0007 in 0.1 s (measured);
    with A = 1e-9 (the same compiled code, no shift to speak of) the configuration only
    translates. The velocities stay untouched."""
    spreads = {}
    for a in (1e-9, 4.0):
        sim = box(tmp_path / f"A{a}", a, perturb=0.006)
        h = sim.case.h
        before = np.std(kernel_sums(sim.state.x, h, 0.4))
        sim.run()
        s = sim.state
        spreads[a] = (before, np.std(kernel_sums(s.x, h, 0.4)))
        assert np.allclose(s.v, [1.0, 0.0], atol=1e-12)
    assert spreads[1e-9][1] == pytest.approx(spreads[1e-9][0], rel=1e-6)
    assert spreads[4.0][0] > 0.03
    assert spreads[4.0][1] < 0.05 * spreads[4.0][0]


TANK = case_text("shift_tank", tank={"width": 0.4, "height": 0.5}, lattice=SQUARE_LATTICE,
                 fluid=[{"lower": [0.0, 0.0], "upper": [0.4, 0.3]}],
                 physics={"c0": 20.0, "xsph": 0.0, "shifting": 4.0}, time={"end": 0.1})


def test_shifting_with_a_free_surface_moves_nobody_across_it(tmp_path):
    """Accepted with a free surface; on a still tank the shift has no vertical part in the rows
    within reach of the surface (its normal is vertical), beside the walls too. Unprojected,
    those rows would be shifted upwards at the velocity cap."""
    sim = Simulation.from_case(parse_case(TANK), out_dir=tmp_path)
    sim.initialise()
    s = sim.state
    fluid = s.kind == 0
    u = s.drift[fluid]
    cap = sim.prm.shift_cap
    top = s.x[fluid, 1] > 0.3 - 2 * sim.case.h  # every row the surface's kernel support reaches
    assert top.sum() >= 40 and np.max(np.abs(u[top, 1])) < 1e-4 * cap  # 5e-5 at the corners
    # and nobody is drawn into a wall: the walls count with their tile areas (walls.geometric_volume),
    # not m_w / rho_w, which under 0.3 m of water made the floor look 0.3 % emptier and drew the
    # bottom row down at 0.9 % of the cap
    assert np.max(np.abs(u)) < 1e-8 * cap  # 2e-9 at the corners under the surface
    # the shift is there: dropping the projection (a huge gradient threshold) lifts the top rows
    from sphnb.physics import shifting as sh

    raw = sh.shifting_velocity.py_func(False, False, (0.0, -40.0), (0.0, -40.0), sim.prm.shift_strength, cap)
    assert raw[1] > 0.5 * cap


def test_taylor_green_starts_with_its_pressure_field():
    """The initial density is the Tait density of p = -rho0 U^2/4 (cos 4 pi x + cos 4 pi y),
    the pressure that balances u . grad u; masses follow, so sum m/rho is the box area."""
    from sphnb.case import load_case
    from sphnb.physics.eos import tait_pressure, tait_stiffness
    from sphnb.scene import build_scene

    from conftest import CONFIGS

    case = load_case(CONFIGS / "validation" / "taylor_green.toml", overrides=["lattice.spacing=0.05"])
    sc = build_scene(case)
    ph = case.physics
    p = tait_pressure(sc.rho, ph.rho0, tait_stiffness(ph.rho0, ph.c0, ph.gamma), ph.gamma)
    x, y = sc.x.T
    exact = -0.25 * ph.rho0 * (np.cos(4 * np.pi * x) + np.cos(4 * np.pi * y))
    assert 450 < np.max(np.abs(exact)) <= 500  # the cell-centred lattice misses the extrema
    assert np.allclose(p, exact, rtol=0, atol=1e-9)
    assert np.sum(sc.m / sc.rho) == pytest.approx(1.0, rel=1e-12)

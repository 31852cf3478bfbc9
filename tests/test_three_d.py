"""Three dimensions: the 3-D kernel, grid and scene, and short 3-D runs that assert physics
(momentum conservation, a hydrostatic cube tank, free fall, bit-identical resume).

The runs share two feature sets, the 3-D splash's and the cube tank's, so that a cold cache
compiles each once."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sphnb.case import parse_case
from sphnb.grid import brute_force_pairs, grid_pairs, make_grid_spec
from sphnb.options import DUMMY_WALL, FLUID, LatticeKind
from sphnb.output import list_frames, load_checkpoint, read_frame
from sphnb.physics.kernel import wendland_c2_constant, wendland_dw_over_r, wendland_w
from sphnb.physics.pairwise import (
    MEAN_FIELD_3D, lattice_offsets, sigma_per_strength_lattice, sigma_per_strength_mean_field, unit_potential)
from sphnb.scene import build_scene
from sphnb.solver import Simulation
from sphnb.validation import hydrostatic_metrics

from conftest import CONFIGS, assert_momentum_conserved, case_from, resumed_through_checkpoint, same_state

G = 9.81
# the 3-D splash at twice its spacing: 8 000 fluid particles in the pool, 40 in the droplet
COARSE_SPLASH_3D = ["lattice.spacing=0.1", "output.times=[]", "output.interval=0"]


# -- kernel ------------------------------------------------------------------------------


def lattice(kind, s, k=6):
    """The points of a cubic or bcc lattice around the origin (the origin included)."""
    r = np.arange(-k, k + 1)
    base = np.array(np.meshgrid(r, r, r, indexing="ij")).reshape(3, -1).T * s
    return np.concatenate([base, base + 0.5 * s]) if kind == "bcc" else base


# measured at h = 1.3 dx: cubic sum V W = 1.0095, identity diagonal -0.9789; bcc 1.0047, -1.0016
# (the 2-D square lattice at 1.3 dx: 1.0105, -0.974); off-diagonal terms vanish by symmetry
@pytest.mark.parametrize("kind,tol", [("cubic", 0.025), ("bcc", 0.006)])
def test_3d_kernel_partition_of_unity_and_gradient_identity(kind, tol):
    """sum_j V_j W_ij = 1 and sum_j V_j x_ij (x) grad_i W_ij = -I on a full 3-D lattice."""
    s = 0.02
    pts = lattice(kind, s)
    volume = s ** 3 / (2 if kind == "bcc" else 1)
    nearest = s * math.sqrt(3) / 2 if kind == "bcc" else s
    h = 1.3 * nearest
    a = wendland_c2_constant(h, 3)
    r = np.linalg.norm(pts, axis=1)
    w = np.array([wendland_w(ri, h, a) for ri in r])
    assert np.sum(volume * w) == pytest.approx(1.0, abs=tol)
    f = np.array([wendland_dw_over_r(ri, h, a) for ri in r])
    x_ij = -pts
    m = np.einsum("ja,jb->ab", x_ij, f[:, None] * x_ij) * volume
    assert np.allclose(m, -np.eye(3), atol=tol)
    assert np.max(np.abs(m - np.diag(np.diag(m)))) < 1e-15


def test_3d_mean_field_constant_is_the_integral_and_the_bcc_sum_approaches_it():
    """sigma = (n^2/2) int -phi(r) max(r_z, 0) d^3r = (pi/2) n^2 s R^5 int_0^1 q^3 u(q) dq; the
    lattice sum on the bcc lattice approaches it as the range R grows."""
    q = np.linspace(0.0, 1.0, 200001)
    assert math.pi / 2 * np.trapezoid(q ** 3 * unit_potential(q, 1.0), q) == pytest.approx(MEAN_FIELD_3D, abs=1e-5)
    s = 0.02
    n = 2 / s ** 3
    nearest = s * math.sqrt(3) / 2
    ratios = [sigma_per_strength_lattice(LatticeKind.BCC, s, n, k * nearest)
              / sigma_per_strength_mean_field(n, k * nearest, 3) for k in (1.3, 2.6, 3.9, 6.0)]
    # measured 0.940, 0.969, 0.987, 0.994: the lattice sum tends to the integral as the range grows
    assert ratios[0] == pytest.approx(0.940, abs=0.002)
    assert all(abs(1 - b) <= abs(1 - a) + 0.005 for a, b in zip(ratios, ratios[1:]))
    assert ratios[-1] == pytest.approx(1.0, abs=0.02)
    # a bcc particle has 8 nearest neighbours at s sqrt(3)/2 and 6 at s
    d = np.sort(np.linalg.norm(lattice_offsets(LatticeKind.BCC, s, 1.01 * s), axis=1))
    assert len(d) == 14 and d[7] == pytest.approx(s * math.sqrt(3) / 2) and d[8] == pytest.approx(s)


# -- grid ---------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(min_value=1, max_value=300),
    radius=st.floats(min_value=0.05, max_value=0.25),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
    periodic=st.sampled_from([(False, False, False), (True, False, False), (False, True, False),
                              (True, True, False), (True, True, True)]),
    clustered=st.booleans(),
)
def test_3d_grid_pairs_match_brute_force(n, radius, seed, periodic, clustered):
    """The 3-D linked-cell walk (25 rows of cells) finds exactly the brute-force pairs, with the
    minimum image across periodic axes."""
    rng = np.random.default_rng(seed)
    lower, upper = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.8, 0.9])
    if clustered:  # many particles per cell, some exactly on cell faces
        x = rng.normal(0.4, 0.08, (n, 3)).clip(lower, upper - 1e-9)
        x[: n // 4] = (np.round(x[: n // 4] / radius) * radius).clip(lower, upper - 1e-9)
    else:
        x = rng.uniform(lower, upper, (n, 3))
    spec = make_grid_spec(lower, upper, radius, periodic=periodic)
    lengths = tuple(float(u - l) if p else None for l, u, p in zip(lower, upper, periodic))
    assert grid_pairs(x, spec, radius) == brute_force_pairs(x, radius, lengths if any(periodic) else None)


# -- scene --------------------------------------------------------------------------------


def test_3d_blocks_tile_exactly_and_the_sphere_is_mirror_symmetric():
    case = case_from("splash3d")
    scene = build_scene(case)
    fluid = scene.kind == FLUID
    pool = fluid & (scene.x[:, 2] < 1.0)
    # the bcc lattice anchored to the tank fills the 2 x 2 x 1 m pool exactly: 2 / s^3 per m^3
    assert np.count_nonzero(pool) == round(2.0 * 2.0 * 1.0 * 2 / case.lattice.spacing ** 3)
    assert np.sum(scene.m[pool] / scene.rho[pool]) == pytest.approx(4.0, rel=1e-12)
    drop = scene.x[fluid & ~pool]
    c = np.array(case.droplets[0].centre)
    assert np.all(np.linalg.norm(drop - c, axis=1) < case.droplets[0].radius)
    # a vertical mirror plane through the centre along x and along y, and the horizontal one
    for axis in range(3):
        mirrored = drop.copy()
        mirrored[:, axis] = 2 * c[axis] - mirrored[:, axis]
        key = lambda p: set(map(tuple, np.round(p / 1e-9).astype(np.int64)))
        assert key(mirrored) == key(drop), axis
    assert np.allclose(drop.mean(axis=0), c, atol=1e-12)


@pytest.mark.parametrize("periodic", [(False, False, False), (True, False, False), (False, True, True)])
def test_3d_dummy_walls_surround_the_tank_and_tile_their_volume(periodic):
    """Dummy layers under the floor (corner and edge columns included) and outside the four side
    walls, none inside the tank or across a periodic axis; their volumes add up to the shell."""
    text = (CONFIGS / "validation" / "hydrostatic3d.toml").read_text()
    flags = ", ".join(str(p).lower() for p in periodic)
    case = parse_case(text, overrides=[f"tank.periodic=[{flags}]"])
    scene = build_scene(case)
    walls = scene.kind == DUMMY_WALL
    xw = scene.x[walls]
    lengths = np.array(case.tank.lengths)
    inside = np.all((xw > 0) & (xw < lengths), axis=1)
    assert not np.any(inside)
    depth = scene.wall_layers * scene.wall_spacing
    assert depth >= 2 * case.h
    pad = np.where(periodic, 0.0, depth)
    lo, hi = -pad, lengths + pad
    lo[2], hi[2] = (0.0 if periodic[2] else -depth), lengths[2]
    assert np.all((xw > lo) & (xw < hi))
    shell = np.prod(hi - lo) - np.prod(lengths)  # the box around the tank, less the tank
    assert np.sum(scene.m[walls]) / case.physics.rho0 == pytest.approx(shell, rel=1e-12)
    for axis in range(2):
        if periodic[axis]:
            assert np.all((xw[:, axis] > 0) & (xw[:, axis] < lengths[axis]))


def test_3d_check_prints_counts_memory_and_steps_and_refuses_what_would_not_fit():
    from click.testing import CliRunner

    from sphnb.cli import main

    result = CliRunner().invoke(main, ["check", str(CONFIGS / "splash3d.toml")])
    assert result.exit_code == 0, result.output
    assert "fluid volume" in result.output and "m^3 from the lattice" in result.output
    assert "3-D, tank 2 x 2 x 2 m" in result.output and "bytes per particle" in result.output
    assert "steps         about" in result.output and "(x, y) = (1, 1) m" in result.output
    huge = CliRunner().invoke(main, ["check", str(CONFIGS / "splash3d.toml"), "--set", "lattice.spacing=0.004"])
    assert huge.exit_code == 2
    lines = huge.output.strip().splitlines()
    assert len(lines) == 1 and "GiB" in lines[0] and "available" in lines[0] and "Traceback" not in huge.output


# -- runs ---------------------------------------------------------------------------------


def test_3d_momentum_is_conserved_without_walls_and_gravity(tmp_path):
    """A free 3-D cube of fluid with random velocities, with the 3-D splash's terms (pairwise
    surface tension, XSPH, the reconstructed Riemann solver with the kernel correction): every pair
    term is antisymmetric, so sum m dv/dt = 0 and the momentum stays constant to round-off."""
    case = case_from("splash3d", "physics.gravity=[0, 0, 0]", "physics.c0=20", "lattice.spacing=0.05",
                     "droplet.0.centre=[1.0, 1.0, 1.5]", "droplet.0.radius=0.2", "fluid.0.lower=[0.7, 0.7, 0.4]",
                     "fluid.0.upper=[1.3, 1.3, 0.9]", "fluid.0.hydrostatic=false", "output.times=[]",
                     "output.interval=0", "physics.surface_tension=2.0")
    sim = Simulation.from_case(case, out_dir=tmp_path)
    assert_momentum_conserved(sim, seed=5, jitter=0.004, advance=lambda sim: sim.advance(1e9, 20))


def test_3d_droplet_falls_freely_and_resume_is_bit_identical(tmp_path):
    """The coarse 3-D splash: the sphere's centroid follows 1.84 - g t^2 / 2, the pool stays at
    rest, mass is exact, and a run cut at a checkpoint ends bit-identical to one in one go."""
    case = case_from("splash3d", *COARSE_SPLASH_3D, "output.checkpoint_interval=0.05", "output.interval=0.05")
    whole = Simulation.from_case(case, out_dir=tmp_path / "whole")
    whole.run(t_end=0.15)
    first = read_frame(whole.run_path, 0)
    drop = (first["kind"] == FLUID) & (first["x"][:, 2] > 1.5)
    assert np.count_nonzero(drop) > 20
    z0 = np.average(first["x"][drop, 2], weights=first["m"][drop])
    assert z0 == pytest.approx(1.84, abs=1e-12)
    for name, t, _ in list_frames(whole.run_path):
        f = read_frame(whole.run_path, name)
        z = np.average(f["x"][drop, 2], weights=f["m"][drop])
        assert abs(z - (1.84 - 0.5 * G * t * t)) < 1e-3 * case.nearest_spacing, (t, z)
        xy = np.average(f["x"][drop, :2], axis=0, weights=f["m"][drop])
        assert np.allclose(xy, 1.0, atol=1e-9)  # no sideways drift of a symmetric sphere
        assert f["attrs"]["mass"] == pytest.approx(first["attrs"]["mass"], rel=1e-14)
    last = read_frame(whole.run_path, -1)
    pool = (last["kind"] == FLUID) & ~drop
    speed = np.linalg.norm(last["v"][pool], axis=1)
    # the pool settles from its lattice start: away from the side walls 99 % of it is below
    # 0.05 m/s (measured 0.021); the fastest particles, 0.12 m/s at 0.15 s, sit where a vertical
    # tank edge meets the free surface (the 2-D splash at this spacing: 0.14 m/s, at its corners)
    interior = np.all((last["x"][pool, :2] > 2 * case.h) & (last["x"][pool, :2] < 2.0 - 2 * case.h), axis=1)
    assert np.quantile(speed[interior], 0.99) < 0.05 and np.max(speed) < 0.2
    a, _ = load_checkpoint(whole.checkpoint_path)
    b, attrs = resumed_through_checkpoint(case, tmp_path, 0.1, 0.15)
    assert attrs["t"] == pytest.approx(0.15)
    assert same_state(a, b)


def test_3d_hydrostatic_cube_tank_pressure_within_one_percent(tmp_path):
    """The cube tank at 0.05 m (10 particles deep, 3 640 in all) to 1.5 s: mean interior error
    of p against rho0 g (H - z) below 1 % of rho0 g H (measured 0.26 %), no particle through a
    wall, and the fluid nearly at rest."""
    case = case_from("validation/hydrostatic3d", "lattice.spacing=0.05")
    sim = Simulation.from_case(case, out_dir=tmp_path)
    sim.run()
    m = hydrostatic_metrics(sim.run_path, case)
    assert m["pressure_error_mean"] < 0.01
    assert m["penetrations"] == 0
    assert m["max_speed_end"] < 0.05


def test_3d_repulsive_sheets_line_the_floor_and_the_four_sides():
    """tank.wall = "repulsive" in 3-D: one sheet of boundary particles on z = 0 and on each side
    wall, none inside the tank, at the row spacing, the corners and edges shared."""
    from sphnb.options import REPULSIVE_WALL

    case = case_from("validation/hydrostatic3d", "tank.wall=repulsive")
    scene = build_scene(case)
    xw = scene.x[scene.kind == REPULSIVE_WALL]
    lengths = np.array(case.tank.lengths)
    on_face = np.isclose(xw[:, :2], 0.0) | np.isclose(xw[:, :2], lengths[:2])
    assert np.all(np.any(on_face, axis=1) | np.isclose(xw[:, 2], 0.0))
    ds = 0.5 * case.lattice.spacing
    n = [round(length / ds) for length in lengths]
    floor = (n[0] + 1) * (n[1] + 1)
    sides = (2 * (n[0] + 1) + 2 * (n[1] - 1)) * n[2]
    assert len(xw) == floor + sides
    assert len(set(map(tuple, np.round(xw / 1e-9).astype(np.int64)))) == len(xw)  # no particle twice


def test_3d_slab_dam_break_follows_the_2d_front(tmp_path):
    """The Martin & Moyce column as a slab, periodic across a 0.2 m channel, at a / dx = 10 to
    T = 3: its front follows the 2-D column's at the same spacing within 1 % of the data's range
    (RMS at the experiment's times up to T = 3; measured 0.65 % to T = 3.99)."""
    from sphnb.validation import dam_break_metrics, front_difference

    fronts = []
    for config in ("validation/dam_break", "validation/dam_break_slab3d"):
        case = case_from(config, "lattice.spacing=0.025", "time.end=0.34", "output.interval=0.01")
        sim = Simulation.from_case(case, out_dir=tmp_path / config.split("/")[-1])
        sim.run()
        fronts.append(dam_break_metrics(sim.run_path, case))
    rms, largest = front_difference(*fronts)
    assert rms < 0.01, (rms, largest)
    assert fronts[1]["front_rms_relative"] < 0.1  # against the experiment: 7.8 % (2-D: 7.1 %)


def test_3d_csf_laplace_jump_is_two_sigma_over_r_coarse(tmp_path):
    """A spherical CSF droplet at rest (R = 0.1 m, R/dx = 5) over a flat slab in a periodic box:
    the core pressure exceeds the slab's by 2 sigma / R, not the circle's sigma / R (measured
    error 13.5 % at R/dx = 5 and 7.5 % at 7.5 on the validation case), and the droplet stays
    nearly at rest (spurious speed below the capillary speed sqrt(sigma / (rho R)))."""
    from sphnb.validation import laplace_metrics

    case = case_from("validation/laplace3d", "lattice.spacing=0.02", "tank.width=0.32", "tank.depth=0.32",
                     "tank.height=0.45", "fluid.0.upper=[0.32, 0.32, 0.1]", "droplet.0.centre=[0.16, 0.16, 0.25]",
                     "droplet.0.radius=0.1", "time.end=1.0")
    sim = Simulation.from_case(case, out_dir=tmp_path)
    sim.run()
    m = laplace_metrics(sim.run_path, case)
    assert m["sigma_error"] < 0.25, m
    assert m["spurious_speed"] < m["capillary_speed"], m

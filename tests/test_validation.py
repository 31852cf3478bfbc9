"""Coarse versions of the validation cases (sphnb.validation), each with a tolerance set
just above the value measured at that resolution, so a real regression fails.
The full-resolution runs are `sphnb validate` benchmark runs, not tests."""
import math

import numpy as np
import pytest

from sphnb.validation import CASES
from sphnb.validation_runs import convergence_order, run_one


def coarse(name, scheme, tmp_path):
    v = CASES[name]
    r = run_one(v, v.resolutions[0], scheme, tmp_path)
    assert r["status"] == "ok", r["status"]
    return r["metrics"]


def test_hydrostatic_tank_coarse(tmp_path):
    """dx = 0.04 m, t = 1.5 s, the default (reconstructed) scheme: measured mean interior error
    0.18 % against rho0 g (H - y) and 0.019 % against the Tait equilibrium, noise 0.15 %, largest
    speed 0.003 m/s at the end (the limited scheme: Tait error 0.17 %, noise 0.43 %, 0.10 m/s)."""
    m = coarse("hydrostatic", "riemann-reconstructed", tmp_path)
    assert m["pressure_error_mean"] < 0.0025
    assert m["pressure_error_mean_tait"] < 0.0003
    assert m["pressure_noise"] < 0.002
    assert m["pressure_error_max"] < 0.006
    assert m["max_speed_end"] < 0.005
    assert m["penetrations"] == 0


def test_dam_break_front_against_martin_moyce_coarse(tmp_path):
    """a/dx = 20 with free-slip walls, the default scheme: the front runs ahead of the experiment
    (RMS 10.2 % of the data range, bias +0.25 a), and delayed by T = 0.22 (24 ms, the gate) it fits
    the data to 1.3 %; the residual column height RMS is 0.013 (0.063 with no-slip walls).
    Declumping keeps every fluid pair at least 0.67 dx apart (0.31 dx without it)."""
    m = coarse("dam_break", "riemann-reconstructed", tmp_path)
    assert m["front_rms_relative_delayed"] < 0.016
    assert 0.1 < m["front_best_delay_T"] < 0.35
    assert m["height_rms"] < 0.016
    assert m["front_mean_bias"] > 0.1  # a frictionless, instantly released column leads
    assert m["min_gap_over_dx"] > 0.6


def test_splash_checks_coarse(tmp_path):
    """dx = 0.04 m, the default scheme: exact free fall, mass exact (to the rounding of its sum),
    area drift 0.27 %, early crater penetration at 0.86 of half the impact speed (Berberovic et al.:
    about 1), every fluid pair at least 0.64 dx apart (declumping)."""
    m = coarse("splash", "riemann-reconstructed", tmp_path)
    assert m["min_gap_over_dx"] > 0.55
    assert m["free_fall_error_per_spacing"] < 1e-6
    assert m["mass_drift"] < 1e-12  # per-particle masses never change; only the sum rounds
    assert m["area_drift_max"] < 0.004
    assert 0.8 < m["penetration_over_half_impact"] < 0.95
    assert 0 < m["energy_dissipated"] < m["droplet_kinetic_at_impact"]


def test_taylor_green_coarse(tmp_path):
    """25 x 25, limited Riemann with shifting: measured decay error 0.269 and L1 error 0.179
    at t = 2 (without shifting the vortex is lost by t = 0.3: 0.9). The max speed decays
    monotonically and stays below the analytic U e^(bt) (the scheme's dissipation). The default
    reconstructed scheme is coarser here (0.76 at 25 x 25, 0.16 at 50 x 50, 0.69 % at 100 x 100,
    the slow test below): its residual jump, of order h^2 grad^2 v, meets the full acoustic
    dissipation, which a 25-particle wavelength does not resolve."""
    # declumping off (it never acts here: the same 0.2691 with it on) shares the compiled code of
    # tests/test_shifting.py's periodic box
    v = CASES["taylor_green"]
    label, dx, overrides = v.resolutions[0]
    r = run_one(v, (label, dx, list(overrides) + ["physics.declumping=0"]), "riemann-limited", tmp_path)
    assert r["status"] == "ok", r["status"]
    m = r["metrics"]
    assert m["decay_error_t2"] < 0.30
    assert m["l1_error_t2"] < 0.20
    assert all(b < a for a, b in zip(m["max_speed"], m["max_speed"][1:]))


def test_elliptical_drop_coarse(tmp_path):
    """R/dx = 10 (160 steps), the default scheme: the semi-major axis at A t = 0.8 is 1.00 % short
    of Monaghan's exact drop (0.46 % at R/dx = 20, 0.29 % at 40; the limited solver 1.24 %), and the
    scheme dissipates 5.6 % of the kinetic energy the exact drop keeps (the plain solver 73 % at
    R/dx = 20). It shares the coarse hydrostatic tank's compiled code."""
    m = coarse("elliptical_drop", "riemann-reconstructed", tmp_path)
    assert m["semi_major_error_end"] < 0.012
    assert 0 < m["kinetic_energy_loss"] < 0.065
    assert abs(m["centre_pressure_error"]) < 0.05  # the time mean; the start at p = 0 rings
    assert m["min_gap_over_dx"] > 0.5


def test_exact_elliptical_drop_keeps_its_area_and_kinetic_energy():
    """The reference itself: a b = R^2 and alpha^2 (a^2 + b^2), proportional to the kinetic
    energy of u = alpha x, v = -alpha y over the ellipse, are invariants of the ODE; early on
    the drop stretches as e^(A t), and the centre pressure starts at rho R^2 A^2 / 2."""
    from sphnb.references import elliptical_drop

    t = np.array([0.0, 1e-4, 0.02, 0.05, 0.08])
    a, b, p0 = elliptical_drop(t, 0.1, 10.0)
    assert np.allclose(a * b, 0.01, rtol=1e-10)
    assert b[1] == pytest.approx(0.1 * math.exp(10.0 * 1e-4), rel=1e-9)
    assert p0[0] == pytest.approx(0.5 * 1000.0 * 0.01 * 100.0)
    ts = np.linspace(0.0, 0.08, 801)
    a, b, _ = elliptical_drop(ts, 0.1, 10.0)
    alpha = -np.gradient(np.log(b), ts, edge_order=2)  # b' = -alpha b
    energy = alpha ** 2 * (a ** 2 + b ** 2)
    assert np.allclose(energy, energy[0], rtol=1e-4)
    assert np.all(np.diff(b) > 0)

def test_convergence_order_fit():
    records = [{"dx": dx, "error": 3.0 * dx ** 2, "status": "ok"} for dx in (0.1, 0.05, 0.025)]
    assert convergence_order(records) == pytest.approx(2.0)
    assert math.isnan(convergence_order(records[:1]))


def at(name, scheme, label, tmp_path):
    v = CASES[name]
    res = next(r for r in v.resolutions if r[0] == label)
    r = run_one(v, res, scheme, tmp_path)
    assert r["status"] == "ok", r["status"]
    return r["metrics"]


@pytest.mark.slow
def test_hydrostatic_target_at_fine_resolution(tmp_path):
    """dx = 0.01 m: measured mean interior error 0.15 % (the default, reconstructed), 0.31 %
    (limited), 0.27 % (classic), with the kernel correction; target 0.5 %, and the same for the noise."""
    m = at("hydrostatic", "riemann-reconstructed", "dx=0.01", tmp_path)
    assert m["pressure_error_mean"] < 0.005 and m["pressure_noise"] < 0.005
    assert at("hydrostatic", "classic", "dx=0.01", tmp_path / "c")["pressure_error_mean"] < 0.005


@pytest.mark.slow
def test_dam_break_target_classic(tmp_path):
    """a/dx = 40, classic with free-slip walls: the front leads (10.4 % of the data range) and fits
    the data to 1.4 % after the gate's delay (T = 0.22)."""
    m = at("dam_break", "classic", "dx=0.00625", tmp_path)
    assert m["front_rms_relative_delayed"] < 0.02 and m["height_rms"] < 0.025


@pytest.mark.slow
def test_laplace_target_csf(tmp_path):
    """R/dx = 15, CSF, against the flat slab over the second half of 2 s: the sigma error within
    1.5 % (measured 1.09 %; 0.95 % at R/dx = 30), the spurious speed within 1.5 % of the
    capillary speed (measured 1.1 %)."""
    m = at("laplace", "csf", "dx=0.01", tmp_path)
    assert m["sigma_error"] < 0.015 and m["spurious_speed"] < 0.015 * m["capillary_speed"]


def test_sessile_drop_at_90_degrees_coarse(tmp_path):
    """A drop on a floor of contact angle 90 degrees, no gravity, cap radius 11 spacings: the
    fitted angle within 5 degrees (measured 93.6)."""
    m = coarse("sessile_drop", "90 deg", tmp_path)
    assert m["angle_error_deg"] < 5.0 and m["max_speed_end"] < 0.005


@pytest.mark.slow
@pytest.mark.parametrize("angle, low, high", [(60, 65.0, 76.0), (120, 113.0, 121.0)])
def test_sessile_drop_other_angles_coarse(tmp_path, angle, low, high):
    """60 and 120 degrees at the coarse spacing settle at 71.3 and 117.2 degrees (the 60 degree
    drop misses its angle by 11 degrees: docs/validation.md, "Sessile drop"); these bounds catch
    a change either way."""
    m = coarse("sessile_drop", f"{angle} deg", tmp_path)
    assert low < m["contact_angle"] < high


@pytest.mark.slow
def test_taylor_green_target_at_100_squared(tmp_path):
    """100 x 100: the decay error at t = 2 within 2 % for the default (reconstructed) and the
    limited scheme, 5 % for the classic one (docs/validation.md: 0.67, 3.06 and 3.2 %)."""
    m = at("taylor_green", "riemann-reconstructed", "dx=0.01", tmp_path)
    assert m["decay_error_t2"] < 0.02 and m["l1_error_t2"] < 0.02
    m = at("taylor_green", "riemann-limited", "dx=0.01", tmp_path / "l")
    assert m["decay_error_t2"] < 0.02 and m["l1_error_t2"] < 0.02
    m = at("taylor_green", "classic", "dx=0.01", tmp_path / "c")
    assert m["decay_error_t2"] < 0.05 and m["l1_error_t2"] < 0.05


def test_oscillation_fit_recovers_a_damped_cosine_and_rejects_a_drift():
    """The mode-2 metric fits e^(-lambda t)(a cos wt + b sin wt) + c; zero crossings were
    fooled by lattice noise. A noisy damped cosine comes back to 0.5 %; a slow drift
    (less than 1.5 fitted periods) is not reported as an oscillation."""
    from sphnb.validation import OSCILLATION_MIN_PERIODS, OSCILLATION_MIN_R2, fit_damped_oscillation, \
        is_oscillation, periods_recorded

    t = np.linspace(0.0, 3.0, 301)
    rng = np.random.default_rng(1)
    s = 1e-3 * np.exp(-0.3 * t) * np.sin(2 * np.pi * t / 0.8) + 2e-5 * rng.normal(size=t.size)
    fit = fit_damped_oscillation(t, s, 2 * np.pi / 0.75)
    assert fit["period"] == pytest.approx(0.8, rel=0.005)
    assert fit["decay_rate"] == pytest.approx(0.3, abs=0.03)
    assert fit["fit_r2"] > OSCILLATION_MIN_R2 and is_oscillation(fit, t[-1])
    drift = fit_damped_oscillation(t, 1e-3 * t ** 2, 2 * np.pi / 0.75)
    assert not is_oscillation(drift, t[-1])
    # both tests refuse it (measured: R^2 = 0.80, 1.16 periods)
    assert drift["fit_r2"] < OSCILLATION_MIN_R2 and periods_recorded(drift, t[-1]) < OSCILLATION_MIN_PERIODS


@pytest.mark.slow
def test_capillary_splash_coarse(tmp_path):
    """configs/capillary_splash.toml (We 62) at 0.14 mm spacing (D/dx = 20) to t = 8 ms, with
    sigma = 0 and water's sigma. The crater depth on the axis at 7.8 ms after contact measured
    2.44 and 2.66 mm (benchmarks/capillary_splash.py; three runs perturbed at round-off agree to
    0.01 mm there): surface tension deepens the early crater by 0.22 mm. Masses are exact and the
    energy monitor does not stop either run."""
    from conftest import case_from
    from sphnb.options import FLUID
    from sphnb.output import read_frame
    from sphnb.solver import Simulation

    depth = {}
    for sigma in (0.0, 0.0728):
        case = case_from("capillary_splash", "lattice.spacing=0.00014", "smoothing.h=0.000182149",
                         f"physics.surface_tension={sigma}", "time.end=0.008", "output.checkpoint_interval=0")
        sim = Simulation.from_case(case, out_dir=tmp_path / f"sigma={sigma}")
        m0 = float(np.sum(sim.state.m[sim.state.kind == FLUID]))
        sim.run()
        f = read_frame(sim.run_path, -1)
        assert f["attrs"]["t"] == pytest.approx(0.008)
        assert float(np.sum(f["m"][f["kind"] == FLUID])) == m0
        depth[sigma] = case.fluids[0].upper[1] - f["attrs"]["gauge.impact.height"]
    assert depth[0.0] == pytest.approx(2.44e-3, abs=0.1e-3)
    assert depth[0.0728] == pytest.approx(2.66e-3, abs=0.1e-3)
    assert depth[0.0728] - depth[0.0] > 0.15e-3

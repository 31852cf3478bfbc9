"""Declumping (physics.declumping): pairs closer than 0.75 dx drift apart, nothing else moves."""
import numpy as np
import pytest

from sphnb.options import FLUID
from sphnb.physics.declumping import DECLUMP_DISTANCE, declumping_weight
from sphnb.physics.kernel import wendland_c2_constant, wendland_w
from sphnb.solver import Simulation

from conftest import COARSE_SPLASH, case_from


def test_weight_vanishes_at_the_threshold_and_grows_below_it():
    h, dx = 1.3, 1.0
    a_d = wendland_c2_constant(h, 2)
    w_near = wendland_w(DECLUMP_DISTANCE * dx, h, a_d)
    assert declumping_weight(w_near, w_near) == pytest.approx(0.0, abs=1e-15)
    values = [declumping_weight(wendland_w(r * dx, h, a_d), w_near) for r in (0.7, 0.5, 0.3, 0.0)]
    assert all(b > a > 0.0 for a, b in zip(values, values[1:]))


def test_a_squeezed_pair_is_pushed_apart_and_nobody_else_moves(tmp_path):
    """The coarse splash at rest (no velocities, so XSPH is zero): one pool particle moved to
    0.4 dx from its neighbour. The pair's position velocities point apart along the pair,
    equal and opposite (equal volumes), and every other particle's is exactly zero."""
    case = case_from("splash", *COARSE_SPLASH)
    sim = Simulation.from_case(case, out_dir=tmp_path)
    s = sim.state
    dx = case.nearest_spacing
    fluid = np.flatnonzero(s.kind == FLUID)
    x = s.x[fluid]
    i = fluid[np.argmin(np.hypot(x[:, 0] - 1.0, x[:, 1] - 0.5))]  # mid-pool
    others = fluid[fluid != i]
    j = others[np.argmin(np.hypot(*(s.x[others] - s.x[i]).T))]
    e = (s.x[j] - s.x[i]) / np.hypot(*(s.x[j] - s.x[i]))
    s.x[j] = s.x[i] + 0.4 * dx * e
    pid_i, pid_j = s.pid[i], s.pid[j]
    sim.initialise()  # sorts, evaluates the rates of this state
    s = sim.state
    row_i, row_j = (int(np.flatnonzero(s.pid == p)[0]) for p in (pid_i, pid_j))
    u = s.drift
    assert np.dot(u[row_i], -e) > 0.0 and np.dot(u[row_j], e) > 0.0  # apart
    assert np.allclose(u[row_i], -u[row_j], rtol=1e-3, atol=0.0)
    assert abs(u[row_i][0] * e[1] - u[row_i][1] * e[0]) < 1e-12 * np.hypot(*u[row_i])  # along the pair
    rest = np.ones(len(u), bool)
    rest[[row_i, row_j]] = False
    assert np.all(u[rest] == 0.0)

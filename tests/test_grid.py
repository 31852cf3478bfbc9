"""The linked-cell grid finds exactly the brute-force neighbour pairs."""
import numpy as np
from hypothesis import given, settings, strategies as st

from sphnb.grid import REACH, brute_force_pairs, grid_pairs, make_grid_spec


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=1, max_value=250),
    radius=st.floats(min_value=0.02, max_value=0.3),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
    clustered=st.booleans(),
)
def test_grid_pairs_match_brute_force(n, radius, seed, clustered):
    rng = np.random.default_rng(seed)
    lower, upper = np.array([-0.3, 0.1]), np.array([1.2, 0.9])
    if clustered:  # many particles per cell, some exactly on cell faces
        x = rng.normal(0.4, 0.05, (n, 2)).clip(lower, upper - 1e-9)
        x[: n // 4] = np.round(x[: n // 4] / radius) * radius
        x = x.clip(lower, upper - 1e-9)
    else:
        x = rng.uniform(lower, upper, (n, 2))
    spec = make_grid_spec(lower, upper, radius)
    assert REACH * min(spec.cell) >= radius
    assert grid_pairs(x, spec, radius) == brute_force_pairs(x, radius)


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(min_value=1, max_value=200),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
    periodic=st.sampled_from([(True, False), (False, True), (True, True)]),
    radius=st.floats(min_value=0.05, max_value=0.25),
)
def test_periodic_grid_pairs_match_minimum_image_brute_force(n, seed, periodic, radius):
    rng = np.random.default_rng(seed)
    lower, upper = np.array([0.0, 0.0]), np.array([1.0, 0.8])
    x = rng.uniform(lower, upper, (n, 2))
    x[: n // 5, 0] = rng.choice([0.0, 1.0 - 1e-12], n // 5)  # on the periodic seams
    spec = make_grid_spec(lower, upper, radius, periodic=periodic)
    lengths = tuple(float(u - l) if p else None for l, u, p in zip(lower, upper, periodic))
    assert grid_pairs(x, spec, radius) == brute_force_pairs(x, radius, lengths)


def test_grid_reports_particles_outside():
    spec = make_grid_spec((0, 0), (1, 1), 0.1)
    x = np.array([[0.5, 0.5], [1.5, 0.5]])
    try:
        grid_pairs(x, spec, 0.1)
    except ValueError as err:
        assert "particle 1" in str(err)
    else:
        raise AssertionError("a particle outside the grid was not reported")

"""The linked-cell grid finds exactly the brute-force neighbour pairs."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from sphnb.grid import (
    BLOCK_CELLS, REACH, block_schedule, brute_force_pairs, forward_grid_pairs, grid_pairs, make_grid_spec,
)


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


@settings(max_examples=20, deadline=None)
@given(
    n=st.integers(min_value=2, max_value=300),
    seed=st.integers(min_value=0, max_value=2**31 - 1),
    periodic=st.sampled_from([(False, False), (True, False), (False, True), (True, True)]),
    radius=st.floats(min_value=0.03, max_value=0.23),  # a periodic 0.6 m must hold 2.5 supports
    width=st.floats(min_value=0.6, max_value=1.7),
)
def test_forward_walk_lists_each_pair_once_and_colours_never_meet(n, seed, periodic, radius, width):
    """The each-pair-once passes (sphnb.loops.pair_once_pass): every brute-force pair is listed
    exactly once over all blocks, and two blocks of one colour (which run on threads at once)
    never touch the same particle, on open and periodic grids of any block count."""
    rng = np.random.default_rng(seed)
    lower, upper = np.array([0.0, 0.0]), np.array([width, 0.8])
    x = rng.uniform(lower, upper, (n, 2))
    x[: n // 5, 0] = rng.choice([0.0, width - 1e-12], n // 5)  # on the seams
    x[n // 5: n // 3] = x[n // 5: n // 3].round(2).clip(lower, upper - 1e-9)  # some on cell faces
    spec = make_grid_spec(lower, upper, radius, periodic=periodic)
    lengths = tuple(float(u - l) if p else None for l, u, p in zip(lower, upper, periodic))
    found = forward_grid_pairs(x, spec, radius)
    listed = [(min(i, j), max(i, j)) for _, _, i, j in found]
    assert len(listed) == len(set(listed))
    assert set(listed) == brute_force_pairs(x, radius, lengths if any(periodic) else None)
    touched = {}
    for colour, block, i, j in found:
        touched.setdefault((colour, block), set()).update((i, j))
    for colour in {c for c, _ in touched}:
        sets = [ps for (c, _), ps in touched.items() if c == colour]
        assert sum(map(len, sets)) == len(set().union(*sets)), f"two blocks of colour {colour} share a particle"


def test_block_schedule_covers_the_grid_in_blocks_of_at_least_the_reach():
    for periodic in [(False, False), (True, True)]:
        for width in (0.5, 0.9, 1.3, 2.1):
            spec = make_grid_spec((0.0, 0.0), (width, 0.7), 0.05, periodic=periodic)
            blocks, colour_start = block_schedule(spec)
            covered = np.zeros(spec.counts[::-1], int)
            for x0, x1, y0, y1, z0, z1 in blocks:
                assert x1 - x0 >= BLOCK_CELLS and y1 - y0 >= BLOCK_CELLS and (z0, z1) == (0, 1)
                covered[y0:y1, x0:x1] += 1
            real = covered[REACH:-REACH, REACH:-REACH]
            assert real.min() == real.max() == 1 and covered.sum() == real.size
            assert colour_start[0] == 0 and colour_start[-1] == len(blocks) and np.all(np.diff(colour_start) > 0)


@pytest.mark.parametrize("periodic", [(False, False, False), (True, False, True)])
def test_forward_walk_in_3d_lists_each_pair_once_and_colours_never_meet(periodic):
    rng = np.random.default_rng(1)
    lower, upper = np.zeros(3), np.array([0.9, 0.7, 0.8])
    x = rng.uniform(lower, upper, (600, 3))
    spec = make_grid_spec(lower, upper, 0.12, periodic=periodic)
    found = forward_grid_pairs(x, spec, 0.12)
    listed = [(min(i, j), max(i, j)) for _, _, i, j in found]
    lengths = tuple(float(u) if p else None for u, p in zip(upper, periodic))
    assert len(listed) == len(set(listed))
    assert set(listed) == brute_force_pairs(x, 0.12, lengths if any(periodic) else None)
    touched = {}
    for colour, block, i, j in found:
        touched.setdefault((colour, block), set()).update((i, j))
    for colour in {c for c, _ in touched}:
        sets = [ps for (c, _), ps in touched.items() if c == colour]
        assert sum(map(len, sets)) == len(set().union(*sets))

"""Shared helpers: small, fast versions of the shipped cases."""
from pathlib import Path

import numpy as np
import pytest

from sphnb.case import load_case

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

# the paper's splash at twice the spacing: about 2,600 fluid particles
COARSE_SPLASH = ["lattice.spacing=0.04", "smoothing.ratio=1.84"]


def case_from(name, *overrides):
    return load_case(CONFIGS / f"{name}.toml", overrides=list(overrides))


@pytest.fixture
def coarse_splash():
    return case_from("splash", *COARSE_SPLASH)


def same_state(a, b):
    """Bit-for-bit equality of two checkpoint array dicts."""
    return all(np.array_equal(a[k], b[k]) and a[k].dtype == b[k].dtype for k in a) and set(a) == set(b)

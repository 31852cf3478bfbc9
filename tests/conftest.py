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


# Test files whose tests share compiled feature sets run on the same xdist worker (`--dist
# loadgroup`; every other file is its own group, as with loadfile): on a cold cache each
# feature set then compiles once, not once per worker.
SHARED_COMPILES = {
    "test_riemann.py": "reconstructed-box", "test_diffusion.py": "reconstructed-box",
    "test_health.py": "taylor-green-box", "test_shifting.py": "taylor-green-box",
    "test_csf.py": "csf-droplet", "test_energy.py": "csf-droplet",
    "test_three_d.py": "splash-3d", "test_pictures_3d.py": "splash-3d",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        item.add_marker(pytest.mark.xdist_group(SHARED_COMPILES.get(item.path.name, item.path.name)))

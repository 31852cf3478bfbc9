"""Shared helpers: small, fast versions of the shipped cases."""
import os
from pathlib import Path

import numpy as np
import pytest

from sphnb.case import load_case

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

def _threads_per_worker():
    """numba threads per test process: the cores shared out among pytest-xdist's workers (two
    workers of two threads each on two cores wait at every parallel loop's barrier for a thread
    the other process holds); all cores without xdist."""
    import numba

    from sphnb.sweep_runner import local_threads

    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
    return min(numba.config.NUMBA_NUM_THREADS, local_threads(workers))


@pytest.fixture(autouse=True)
def _numba_threads():
    """Every test starts on its process's share of the cores (a test or a command that sets the
    thread count does not pass it on). Results do not depend on it (tests/test_determinism.py)."""
    import numba

    numba.set_num_threads(_threads_per_worker())
    yield


# the paper's splash at twice the spacing: about 2,600 fluid particles
COARSE_SPLASH = ["lattice.spacing=0.04", "smoothing.ratio=1.84"]


def case_from(name, *overrides):
    return load_case(CONFIGS / f"{name}.toml", overrides=list(overrides))


# the tests' usual lattice
SQUARE_LATTICE = {"kind": "square", "spacing": 0.02}


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def case_text(name, **sections):
    """The text of a case file named `name`: one dict of keys per section, a list of dicts for
    the [[fluid]] and [[droplet]] arrays of tables."""
    lines = ["[case]", f'name = "{name}"']
    for section, content in sections.items():
        for table in content if isinstance(content, list) else [content]:
            lines.append(f"[[{section}]]" if isinstance(content, list) else f"[{section}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


@pytest.fixture
def coarse_splash():
    return case_from("splash", *COARSE_SPLASH)


def assert_momentum_conserved(sim, seed, jitter, advance):
    """Give the fluid of a fresh `sim` random velocities (and positions moved by up to `jitter`),
    then check sum m dv/dt = 0 and that `advance(sim)` keeps the momentum, both to round-off:
    every pair term is antisymmetric."""
    from sphnb.options import FLUID

    s = sim.state
    dim = s.x.shape[1]
    fluid = s.kind == FLUID
    rng = np.random.default_rng(seed)
    s.v[fluid] = rng.normal(0.0, 0.5, (fluid.sum(), dim))
    s.x[fluid] += rng.uniform(-jitter, jitter, (fluid.sum(), dim))
    sim.initialise()  # sorts the arrays into cell order
    fluid = s.kind == FLUID
    m = s.m[fluid][:, None]
    force = np.sum(m * s.acc[fluid], axis=0)
    scale = np.sum(np.abs(m * s.acc[fluid]))
    assert scale > 0
    assert np.all(np.abs(force) < 1e-12 * scale)
    p0 = np.sum(m * s.v[fluid], axis=0)
    sim.open_output(overwrite=True)
    advance(sim)
    sim.run_file.close()
    fluid = s.kind == FLUID
    p1 = np.sum(s.m[fluid][:, None] * s.v[fluid], axis=0)
    assert np.allclose(p1, p0, rtol=0, atol=1e-12 * np.sum(s.m[fluid] * np.abs(s.v[fluid]).sum(1)))


def whole_and_cut(case, tmp_path, t_end, steps_per_call):
    """The same run to `t_end` in one call of the time loop and in calls of `steps_per_call` steps."""
    from sphnb.solver import Simulation

    whole, cut = (Simulation.from_case(case, out_dir=tmp_path / n) for n in ("whole", "cut"))
    for sim in (whole, cut):
        sim.initialise()
    whole.advance(t_end, 10 ** 7)
    while cut.state.t < t_end - 1e-12:
        cut.advance(t_end, steps_per_call)
    return whole, cut


def resumed_through_checkpoint(case, tmp_path, t_mid, t_end):
    """Run `case` to t_mid, then resume it from its checkpoint to t_end: the final checkpoint's
    (arrays, attributes)."""
    from sphnb.output import load_checkpoint
    from sphnb.solver import Simulation

    part = Simulation.from_case(case, out_dir=tmp_path / "part")
    part.run(t_end=t_mid)
    Simulation.from_checkpoint(part.checkpoint_path).run(t_end=t_end)
    return load_checkpoint(part.checkpoint_path)


def same_state(a, b):
    """Bit-for-bit equality of two checkpoint array dicts."""
    return all(np.array_equal(a[k], b[k]) and a[k].dtype == b[k].dtype for k in a) and set(a) == set(b)


# Test files whose tests share compiled feature sets run on the same xdist worker (`--dist
# loadgroup`; every other file is its own group, as with loadfile): on a cold cache each
# feature set then compiles once, not once per worker.
SHARED_COMPILES = {
    "test_riemann.py": "reconstructed-box", "test_diffusion.py": "reconstructed-box",
    "test_health.py": "taylor-green-box", "test_shifting.py": "taylor-green-box",
    "test_csf.py": "csf-droplet", "test_energy.py": "csf-droplet", "test_gates.py": "csf-droplet",
    "test_three_d.py": "splash-3d", "test_pictures_3d.py": "splash-3d",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        item.add_marker(pytest.mark.xdist_group(SHARED_COMPILES.get(item.path.name, item.path.name)))

"""One run, one result: a pass gives the same bits compiled in this process or loaded from
numba's disk cache, whatever was compiled or loaded before it (sphnb.jit).

numba links a copy of every callee into each caller, and a process binds a call to the first
definition of that symbol it has loaded: the callee's own copy where the callee was compiled
here first, the caller's copy where the caller came from the cache. With fast-math
reassociation the two round differently (the coarse splash's continuity pass: 6 173 of 10 401
density rates differ in the last bits). sphnb gives each caller's copies internal linkage, so
every call binds inside its caller.
"""
import os
import subprocess
import sys
import textwrap

import numpy as np
from llvmlite import binding as ll

from sphnb.passes import make_passes
from sphnb.solver import Simulation

from conftest import ROOT, case_from

# the continuity pass of the coarse splash, on its initial state: run from a cold cache (it
# compiles and saves), then from the warm one (it loads), each in a process of its own
PASS_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    sys.path.insert(0, sys.argv[1])
    from conftest import COARSE_SPLASH, case_from
    from sphnb.solver import Simulation
    from sphnb.passes import make_passes
    sim = Simulation.from_case(case_from("splash", *COARSE_SPLASH), out_dir=sys.argv[2])
    P, W = sim.state.particles, sim.state.work
    it = sim.integrator
    it.sort_particles(P, W, sim.grid_params, P.v, P.rho)
    it.equation_of_state(P, W, sim.prm)
    it.prepare(P, W, sim.prm, sim.grid_params, W.nbr)
    passes = make_passes(sim.features, cache=sys.argv[4] == "cached")
    drho = np.zeros(P.x.shape[0])
    passes.continuity_once(it.fields(P, W), sim.prm, sim.grid_params, (drho,), W.nbr, W.schedule)
    np.save(sys.argv[3], drho)
""")


def test_a_pass_binds_to_its_own_copy_of_its_block_function(tmp_path):
    """A pass's parallel loop calls its block function (sphnb.loops), which numba compiles as a
    library of its own: the pass's module defines its copy of it as an internal function, so no
    other library's copy can serve the call. The module that other callers link keeps numba's
    weak copies, so LLVM can still inline across libraries."""
    sim = Simulation.from_case(case_from("hydrostatic", "lattice.spacing=0.05"), out_dir=tmp_path)
    P, W = sim.state.particles, sim.state.work
    it = sim.integrator
    it.sort_particles(P, W, sim.grid_params, P.v, P.rho)
    passes = make_passes(sim.features, cache=False)
    run = passes.wall_state
    run(it.fields(P, W), sim.prm, sim.grid_params, (W.p.copy(), P.rho.copy(), W.c.copy()), W.nbr)
    library = run.overloads[run.signatures[0]].library
    blocks = [fn for fn in library._final_module.functions if not fn.is_declaration and "block" in fn.name]
    assert blocks and all(fn.linkage == ll.Linkage.internal for fn in blocks)
    shared = library._get_module_for_linking()
    assert all(fn.linkage != ll.Linkage.internal for fn in shared.functions if not fn.is_declaration and "block" in fn.name
               and fn.name.startswith("_ZN5sphnb5loops"))


def test_a_pass_compiled_here_gives_the_bits_of_the_same_pass_from_the_cache(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    script = tmp_path / "continuity.py"
    script.write_text(PASS_SCRIPT)
    results = []
    for name, mode in (("cold", "cached"), ("warm", "cached"), ("fresh", "uncached")):
        out = tmp_path / f"{name}.npy"
        done = subprocess.run([sys.executable, str(script), str(ROOT / "tests"), str(tmp_path / name), str(out), mode],
                              env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert done.returncode == 0, done.stderr[-2000:]
        results.append(np.load(out))
    assert np.any(results[0] != 0.0)
    assert all(np.array_equal(r.view(np.uint64), results[0].view(np.uint64)) for r in results)


def test_the_thread_count_does_not_change_the_result(tmp_path):
    """Every pass sums each particle's neighbours in an order the grid alone fixes, and no two
    threads write one value: 60 steps of the coarse splash on 1 thread and on 2 give the same
    bits (skipped where numba has one thread)."""
    import numba
    import pytest

    from conftest import COARSE_SPLASH

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one thread only")
    states = []
    default = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            sim = Simulation.from_case(case_from("splash", *COARSE_SPLASH), out_dir=tmp_path / str(threads))
            sim.initialise()
            sim.advance(1e9, 60)
            states.append(sim.state.checkpoint_arrays())
    finally:
        numba.set_num_threads(default)
    assert states[0].keys() == states[1].keys()
    for key in states[0]:
        assert np.array_equal(states[0][key], states[1][key]), key

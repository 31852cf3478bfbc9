"""The compiled code of a feature set: built once per process, kept on disk by numba.

`compiled_integrator(features)` composes and compiles (or loads from numba's disk cache)
the passes and the time loop of one feature set. Whether the code comes from this process's
compiler or from the cache does not change a bit of the results: every compiled function
calls its own linked copies of its callees (sphnb.jit), so a run on a cold cache and its
rerun on a warm one are the same run.

A marker file beside numba's cache says that a feature set has been compiled with these
sources, so the command line can tell a user that the first run of a case compiles.
"""
import hashlib
from pathlib import Path

import numba as nb

from .integrate import make_integrator
from .jit import SOURCES_DIGEST
from .passes import make_passes
from .physics.kernel import wendland_w

_COMPILED = {}


def compiled_integrator(features):
    """Passes and integrator for a feature set, compiled once per process (and cached on disk)."""
    if features not in _COMPILED:
        # Start numba's threading layer first: a freshly compiled caller of parallel
        # functions loaded from the cache needs its symbols, and would otherwise abort
        # with "LLVM ERROR: Symbol not found: allocate_sched".
        nb.get_num_threads()
        _COMPILED[features] = make_integrator(make_passes(features))
    return _COMPILED[features]


def _marker(features):
    """The file that says a feature set's code is in numba's disk cache for these sources."""
    folder = Path(wendland_w._cache._cache_path)  # where numba keeps sphnb's cache
    key = hashlib.sha1(f"{features.tag()}:{SOURCES_DIGEST}:{nb.__version__}".encode()).hexdigest()[:16]
    return folder / f"sphnb-compiled-{key}"


def is_compiled(features):
    """This process or numba's disk cache holds the feature set's code."""
    return features in _COMPILED or _marker(features).exists()


def mark_compiled(features):
    """Record that the feature set's code has run (so numba's cache holds it); best effort."""
    marker = _marker(features)
    if marker.exists():
        return
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(features.tag() + "\n", encoding="utf-8")
    except OSError:  # a read-only cache: the code is simply compiled again next time
        pass

"""How sphnb compiles its small functions.

`term` compiles a module-level function on its own, cached on disk, with the fast-math
flags of the hot loops; `closure` does the same for functions a factory makes (numba
cannot key those on disk, so they are compiled in a process only when a cached pass that
contains them is not found). Neither is inlined at numba's level: callers reach them
through LLVM, which types and optimises each once per signature. Measured on the splash's
fused pair loop, inlining every term and vector helper into the numba IR of the pass
compiled 40 % slower and ran 10 to 20 % slower than this.
"""
import hashlib

import numba as nb

# fast-math without 'nnan'/'ninf', so that NaN checks keep working
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
JIT_OPTIONS = dict(fastmath=FASTMATH, error_model="numpy")

term = nb.njit(cache=True, **JIT_OPTIONS)
closure = nb.njit(**JIT_OPTIONS)


def specialise(dispatcher, key):
    """Give a function that a factory makes a name of its own for `key` (its compile-time
    constants), before it is first compiled: numba names a compiled function's symbol after
    its module, qualified name and a per-process counter, so two specialisations made by the
    same factory in two processes can carry the same symbol. Loaded from the disk cache into
    one process, the first one loaded then served both: a validation driver that ran the
    plain Riemann dam break before the limited splash got the plain solver in the splash
    (its crater speed 0.671 instead of 0.864 of U/2). Returns the dispatcher."""
    py = dispatcher.py_func
    py.__qualname__ = f"{py.__qualname__}__{hashlib.sha256(key.encode()).hexdigest()[:12]}"
    return dispatcher

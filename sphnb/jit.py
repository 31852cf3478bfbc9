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

import llvmlite.binding as ll
import numba as nb
from numba.core.codegen import CPUCodeLibrary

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

#: the functions a term record is made of: inlined into the loop shell at numba's level, so
#: the shell's one compiled loop holds every term of a pass
inline = nb.njit(inline="always", **JIT_OPTIONS)


def _bind_linked_copies_locally():
    """Make every compiled function call the copies of its callees that were compiled into it.

    numba compiles each function into a library of its own and links into every caller a copy
    of each callee (weak, `linkonce_odr`), which LLVM optimises again with the caller. At run
    time the process binds each call to the first definition of that symbol it loaded, so
    which copy runs depended on what the process had compiled or loaded before: a process
    that compiled a pass itself ran the callee's own copy (compiled in its library first), a
    process that loaded the pass from numba's disk cache ran the caller's copy. With
    fast-math reassociation the two round differently: the same run of the same case gave
    different last bits with a cold and a warm cache, and a run that compiled one function
    in its own process parted from its reruns. Here the linked copies become `internal`
    once their caller's module is optimised (optimisation still sees them as `linkonce_odr`,
    so the code is what numba makes anyway): every call then binds to its caller's own copy,
    in every process, however the code was obtained. The module other callers link stays
    as numba makes it."""
    finalize = CPUCodeLibrary._finalize_final_module
    if getattr(finalize, "sphnb_binds_locally", False):
        return

    def finalize_binding_locally(self):
        module = self._final_module
        if self._shared_module is None:  # what other callers link: numba's own form of this module
            shared = module.clone()
            for fn in shared.functions:
                if not fn.is_declaration and fn.linkage == ll.Linkage.external:
                    fn.linkage = "linkonce_odr"
            self._shared_module = shared
        for fn in module.functions:
            if not fn.is_declaration and fn.linkage == ll.Linkage.linkonce_odr:
                fn.linkage = "internal"
        return finalize(self)

    finalize_binding_locally.sphnb_binds_locally = True
    CPUCodeLibrary._finalize_final_module = finalize_binding_locally


_bind_linked_copies_locally()

"""How sphnb compiles its small functions.

`term` compiles a module-level function on its own, cached on disk, with the fast-math
flags of the hot loops; `closure` does the same for functions a factory makes (numba
cannot key those on disk, so they are compiled in a process only when a cached pass that
contains them is not found). Neither is inlined at numba's level: callers reach them
through LLVM, which types and optimises each once per signature. Measured on the splash's
fused pair loop, inlining every term and vector helper into the numba IR of the pass
compiled 40 % slower and ran 10 to 20 % slower than this.

Every cached function of sphnb is keyed on a digest of all its sources (`SourcesKeyedCache`):
numba's own key is the function's file alone, and a function that takes the parameters'
named tuple (sphnb.params) would read the fields of a stale layout after an edit of
params.py alone.
"""
import hashlib
from pathlib import Path

import llvmlite.binding as ll
import numba as nb
from numba.core.caching import FunctionCache, NullCache
from numba.core.codegen import CPUCodeLibrary

# fast-math without 'nnan'/'ninf', so that NaN checks keep working
FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
JIT_OPTIONS = dict(fastmath=FASTMATH, error_model="numpy")

closure = nb.njit(**JIT_OPTIONS)


def _sources_digest():
    """SHA-256 over the package sources that compiled code is built from."""
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for path in sorted(list(here.glob("*.py")) + list((here / "physics").glob("*.py"))):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


SOURCES_DIGEST = _sources_digest()


class SourcesKeyedCache(FunctionCache):
    """numba's on-disk cache, keyed on a tag and on the digest of every sphnb source.

    numba keys a closure's cache entry on its pickled closure variables. These closures
    call other compiled closures, and a pickled dispatcher carries a per-process random
    identifier, so numba's key differs in every process and would never find the cache. The key here is the tag (the function, and for a pass its feature set)
    plus the digest of the sources, so any edit invalidates it."""

    def __init__(self, py_func, tag):
        super().__init__(py_func)
        self._sources_tag = f"{tag}:{SOURCES_DIGEST}"

    def _index_key(self, sig, codegen):
        return sig, codegen.magic_tuple(), (self._sources_tag,)


def disk_cached(dispatcher, tag):
    """Give a dispatcher made with cache=True a SourcesKeyedCache under `tag`, and a name of
    its own for `tag` (specialise: without it two cached specialisations could share a symbol
    in one process)."""
    if getattr(dispatcher, "_cache", None) is not None and not isinstance(dispatcher._cache, NullCache):
        specialise(dispatcher, tag)
        dispatcher._cache = SourcesKeyedCache(dispatcher.py_func, tag)
    return dispatcher


def term(fn):
    """Compile a module-level function on its own, cached on disk under the sources' digest."""
    dispatcher = nb.njit(cache=True, **JIT_OPTIONS)(fn)
    dispatcher._cache = SourcesKeyedCache(fn, f"{fn.__module__}.{fn.__qualname__}")
    return dispatcher


def specialise(dispatcher, key):
    """Give a function that a factory makes a name of its own for `key` (its compile-time
    constants), before it is first compiled: numba names a compiled function's symbol after
    its module, qualified name and a per-process counter, so two specialisations made by the
    same factory in two processes can carry the same symbol, and loaded from the disk cache
    into one process the first one loaded would serve both (a validation driver running the
    plain Riemann dam break, then the limited splash, would give the splash the plain solver).
    Returns the dispatcher."""
    py = dispatcher.py_func
    py.__qualname__ = f"{py.__qualname__}__{hashlib.sha256(key.encode()).hexdigest()[:12]}"
    return dispatcher

#: the functions a term record is made of: inlined into the loop shell at numba's level, so
#: the shell's one compiled loop holds every term of a pass
inline = nb.njit(inline="always", **JIT_OPTIONS)


def _bind_linked_copies_locally():
    """Make every compiled function call the copies of its callees that were compiled into it.

    numba compiles each function into a library of its own and links into every caller a copy
    of each callee (weak, `linkonce_odr`), which LLVM optimises again with the caller. A
    process binds each call to the first definition of that symbol it has loaded, so which
    copy runs would depend on what the process compiled or loaded before: the callee's own
    copy in a process that compiled the pass itself, the caller's copy in one that loaded it
    from numba's disk cache. With fast-math reassociation the two round differently, and the
    same run of the same case would differ in its last bits between a cold and a warm cache.
    Here the linked copies become `internal` once their caller's module is optimised
    (optimisation still sees them as `linkonce_odr`, so the code is what numba makes anyway):
    every call binds to its caller's own copy, in every process, however the code was
    obtained. The module other callers link is numba's own form of this one, made only when a
    caller first asks for it, so libraries nobody links cost no second copy."""
    finalize = CPUCodeLibrary._finalize_final_module
    if getattr(finalize, "sphnb_binds_locally", False):
        return

    def finalize_binding_locally(self):
        linked = []
        for fn in self._final_module.functions:
            if not fn.is_declaration and fn.linkage == ll.Linkage.linkonce_odr:
                fn.linkage = "internal"
                linked.append(fn.name)
        self._sphnb_linked_copies = frozenset(linked)
        return finalize(self)

    def module_for_linking(self):
        """numba's linkable form of the module: its exported and its linked functions weak."""
        self._ensure_finalized()
        if self._shared_module is None:
            shared = self._final_module.clone()
            linked = getattr(self, "_sphnb_linked_copies", frozenset())
            for fn in shared.functions:
                if not fn.is_declaration and (fn.linkage == ll.Linkage.external or fn.name in linked):
                    fn.linkage = "linkonce_odr"
            self._shared_module = shared
        return self._shared_module

    finalize_binding_locally.sphnb_binds_locally = True
    CPUCodeLibrary._finalize_final_module = finalize_binding_locally
    CPUCodeLibrary._get_module_for_linking = module_for_linking


_bind_linked_copies_locally()

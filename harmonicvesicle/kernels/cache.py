"""The kernel cache: load a truncation's verified kernel, or build it once (codegen) on a miss.

Stage: kernels. The only place where the runtime calls the build stage (``codegen.emit``, which
needs sympy); a cached run never imports sympy. A miss is said on stderr before the derivation (what
is derived, about how long it takes, where it is cached) and when it is done, so that a cold start is
not mistaken for a hung job; ``notify`` (or HARMONICVESICLE_QUIET=1) silences or redirects it.
Imports codegen (keys, emit) and the kernels' loader only.
"""

from __future__ import annotations

import math
import os
import sys
import time

_DEFAULT = object()          # notify not given: stderr, unless HARMONICVESICLE_QUIET=1

#: seconds to derive and emit a kernel from an empty cache (the couplings cache empty too), in a fresh process:
#: {(hydrodynamics, energy order): {q_max: s}}, odd modes (all m). Measured 2026-12-23 on the project's 2-core
#: machine while other jobs ran (load 1 to 2; about 4 for order 4 at q_max 8 and the leading order at 12), each
#: figure from a fresh process with HARMONICVESICLE_CACHE an empty folder:
#:   for q in 2 3 4 5 6 7 8 9 10 12; do d=$(mktemp -d); HARMONICVESICLE_CACHE=$d python -c "import time; \
#:   t=time.perf_counter(); from codegen.keys import TruncationKey; from codegen.emit import emit; \
#:   emit(TruncationKey($q), '$d'); print($q, time.perf_counter()-t)"; done
#: (the same with TruncationKey(q, energy_order=4) and TruncationKey(q, hydrodynamics='second')); the leading
#: order at q_max 16 and order 4 at q_max 10 are the figures of docs/codegen.md (python -m benchmarks.codegen_cost).
#: A truncation with even modes only or symmetric modes only has fewer modes: its estimate is an upper bound.
#: numba's first compilation of the model's functions (2 to 4 s, once per machine: numba caches it) is not in it.
EMIT_SECONDS = {
    ("leading", 3): {2: 2.2, 3: 2.6, 4: 2.4, 5: 4.0, 6: 4.1, 7: 3.3, 8: 3.9, 9: 5.0, 10: 8.3, 12: 28.1, 16: 52.6},
    ("second", 3): {2: 3.0, 4: 4.7, 6: 7.6, 8: 10.7, 10: 17.1},
    ("leading", 4): {2: 5.0, 4: 3.7, 6: 8.6, 8: 64.0, 10: 283.0},
}
#: beyond a table's last q_max the cost grows as the number of couplings, about q_max^4.6 (docs/codegen.md)
EMIT_GROWTH_EXPONENT = 4.6


def emit_seconds(key) -> float:
    """About how many seconds deriving and emitting ``key``'s kernel takes (EMIT_SECONDS, interpolated
    linearly in q_max; beyond the table as q_max^EMIT_GROWTH_EXPONENT). Order 4 with second-order
    hydrodynamics: the order-4 figure times the second/leading ratio."""
    hyd = getattr(key, "hydrodynamics", "leading")
    order = getattr(key, "energy_order", 3)
    table = EMIT_SECONDS.get((hyd, order))
    if table is None:
        lead, sec = EMIT_SECONDS[("leading", 3)], EMIT_SECONDS[("second", 3)]
        return _from_table(EMIT_SECONDS[("leading", order)], key.q_max) * \
            _from_table(sec, key.q_max) / _from_table(lead, key.q_max)
    return _from_table(table, key.q_max)


def _from_table(table: dict, q: int) -> float:
    qs = sorted(table)
    if q <= qs[0]:
        return table[qs[0]]
    if q >= qs[-1]:
        return table[qs[-1]] * (q / qs[-1]) ** EMIT_GROWTH_EXPONENT
    hi = next(k for k in qs if k >= q)
    lo = max(k for k in qs if k <= q)
    if hi == lo:
        return table[lo]
    return table[lo] + (table[hi] - table[lo]) * (q - lo) / (hi - lo)


def _rounded(seconds: float) -> str:
    """A duration for the notice: "5 s", "40 s", "3 min", never more digits than the estimate deserves."""
    if seconds < 10:
        return f"{max(1, math.ceil(seconds))} s"
    if seconds < 90:
        return f"{int(5 * math.ceil(seconds / 5))} s"
    return f"{math.ceil(seconds / 60)} min"


def describe(key) -> str:
    """The truncation in words: "q_max 4 kernel (odd modes, leading order, energy order 3"."""
    modes = "odd modes" if key.odd else "even modes"
    if key.symmetric_only:
        modes += ", symmetric only"
    hyd = "leading order" if key.hydrodynamics == "leading" else "second-order hydrodynamics"
    return f"q_max {key.q_max} kernel ({modes}, {hyd}, energy order {key.energy_order}"


def numba_will_compile(functions) -> bool:
    """Whether calling these numba dispatchers (``@njit(cache=True)`` functions) will compile now, rather than
    load numba's on-disk cache: one of them has no signature yet in this process and no usable cache index
    (absent, or stale: its source changed). Cheap (a file check and a small pickle per function), so that a
    caller can say "compiling ..." before the first call. Uses numba's dispatcher internals (``_cache``); where
    they are not there (another numba) it answers False: no notice rather than a wrong one."""
    try:
        for f in functions:
            if f.signatures:
                continue
            cache_file = getattr(f._cache, "_cache_file", None)
            if cache_file is None or not cache_file._load_index():       # no cache, or none usable
                return True
    except Exception:
        return False
    return False


#: seconds of numba's first compilation of a run's functions on a machine (NUMBA_CACHE_DIR an empty folder): a
#: q_max 4 scene of 20 records ran 82 s against 7 s with numba's cache warm (2 cores, load about 3, 2026-12-23:
#: d=$(mktemp -d); NUMBA_CACHE_DIR=$d python -c "...run_scene(...)"); the kernel derivation is not in it
NUMBA_FIRST_COMPILE_S = 75.0


def announce_compilation(functions, what: str = "the run's model and integrator functions",
                         seconds: float = NUMBA_FIRST_COMPILE_S, notify=_DEFAULT) -> bool:
    """Say in one line, before the first call of ``functions`` (numba dispatchers), that numba is about to
    compile them (:func:`numba_will_compile`), about how long it takes (``seconds``: the default is a whole
    run's) and where numba caches them; returns whether it said so (the caller may then say when the first
    call is done). ``notify`` as in :func:`kernel_for`."""
    functions = list(functions)
    if not numba_will_compile(functions):
        return False
    if notify is _DEFAULT:
        notify = _default_notify()
    if notify is None:
        return False
    where = next((getattr(f._cache, "_cache_path", None) for f in functions
                  if getattr(f._cache, "_cache_file", None) is not None), None)
    notify(f"harmonicvesicle: compiling {what} (numba; about {_rounded(seconds)}, "
           + (f"once: numba then caches them in {where}" if where else "in every process: they are not cached")
           + ") ...")
    return True


def notice(line: str) -> None:
    """One line to the cache's notices (stderr; nowhere with HARMONICVESICLE_QUIET=1)."""
    notify = _default_notify()
    if notify is not None:
        notify(line)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _default_notify():
    """Where the cache's notices go: stderr, or nowhere with HARMONICVESICLE_QUIET=1 (the cli's -q)."""
    return None if os.environ.get("HARMONICVESICLE_QUIET", "") not in ("", "0") else _stderr


def kernel_for(key, cache_dir: str | None = None, notify=_DEFAULT):
    """The compiled kernel of a truncation key: from the cache, or generated now (needs sympy).

    A miss is said in one line before the derivation and one line when it is done, through ``notify``
    (a callable taking one line; default: stderr unless HARMONICVESICLE_QUIET=1; None: silent)."""
    from harmonicvesicle.kernels.loader import KernelError, find_kernel, kernel_path

    try:
        return find_kernel(key, cache_dir)
    except KernelError:
        from codegen.emit import emit
        from harmonicvesicle.kernels.loader import load_kernel

        if notify is _DEFAULT:
            notify = _default_notify()
        path = kernel_path(key, cache_dir)
        if notify is not None:
            why = "" if not os.path.exists(path) else "; the cached file failed verification, it is replaced"
            notify(f"harmonicvesicle: deriving the {describe(key)}; about {_rounded(emit_seconds(key))}, once: "
                   f"it is then cached in {os.path.dirname(path)}{why}) ...")
        t0 = time.perf_counter()
        kernel = load_kernel(emit(key, cache_dir), key)
        if notify is not None:
            notify(f"harmonicvesicle: the q_max {key.q_max} kernel is derived and cached "
                   f"({time.perf_counter() - t0:.1f} s)")
        return kernel

"""The batched path's three passes over the coupling tables, generated per truncation as straight-line code.

Stage: solvers. The table-driven block passes of :mod:`harmonicvesicle.solvers.batched` (gradients of energy
and area, the area-Hessian product, the area polynomial along the projection line) loop over the table
entries and, inside, over a block of realisations; their accumulators live in memory, so every entry costs a
load and a store of each accumulator besides its two or three state loads, and the passes run at about a
quarter of the FMA peak (docs/numerics.md, "Batched ensembles"). Here each pass is emitted once per
truncation as LLVM IR in which the table is unrolled: one loop over the block per output mode (per
polynomial for the area), in vectors of ``WIDTH`` realisations, whose body is every entry of that mode with
its indices and coefficients as constants; the accumulators stay in registers and the state rows in L1.
Every realisation sees the same floating-point operations in the same order as in the table-driven passes
(plain IEEE multiplies and adds, no contraction into FMAs, no reassociation): the same bits, which
``tests/unit/solvers/test_block_kernels.py`` checks against them at every truncation it builds.

The passes are numba ``cfunc`` objects (first-class functions: the block stepper is compiled and cached once
and called with any truncation's passes). Their machine code is cached by numba next to a small Python file
written under the kernel cache directory (``block_kernels/<digest>.py``), one per digest of the tables, the
generator's source and its vector width: numba keys its cache by that file. The file's text is generated
here and compared byte for byte with what is on disk before it is imported, so nothing from the cache
directory runs unless it is exactly this module's own text (a file that differs is written again).
Generating and compiling the three passes costs seconds to a minute the first time at a truncation
(measured in docs/numerics.md); ``simulate_ensemble(block_kernels=...)`` chooses them or the table-driven
passes. May import: numba, llvmlite, numpy, the kernels' cache directory, the model's problem.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import sys
import warnings
from pathlib import Path

import numpy as np
from llvmlite import ir
from numba import cfunc, types
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.extending import intrinsic

from harmonicvesicle.io.files import atomic_write_bytes
from harmonicvesicle.kernels.cache import notice
from harmonicvesicle.kernels.loader import cache_directory

# numba calls its first-class function types experimental; the block stepper's use of them (cfuncs passed
# and called, nothing else) is covered by the bit-for-bit tests against the table-driven passes (the message
# may start with numba's terminal colour codes, hence the leading .*)
warnings.filterwarnings("ignore", message=".*First-class function type feature is experimental",
                        category=NumbaExperimentalFeatureWarning)

GENERATOR_VERSION = 1
WIDTH = 8                  # realisations per vector: one AVX-512 register, two AVX2 ones
#: seconds of the first compilation per output-ordered entry of the gradient and Hessian tables (one thread,
#: load about 1.8 on 2 cores: q_max 4 cubic 918 entries 4.5 s, q_max 6 cubic 5970 entries 41 s, q_max 4
#: quartic 9446 entries 54 s, q_max 8 cubic 22920 entries about 150 s)
COMPILE_S_PER_ENTRY = 0.0065
#: "auto" generates the passes where they are compiled already or compiling them is estimated to take at
#: most this long (q_max <= 6 with the cubic energy, q_max 4 with the quartic); "generated" always does
AUTO_MAX_COMPILE_S = 70.0

_F8P = types.CPointer(types.float64)
SIG_GRADIENTS = types.void(_F8P, _F8P, _F8P, types.intp)                 # u, ge, ga, nb
SIG_HESSIAN = types.void(_F8P, _F8P, _F8P, types.intp)                   # u, v, out, nb
SIG_AREA = types.void(_F8P, _F8P, _F8P, types.intp, types.float64)       # u, v, coef, nb, area constant
_D = ir.DoubleType()


# ------------------------------------------------------------------ the IR of one pass
class _Emitter:
    """Loops over the block (vector part, then the scalar rest) with state loads at (row, e) of (rows, nb)
    arrays given by pointers."""

    def __init__(self, builder, nb):
        self.b = builder
        self.nb = nb
        self.I = nb.type

    def const(self, T, value):
        value = float(value)
        return ir.Constant(T, value) if T is _D else ir.Constant(T, [value] * T.count)

    def splat(self, T, value):
        """A runtime double as a scalar or a vector of WIDTH copies."""
        if T is _D:
            return value
        one = self.b.insert_element(ir.Constant(T, ir.Undefined), value, ir.Constant(ir.IntType(32), 0))
        return self.b.shuffle_vector(one, ir.Constant(T, ir.Undefined), ir.Constant(ir.VectorType(ir.IntType(32), WIDTH), [0] * WIDTH))

    def blocked(self, body):
        """body(T, load, store) emitted for vectors of WIDTH realisations and then for the scalar rest."""
        V = ir.VectorType(_D, WIDTH)
        rest = self._loop(ir.Constant(self.I, 0), WIDTH, lambda e: body(V, *self._access(e, V)))
        self._loop(rest, 1, lambda e: body(_D, *self._access(e, _D)))

    def _access(self, e, T):
        b, I = self.b, self.I

        def address(ptr, row):
            p = b.gep(ptr, [b.add(b.mul(ir.Constant(I, int(row)), self.nb), e)])
            return p if T is _D else b.bitcast(p, T.as_pointer())

        def load(ptr, row):
            return b.load(address(ptr, row), align=8)

        def store(ptr, row, value):
            b.store(value, address(ptr, row), align=8)
        return load, store

    def _loop(self, start, step, body):
        """for e = start; e + step <= nb; e += step: body(e). Returns the first e not done."""
        b, I = self.b, self.I
        pre = b.block
        head = b.function.append_basic_block()
        loop = b.function.append_basic_block()
        done = b.function.append_basic_block()
        last = ir.Constant(I, step - 1)
        b.branch(head)
        b.position_at_end(head)
        e = b.phi(I)
        e.add_incoming(start, pre)
        b.cbranch(b.icmp_signed("<", b.add(e, last), self.nb), loop, done)
        b.position_at_end(loop)
        body(e)
        e.add_incoming(b.add(e, ir.Constant(I, step)), b.block)
        b.branch(head)
        b.position_at_end(done)
        return e


def _gradients_ir(em, ptrs, quad, p3, i3, c3, p4, i4, c4):
    """As batched._gradients_b: acc = 2 quad[i] u_i, then every entry's c * prod, in the table's order."""
    b = em.b
    u, ge, ga = ptrs
    for i in range(len(quad)):
        def body(T, load, store, i=i):
            ui = load(u, i)
            ae = b.fmul(em.const(T, 2.0 * quad[i, 0]), ui)
            aa = b.fmul(em.const(T, 2.0 * quad[i, 1]), ui)
            for q in range(p3[i], p3[i + 1]):
                prod = b.fmul(load(u, i3[q, 0]), load(u, i3[q, 1]))
                ae = b.fadd(ae, b.fmul(em.const(T, c3[q, 0]), prod))
                aa = b.fadd(aa, b.fmul(em.const(T, c3[q, 1]), prod))
            for q in range(p4[i], p4[i + 1]):
                prod = b.fmul(b.fmul(load(u, i4[q, 0]), load(u, i4[q, 1])), load(u, i4[q, 2]))
                ae = b.fadd(ae, b.fmul(em.const(T, c4[q, 0]), prod))
                aa = b.fadd(aa, b.fmul(em.const(T, c4[q, 1]), prod))
            store(ge, i, ae)
            store(ga, i, aa)
        em.blocked(body)


def _hessian_ir(em, ptrs, quad, p3, i3, c3, p4, i4, c4):
    """As batched._area_hessian_times_b."""
    b = em.b
    u, v, out = ptrs
    for i in range(len(quad)):
        def body(T, load, store, i=i):
            acc = b.fmul(em.const(T, 2.0 * quad[i, 1]), load(v, i))
            for q in range(p3[i], p3[i + 1]):
                x, y = i3[q]
                s = b.fadd(b.fmul(load(v, x), load(u, y)), b.fmul(load(u, x), load(v, y)))
                acc = b.fadd(acc, b.fmul(em.const(T, c3[q]), s))
            for q in range(p4[i], p4[i + 1]):
                x, y, z = i4[q]
                t1 = b.fmul(b.fmul(load(v, x), load(u, y)), load(u, z))
                t2 = b.fmul(b.fmul(load(u, x), load(v, y)), load(u, z))
                t3 = b.fmul(b.fmul(load(u, x), load(u, y)), load(v, z))
                acc = b.fadd(acc, b.fmul(em.const(T, c4[q]), b.fadd(b.fadd(t1, t2), t3)))
            store(out, i, acc)
        em.blocked(body)


def _area_ir(em, ptrs, area_constant, quad, ci, cc, qi, qc):
    """As batched._area_along_b: coef[p] of A(u + mu v) = sum_p coef[p] mu^p (area_constant: the runtime
    double)."""
    b = em.b
    u, v, coef = ptrs

    def m3(x, y, z):
        return b.fmul(b.fmul(x, y), z)

    def body(T, load, store):
        zero = em.const(T, 0.0)
        c = [em.splat(T, area_constant), zero, zero, zero, zero]
        for i in range(len(quad)):
            ui, vi = load(u, i), load(v, i)
            c[0] = b.fadd(c[0], m3(em.const(T, quad[i, 1]), ui, ui))
            c[1] = b.fadd(c[1], m3(em.const(T, 2.0 * quad[i, 1]), ui, vi))
            c[2] = b.fadd(c[2], m3(em.const(T, quad[i, 1]), vi, vi))
        for t in range(len(ci)):
            if cc[t, 1] == 0.0:
                continue
            k = em.const(T, cc[t, 1])
            ui, uj, uk = (load(u, ci[t, s]) for s in range(3))
            vi, vj, vk = (load(v, ci[t, s]) for s in range(3))
            c[0] = b.fadd(c[0], b.fmul(m3(k, ui, uj), uk))
            c[1] = b.fadd(c[1], b.fmul(k, b.fadd(b.fadd(m3(vi, uj, uk), m3(ui, vj, uk)), m3(ui, uj, vk))))
            c[2] = b.fadd(c[2], b.fmul(k, b.fadd(b.fadd(m3(ui, vj, vk), m3(vi, uj, vk)), m3(vi, vj, uk))))
            c[3] = b.fadd(c[3], b.fmul(m3(k, vi, vj), vk))
        for t in range(len(qi)):
            if qc[t, 1] == 0.0:
                continue
            k = em.const(T, qc[t, 1])
            a0, a1, a2, a3 = (load(u, qi[t, s]) for s in range(4))
            b0, b1, b2, b3 = (load(v, qi[t, s]) for s in range(4))
            p01_0, p01_1, p01_2 = b.fmul(a0, a1), b.fadd(b.fmul(a0, b1), b.fmul(b0, a1)), b.fmul(b0, b1)
            p23_0, p23_1, p23_2 = b.fmul(a2, a3), b.fadd(b.fmul(a2, b3), b.fmul(b2, a3)), b.fmul(b2, b3)
            c[0] = b.fadd(c[0], m3(k, p01_0, p23_0))
            c[1] = b.fadd(c[1], b.fmul(k, b.fadd(b.fmul(p01_0, p23_1), b.fmul(p01_1, p23_0))))
            s2 = b.fadd(b.fadd(b.fmul(p01_0, p23_2), b.fmul(p01_1, p23_1)), b.fmul(p01_2, p23_0))
            c[2] = b.fadd(c[2], b.fmul(k, s2))
            c[3] = b.fadd(c[3], b.fmul(k, b.fadd(b.fmul(p01_1, p23_2), b.fmul(p01_2, p23_1))))
            c[4] = b.fadd(c[4], m3(k, p01_2, p23_2))
        for p in range(5):
            store(coef, p, c[p])
    em.blocked(body)


def _pass_intrinsic(emit, tables, with_constant=False):
    """A numba intrinsic whose body is the pass `emit` over `tables` (three pointers, nb[, a double])."""
    def codegen(context, builder, signature, args):
        em = _Emitter(builder, args[3])
        if with_constant:
            emit(em, args[:3], args[4], *tables)
        else:
            emit(em, args[:3], *tables)
        return context.get_dummy_value()

    if with_constant:
        @intrinsic
        def kernel(typingctx, a, b, c, nb, constant):
            return types.void(a, b, c, nb, constant), codegen
    else:
        @intrinsic
        def kernel(typingctx, a, b, c, nb):
            return types.void(a, b, c, nb), codegen
    return kernel


# ------------------------------------------------------------------ the tables, their digest, the cached file
def block_tables(problem, ordered):
    """The arrays the three passes are generated from (``ordered``: batched.output_ordered_tables)."""
    (gp3, gi3, gc3, gp4, gi4, gc4), (hp3, hi3, hc3, hp4, hi4, hc4) = ordered
    quad = np.asarray(problem.quad, dtype=np.float64)
    return {"gradients": (quad, gp3, gi3, gc3, gp4, gi4, gc4),
            "hessian": (quad, hp3, hi3, hc3, hp4, hi4, hc4),
            "area": (quad, problem.cubic_index, problem.cubic_coef, problem.quartic_index, problem.quartic_coef)}


def tables_digest(tables) -> str:
    """sha256 of the tables (shapes, dtypes, bytes), this module's source and the vector width."""
    h = hashlib.sha256(f"block kernels {GENERATOR_VERSION} width {WIDTH}\n".encode())
    h.update(_source_bytes())
    for name in sorted(tables):
        h.update(name.encode())
        for a in tables[name]:
            a = np.ascontiguousarray(a)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


@functools.cache
def _source_bytes() -> bytes:
    """This module's source, read once per process (every ensemble call digests its tables with it)."""
    return Path(__file__).read_bytes()


_PENDING: dict[str, dict] = {}
_LOADED: dict[str, tuple] = {}


def pending_intrinsics(digest: str):
    """The three intrinsics of the tables registered under `digest` (called by the generated file)."""
    t = _PENDING[digest]
    return (_pass_intrinsic(_gradients_ir, t["gradients"]), _pass_intrinsic(_hessian_ir, t["hessian"]),
            _pass_intrinsic(_area_ir, t["area"], with_constant=True))


_FILE_TEXT = '''"""The batched passes for the coupling tables of digest {digest}.

Written by harmonicvesicle.solvers.block_kernels (generator version {version}), which compares this text
with its own before importing it; numba caches the compiled passes keyed by this file.
"""
from numba import cfunc

from harmonicvesicle.solvers import block_kernels as _bk

_g, _h, _a = _bk.pending_intrinsics("{digest}")


@cfunc(_bk.SIG_GRADIENTS, cache=True)
def gradients(u, ge, ga, nb):
    _g(u, ge, ga, nb)


@cfunc(_bk.SIG_HESSIAN, cache=True)
def hessian_times(u, v, out, nb):
    _h(u, v, out, nb)


@cfunc(_bk.SIG_AREA, cache=True)
def area_along(u, v, coef, nb, area_constant):
    _a(u, v, coef, nb, area_constant)
'''


def generated_passes(problem, ordered, cache_dir: str | None = None):
    """(gradients, hessian_times, area_along): the three cfuncs of this problem's tables, generated and
    compiled on first use at a truncation and cached on disk (module docstring)."""
    tables, digest, path = _paths(problem, ordered, cache_dir)
    if digest in _LOADED:
        return _LOADED[digest]
    folder = path.parent
    text = _FILE_TEXT.format(digest=digest, version=GENERATOR_VERSION).encode()
    try:
        current = path.read_bytes()
    except OSError:
        current = None
    if current != text:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(path, text, fsync=False)
        except OSError as e:
            raise OSError(f"{path}: cannot write the generated batched passes ({e.strerror or e})") from None
    _PENDING[digest] = tables
    name = f"harmonicvesicle_block_passes_{digest[:32]}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    if path.read_bytes() != text:                  # changed between the check and the import
        raise RuntimeError(f"{path}: the generated block kernel file changed while it was loaded")
    marker = path.with_suffix(".compiled")
    if not marker.exists():
        notice(f"harmonicvesicle: generating and compiling the batched passes over this truncation's coupling "
               f"tables (numba; about {compile_estimate(ordered):.0f} s, once: cached in {folder}) ...")
    sys.modules[name] = module                     # numba's cache finds the module's globals by its name
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    try:
        marker.touch()
    except OSError:
        pass                                       # the notice is then given again: nothing else depends on it
    _LOADED[digest] = (module.gradients, module.hessian_times, module.area_along)
    return _LOADED[digest]


@cfunc(SIG_GRADIENTS, cache=True)
def _no_gradients(u, ge, ga, nb):
    """Stands in for the generated passes when the block stepper takes the table-driven ones."""


@cfunc(SIG_HESSIAN, cache=True)
def _no_hessian(u, v, out, nb):
    """As _no_gradients."""


@cfunc(SIG_AREA, cache=True)
def _no_area(u, v, coef, nb, area_constant):
    """As _no_gradients."""


TABLE_DRIVEN = (_no_gradients, _no_hessian, _no_area)


def compile_estimate(ordered) -> float:
    """Estimated seconds of the first compilation of the passes of these output-ordered tables."""
    (gp3, _, _, gp4, _, _), (hp3, _, _, hp4, _, _) = ordered
    return COMPILE_S_PER_ENTRY * float(gp3[-1] + gp4[-1] + hp3[-1] + hp4[-1])


def check_choice(choice: str) -> str:
    if choice not in ("auto", "generated", "tables"):
        raise ValueError(f"block_kernels must be 'auto', 'generated' or 'tables', not {choice!r}")
    return choice


def use_generated(choice: str, problem, ordered, cache_dir: str | None = None) -> bool:
    """Whether ``block_kernels=choice`` takes the generated passes: "generated", "tables", or "auto" (where
    they are compiled already, or their first compilation is estimated at most AUTO_MAX_COMPILE_S)."""
    if check_choice(choice) != "auto":
        return choice == "generated"
    return compile_estimate(ordered) <= AUTO_MAX_COMPILE_S or _marker(problem, ordered, cache_dir).exists()


def _paths(problem, ordered, cache_dir):
    tables = block_tables(problem, ordered)
    digest = tables_digest(tables)
    folder = Path(cache_directory(cache_dir)) / "block_kernels"
    return tables, digest, folder / f"passes_{digest[:32]}.py"


def _marker(problem, ordered, cache_dir):
    return _paths(problem, ordered, cache_dir)[2].with_suffix(".compiled")


@intrinsic
def data_pointer(typingctx, arr):
    """The data pointer of an array (for the passes' cfunc calls: C-contiguous (rows, nb) blocks)."""
    def codegen(context, builder, signature, args):
        return context.make_array(signature.args[0])(context, builder, args[0]).data
    return types.CPointer(arr.dtype)(arr), codegen


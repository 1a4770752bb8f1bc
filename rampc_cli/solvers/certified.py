"""Certified bounds of plant constants: interval arithmetic with outward rounding on a CasADi
SX expression graph, refined by bisecting the box (branch and bound).

What is bounded: ``sup_{z ∈ box} ‖F(z)‖`` for ``F`` a vector (``f_max`` (4.7), F̄) or a
matrix (the Jacobians: ``l_x`` (2.3), (4.6), ``l_u`` (2.3), ``L_f`` (3.13); on a convex box
``sup ‖∂f/∂x‖`` is the Lipschitz constant in the induced norm), norms ``"2"`` and ``"inf"``.

How: :func:`enclose` walks the instructions of an SX ``Function`` (``instruction_id``,
``instruction_input``, ``instruction_output``, ``instruction_constant``) on a batch of boxes
at once, every register a pair of numpy arrays ``(lo, hi)``. Rounding is outward: the
IEEE-754 operations ``+ − × ÷ √`` are correctly rounded, so one ``np.nextafter`` step out
covers them; libm's ``sin``, ``exp``, ``log``, ``pow``, … are not guaranteed correctly
rounded, so their results are widened by ``LIBM_REL`` (2⁻⁴⁴ ≈ 256 ulp, far above glibc's
documented ≤ 2 ulp). A domain violation (``log`` of an interval reaching 0, ``÷`` by an
interval containing 0, …) gives ``[−∞, ∞]``: never a wrong finite bound. The norm of an
interval matrix is bounded by ``‖·‖∞ ≤ max_i Σ_j mag(J_ij)`` (exact for the interval
matrix) and ``‖·‖₂ ≤ min(‖|J|‖₂, ‖J_c‖₂ + ‖R‖₂)`` (midpoint–radius; ``‖|J|‖₂`` by the
Collatz–Wielandt bound, ``‖J_c‖₂`` by LAPACK's SVD plus a relative margin ``1e-10``).

:func:`sup_norm` keeps a list of boxes, bisects the ones with the largest bound (along their
widest coordinate, scaled by the box, among the coordinates ``F`` depends on) and evaluates
each child's midpoint as a point interval: the mignitude-based norm of that point enclosure
is a *rigorous lower bound* of the supremum. Samples (vertices + uniform) and a local ascent
(scipy Powell) from the best points raise the lower bound. It stops when
``upper − lower ≤ rel_gap · lower`` (default 5 %) or the time budget is spent, and reports the
gap reached. docs/ecosystem.md says why this is numpy and not mpmath's ``iv`` context (which
:func:`enclose_mpmath` uses, as an independent reference in the tests).
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from rampc_cli.config.lazy import lazy

ca = lazy("casadi")

INF = math.inf
EPS = float(np.finfo(float).eps)
LIBM_REL = 2.0 ** -44  # relative widening of libm results (module docstring)
TINY = 5e-324
PI_LO, PI_HI = np.nextafter(math.pi, 0.0), np.nextafter(math.pi, 4.0)


class NotCertifiable(ValueError):
    """The expression uses an operation the interval walk does not know (or is not SX)."""


# ----------------------------------------------------------------------------- rounding
def _dn(v):
    """At least one ulp below ``v`` (``|v|·ε`` is ≥ 1 ulp; ``TINY`` covers 0 and subnormals;
    ``+∞`` gives NaN, which :func:`_clean` turns into ``−∞``)."""
    return v - (np.abs(v) * EPS + TINY)


def _up(v):
    return v + (np.abs(v) * EPS + TINY)


def _wdn(v):  # libm result, outward
    return v - (np.abs(v) * LIBM_REL + TINY)


def _wup(v):
    return v + (np.abs(v) * LIBM_REL + TINY)


def _clean(lo, hi):
    """NaN endpoints (∞ − ∞, ∞/∞, a domain error) become ∞: the enclosure stays sound."""
    return np.where(np.isnan(lo), -INF, lo), np.where(np.isnan(hi), INF, hi)


def _entire(like):
    return np.full(np.shape(like), -INF), np.full(np.shape(like), INF)


def _point(a) -> bool:
    lo, hi = a
    return type(lo) is np.float64 and lo == hi


# ----------------------------------------------------------------------------- operations
def i_add(a, b):
    with np.errstate(invalid="ignore"):
        return _clean(_dn(a[0] + b[0]), _up(a[1] + b[1]))


def i_sub(a, b):
    with np.errstate(invalid="ignore"):
        return _clean(_dn(a[0] - b[1]), _up(a[1] - b[0]))


def i_neg(a):
    return -a[1], -a[0]


def i_twice(a):
    return 2.0 * a[0], 2.0 * a[1]  # exact (a power of two; overflow goes to ±∞ soundly)


def i_mul(a, b):
    if _point(b):
        a, b = b, a
    if _point(a):  # multiplication by a constant: two products
        c = float(a[0])
        if c == 0.0:
            return np.zeros(np.shape(b[0])), np.zeros(np.shape(b[0]))
        p, q = c * b[0], c * b[1]
        lo, hi = (p, q) if c > 0 else (q, p)
        with np.errstate(invalid="ignore"):
            return _clean(_dn(lo), _up(hi))
    with np.errstate(invalid="ignore"):
        p1, p2, p3, p4 = a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]
        # np.fmin/fmax skip NaN: 0 · ∞ (the product set of {0} and ℝ is {0}) drops out
        lo = np.fmin(np.fmin(p1, p2), np.fmin(p3, p4))
        hi = np.fmax(np.fmax(p1, p2), np.fmax(p3, p4))
        lo, hi = _dn(np.where(np.isnan(lo), 0.0, lo)), _up(np.where(np.isnan(hi), 0.0, hi))
        return _clean(lo, hi)


def i_inv(a):
    lo, hi = np.broadcast_arrays(*a)
    zero = (lo <= 0) & (hi >= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rlo, rhi = _dn(1.0 / hi), _up(1.0 / lo)
        return _clean(np.where(zero, -INF, rlo), np.where(zero, INF, rhi))


def i_div(a, b):
    if _point(b) and b[0] != 0.0:
        c = float(b[0])
        p, q = a[0] / c, a[1] / c
        lo, hi = (p, q) if c > 0 else (q, p)
        with np.errstate(invalid="ignore"):
            return _clean(_dn(lo), _up(hi))
    bl, bh = b
    zero = (bl <= 0) & (bh >= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        q1, q2, q3, q4 = a[0] / bl, a[0] / bh, a[1] / bl, a[1] / bh
        # np.minimum/maximum propagate NaN (∞/∞: nothing known), which _clean makes ∓∞
        lo = np.minimum(np.minimum(q1, q2), np.minimum(q3, q4))
        hi = np.maximum(np.maximum(q1, q2), np.maximum(q3, q4))
        return _clean(np.where(zero, -INF, _dn(lo)), np.where(zero, INF, _up(hi)))


def i_sq(a):
    lo, hi = np.broadcast_arrays(*a)
    l2, h2 = lo * lo, hi * hi
    mx = _up(np.maximum(l2, h2))
    mn = np.where(lo >= 0, l2, np.where(hi <= 0, h2, 0.0))
    return np.maximum(_dn(mn), 0.0), mx


def _mag(a):
    return np.maximum(np.abs(a[0]), np.abs(a[1]))


def _mig(a):
    lo, hi = a
    return np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))


def i_fabs(a):
    return _mig(a), _mag(a)


def _monotone(fn, a, lo_dom=-INF, hi_dom=INF, increasing=True, open_lo=False):
    """A monotone libm function on its domain ``[lo_dom, hi_dom]``: outside it, ``[−∞, ∞]``."""
    lo, hi = np.broadcast_arrays(*a)
    bad = (lo < lo_dom) | (hi > hi_dom) | ((lo <= lo_dom) if open_lo else False)
    with np.errstate(all="ignore"):
        p, q = fn(np.clip(lo, lo_dom, hi_dom)), fn(np.clip(hi, lo_dom, hi_dom))
    rl, rh = (p, q) if increasing else (q, p)
    rl, rh = _clean(_wdn(rl), _wup(rh))
    return np.where(bad, -INF, rl), np.where(bad, INF, rh)


def i_exp(a):
    lo, hi = _monotone(np.exp, a)
    return np.maximum(lo, 0.0), hi


def i_log(a):
    lo, hi = np.broadcast_arrays(*a)
    with np.errstate(all="ignore"):
        rl, rh = _wdn(np.log(lo)), _wup(np.log(hi))
    rl = np.where(lo <= 0, -INF, rl)  # log → −∞ at 0
    bad = lo < 0  # log of a negative number is NaN: f is not defined on the whole box
    return _clean(np.where(bad, -INF, rl), np.where(bad, INF, rh))


def i_sqrt(a):
    lo, hi = np.broadcast_arrays(*a)
    with np.errstate(all="ignore"):
        rl, rh = _dn(np.sqrt(np.maximum(lo, 0.0))), _up(np.sqrt(hi))
    bad = lo < 0  # √ of a negative number is NaN: f is not defined on the whole box
    return np.where(bad, -INF, np.maximum(rl, 0.0)), np.where(bad, INF, rh)


def _contains(lo, hi, phase):
    """Whether ``[lo, hi]`` (widened slightly, so no point is missed) contains ``phase + 2kπ``."""
    d = 1e-9 * (1.0 + np.abs(lo) + np.abs(hi))
    k = np.ceil((lo - d - phase) / (2 * math.pi))
    return phase + 2 * math.pi * k <= hi + d


def _trig(fn, a, max_at, min_at):
    lo, hi = np.broadcast_arrays(*a)
    with np.errstate(all="ignore"):
        p, q = fn(lo), fn(hi)
    rl, rh = _wdn(np.minimum(p, q)), _wup(np.maximum(p, q))
    full = ~(np.isfinite(lo) & np.isfinite(hi)) | (hi - lo >= 2 * math.pi)
    rh = np.where(full | _contains(lo, hi, max_at), 1.0, np.minimum(rh, 1.0))
    rl = np.where(full | _contains(lo, hi, min_at), -1.0, np.maximum(rl, -1.0))
    return rl, rh


def i_sin(a):
    return _trig(np.sin, a, math.pi / 2, -math.pi / 2)


def i_cos(a):
    return _trig(np.cos, a, 0.0, math.pi)


def i_tan(a):
    lo, hi = np.broadcast_arrays(*a)
    pole = _contains(lo, hi, math.pi / 2) | _contains(lo, hi, -math.pi / 2) | (hi - lo >= math.pi)
    rl, rh = _monotone(np.tan, (lo, hi))
    return np.where(pole, -INF, rl), np.where(pole, INF, rh)


def i_cosh(a):
    m = _monotone(np.cosh, (_mig(a), _mag(a)))
    return np.maximum(m[0], 1.0), m[1]


def _ipow(a, k: int):
    """``a**k`` for an integer ``k`` (even: through the magnitude; odd: monotone)."""
    if k == 0:
        return np.ones(np.shape(a[0])), np.ones(np.shape(a[0]))
    if k < 0:
        return i_inv(_ipow(a, -k))
    if k == 1:
        return a
    if k == 2:
        return i_sq(a)
    if k % 2:
        return _monotone(lambda v: np.power(v, float(k)), a)
    lo, hi = _monotone(lambda v: np.power(v, float(k)), (_mig(a), _mag(a)))
    return np.maximum(lo, 0.0), hi


def i_pow(a, b):
    if _point(b) and float(b[0]).is_integer() and abs(float(b[0])) <= 64:
        return _ipow(a, int(b[0]))
    if _point(b):  # x^c, c not an integer: defined for x ≥ 0 (x > 0 when c < 0)
        c = float(b[0])
        lo, hi = np.broadcast_arrays(*a)
        bad = (lo < 0) | ((lo <= 0) if c < 0 else False)
        rl, rh = _monotone(lambda v: np.power(v, c), (np.maximum(lo, 0.0), hi), increasing=c > 0)
        return np.where(bad, -INF, np.maximum(rl, 0.0)), np.where(bad, INF, rh)
    return i_exp(i_mul(b, i_log(a)))  # x^y = exp(y log x), x > 0


def _cmp(decided_true, decided_false):
    lo = np.where(decided_true, 1.0, 0.0)
    hi = np.where(decided_false, 0.0, 1.0)
    return lo, hi


def i_if_else_zero(c, x):
    zero = (c[0] == 0) & (c[1] == 0)
    nonzero = (c[0] > 0) | (c[1] < 0)
    lo = np.where(zero, 0.0, np.where(nonzero, x[0], np.minimum(x[0], 0.0)))
    hi = np.where(zero, 0.0, np.where(nonzero, x[1], np.maximum(x[1], 0.0)))
    return lo, hi


def _ops():
    """CasADi op code → (arity, interval function)."""
    inc = {  # monotone increasing on their domain (lo, hi, open at lo)
        "OP_ATAN": (np.arctan,), "OP_TANH": (np.tanh,), "OP_SINH": (np.sinh,),
        "OP_ASINH": (np.arcsinh,), "OP_EXPM1": (np.expm1,),
        "OP_ASIN": (np.arcsin, -1.0, 1.0), "OP_ATANH": (np.arctanh, -1.0, 1.0, True),
        "OP_ACOSH": (np.arccosh, 1.0, INF), "OP_LOG1P": (np.log1p, -1.0, INF, True),
    }
    table = {
        ca.OP_ADD: (2, i_add), ca.OP_SUB: (2, i_sub), ca.OP_MUL: (2, i_mul), ca.OP_DIV: (2, i_div),
        ca.OP_NEG: (1, i_neg), ca.OP_TWICE: (1, i_twice), ca.OP_SQ: (1, i_sq), ca.OP_INV: (1, i_inv),
        ca.OP_EXP: (1, i_exp), ca.OP_LOG: (1, i_log), ca.OP_SQRT: (1, i_sqrt), ca.OP_SIN: (1, i_sin),
        ca.OP_COS: (1, i_cos), ca.OP_TAN: (1, i_tan), ca.OP_FABS: (1, i_fabs), ca.OP_COSH: (1, i_cosh),
        ca.OP_POW: (2, i_pow), ca.OP_CONSTPOW: (2, i_pow),
        ca.OP_ACOS: (1, lambda a: _monotone(np.arccos, a, -1.0, 1.0, increasing=False)),
        ca.OP_ERF: (1, lambda a: _monotone(lambda v: np.vectorize(math.erf, otypes=[float])(v), a)),
        ca.OP_FMIN: (2, lambda a, b: (np.minimum(a[0], b[0]), np.minimum(a[1], b[1]))),
        ca.OP_FMAX: (2, lambda a, b: (np.maximum(a[0], b[0]), np.maximum(a[1], b[1]))),
        ca.OP_FLOOR: (1, lambda a: (np.floor(a[0]), np.floor(a[1]))),
        ca.OP_CEIL: (1, lambda a: (np.ceil(a[0]), np.ceil(a[1]))),
        ca.OP_SIGN: (1, lambda a: (np.sign(a[0]), np.sign(a[1]))),
        ca.OP_COPYSIGN: (2, lambda a, b: (-_mag(a), _mag(a))),
        ca.OP_HYPOT: (2, lambda a, b: i_sqrt(i_add(i_sq(a), i_sq(b)))),
        ca.OP_ATAN2: (2, lambda a, b: (np.full(np.broadcast(a[0], b[0]).shape, -PI_HI),
                                       np.full(np.broadcast(a[0], b[0]).shape, PI_HI))),
        ca.OP_LT: (2, lambda a, b: _cmp(a[1] < b[0], a[0] >= b[1])),
        ca.OP_LE: (2, lambda a, b: _cmp(a[1] <= b[0], a[0] > b[1])),
        ca.OP_EQ: (2, lambda a, b: _cmp((a[0] == a[1]) & (b[0] == b[1]) & (a[0] == b[0]),
                                        (a[1] < b[0]) | (a[0] > b[1]))),
        ca.OP_NE: (2, lambda a, b: _cmp((a[1] < b[0]) | (a[0] > b[1]),
                                        (a[0] == a[1]) & (b[0] == b[1]) & (a[0] == b[0]))),
        ca.OP_NOT: (1, lambda a: _cmp((a[0] == 0) & (a[1] == 0), (a[0] > 0) | (a[1] < 0))),
        ca.OP_AND: (2, lambda a, b: _cmp(((a[0] > 0) | (a[1] < 0)) & ((b[0] > 0) | (b[1] < 0)),
                                         ((a[0] == 0) & (a[1] == 0)) | ((b[0] == 0) & (b[1] == 0)))),
        ca.OP_OR: (2, lambda a, b: _cmp((a[0] > 0) | (a[1] < 0) | (b[0] > 0) | (b[1] < 0),
                                        (a[0] == 0) & (a[1] == 0) & (b[0] == 0) & (b[1] == 0))),
        ca.OP_IF_ELSE_ZERO: (2, i_if_else_zero),
    }
    for name, spec in inc.items():
        fn, lo, hi, op = (*spec, -INF, INF, False)[:4] if len(spec) == 1 else (*spec, False)[:4]
        table[getattr(ca, name)] = (1, lambda a, fn=fn, lo=lo, hi=hi, op=op: _monotone(fn, a, lo, hi, True, op))
    return table


def _discontinuous() -> frozenset:
    return frozenset(getattr(ca, n) for n in (
        "OP_FLOOR", "OP_CEIL", "OP_SIGN", "OP_COPYSIGN", "OP_IF_ELSE_ZERO", "OP_LT", "OP_LE", "OP_EQ",
        "OP_NE", "OP_NOT", "OP_AND", "OP_OR", "OP_FMOD", "OP_REMAINDER"))


# ----------------------------------------------------------------------------- the walk
@dataclass
class Program:
    """The instructions of a one-input SX ``Function``, ready to walk (constants folded)."""

    n_in: int
    rows: int
    cols: int
    out_nz: list  # (row, col) of each output nonzero
    code: list  # (op, fn, out register, input registers) | ("in", reg, nz) | ("out", reg, nz) | ("const", reg, value)
    n_work: int
    ops: frozenset = frozenset()  # the CasADi op codes in the graph

    @property
    def continuous(self) -> bool:
        """No jump (floor, sign, a comparison, if-else): the mean-value form is valid (for
        fabs, fmin, fmax through Lebourg's theorem: their derivative enclosures cover the
        generalised gradient)."""
        return not (self.ops & _discontinuous())

    @classmethod
    def of(cls, fun) -> Program:
        if fun.n_in() != 1 or fun.n_out() != 1:
            raise NotCertifiable("a one-input, one-output Function is needed")
        if not fun.is_a("SXFunction"):
            try:
                fun = fun.expand()
            except Exception as exc:  # noqa: BLE001 - an MX graph that cannot be expanded
                raise NotCertifiable(f"not an SX expression graph ({exc})") from exc
        ops = _ops()
        sp = fun.sparsity_out(0)
        rows, cols = sp.size1(), sp.size2()
        out_nz = list(zip(sp.row(), sp.get_col()))
        code = []
        for k in range(fun.n_instructions()):
            op = fun.instruction_id(k)
            i, o = fun.instruction_input(k), fun.instruction_output(k)
            if op == ca.OP_INPUT:
                code.append(("in", o[0], i[1]))
            elif op == ca.OP_OUTPUT:
                code.append(("out", i[0], o[1]))
            elif op == ca.OP_CONST:
                code.append(("const", o[0], float(fun.instruction_constant(k))))
            elif op == ca.OP_ASSIGN:
                code.append(("copy", o[0], i[0]))
            elif op in ops:
                arity, fn = ops[op]
                code.append(("op", fn, o[0], tuple(i[:arity])))
            else:
                raise NotCertifiable(f"CasADi operation {op} has no interval rule")
        ids = frozenset(fun.instruction_id(k) for k in range(fun.n_instructions()))
        return cls(fun.sparsity_in(0).nnz(), rows, cols, out_nz, code, fun.sz_w(), ids)

    def enclose(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Enclosures ``(LO, HI)`` of shape ``(K, rows, cols)`` of the output over the ``K``
        boxes ``[lo_k, hi_k]`` (arrays ``(K, n_in)``)."""
        lo, hi = np.atleast_2d(lo).astype(float), np.atleast_2d(hi).astype(float)
        K = lo.shape[0]
        w: list = [None] * max(self.n_work, 1)
        LO, HI = np.zeros((K, self.rows, self.cols)), np.zeros((K, self.rows, self.cols))
        with np.errstate(over="ignore"):
            for ins in self.code:
                kind = ins[0]
                if kind == "op":
                    _, fn, o, args = ins
                    w[o] = fn(*(w[j] for j in args))
                elif kind == "in":
                    w[ins[1]] = (lo[:, ins[2]], hi[:, ins[2]])
                elif kind == "const":
                    w[ins[1]] = (np.float64(ins[2]), np.float64(ins[2]))
                elif kind == "copy":
                    w[ins[1]] = w[ins[2]]
                else:  # out
                    r, c = self.out_nz[ins[2]]
                    a, b = np.broadcast_to(w[ins[1]][0], (K,)), np.broadcast_to(w[ins[1]][1], (K,))
                    LO[:, r, c], HI[:, r, c] = a, b
        return LO, HI


def enclose(fun, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Program.enclose` of ``fun`` (one-input SX ``Function``) over boxes ``[lo, hi]``."""
    return Program.of(fun).enclose(lo, hi)


def enclose_mpmath(fun, lo, hi) -> list:
    """The same walk in mpmath's ``iv`` context (outward-rounded, 53 bits) for one box: the
    output nonzeros as ``mpi`` intervals (the reference the tests compare :func:`enclose` to;
    only the operations mpmath's ``iv`` has)."""
    from mpmath import iv

    iv.prec = 53
    table = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b, ca.OP_MUL: lambda a, b: a * b,
             ca.OP_DIV: lambda a, b: a / b, ca.OP_NEG: lambda a: -a, ca.OP_TWICE: lambda a: 2 * a,
             ca.OP_SQ: lambda a: a ** 2, ca.OP_INV: lambda a: 1 / a, ca.OP_EXP: iv.exp, ca.OP_LOG: iv.log,
             ca.OP_SQRT: iv.sqrt, ca.OP_SIN: iv.sin, ca.OP_COS: iv.cos, ca.OP_TAN: iv.tan,
             ca.OP_FABS: abs, ca.OP_POW: lambda a, b: a ** b, ca.OP_CONSTPOW: lambda a, b: a ** b}
    w: list = [None] * max(fun.sz_w(), 1)
    out = [None] * fun.nnz_out(0)
    for k in range(fun.n_instructions()):
        op, i, o = fun.instruction_id(k), fun.instruction_input(k), fun.instruction_output(k)
        if op == ca.OP_INPUT:
            w[o[0]] = iv.mpf([float(lo[i[1]]), float(hi[i[1]])])
        elif op == ca.OP_OUTPUT:
            out[o[1]] = w[i[0]]
        elif op == ca.OP_CONST:
            w[o[0]] = iv.mpf(float(fun.instruction_constant(k)))
        elif op == ca.OP_ASSIGN:
            w[o[0]] = w[i[0]]
        elif op in (ca.OP_POW, ca.OP_CONSTPOW) and w[i[1]].a == w[i[1]].b and float(w[i[1]].a).is_integer():
            w[o[0]] = w[i[0]] ** int(w[i[1]].a)
        elif op in table:
            f = table[op]
            w[o[0]] = f(w[i[0]]) if op in (ca.OP_NEG, ca.OP_TWICE, ca.OP_SQ, ca.OP_INV, ca.OP_EXP, ca.OP_LOG,
                                           ca.OP_SQRT, ca.OP_SIN, ca.OP_COS, ca.OP_TAN, ca.OP_FABS) \
                else f(w[i[0]], w[i[1]])
        else:
            raise NotCertifiable(f"CasADi operation {op} is not in mpmath's iv context")
    return out


# ----------------------------------------------------------------------------- norms


def _sum_up(M, axis):
    """An upper bound of the exact sum of nonnegative terms (summation error ≤ k·u·Σ; a sum
    of zeros is exactly 0)."""
    k = M.shape[axis]
    s = M.sum(axis)
    return np.where(s == 0, 0.0, _up(s * (1 + (k + 1) * EPS)))


def _cw_norm2(M):
    """Upper bound of ‖M‖₂ for nonnegative ``M`` (K, r, c): Collatz–Wielandt on ``MᵀM``
    (``λ_max(S) ≤ max_i (Sv)_i / v_i`` for any positive ``v``)."""
    K, r, c = M.shape
    S = np.einsum("kri,krj->kij", M, M) * (1 + (r + 2) * EPS)
    S = np.where(np.isfinite(S), S, INF)
    ok = np.isfinite(S).all(axis=(1, 2))
    out = np.full(K, INF)
    if ok.any():
        Sk = S[ok]
        _, V = np.linalg.eigh(Sk)
        v = np.abs(V[..., -1]) + 1e-6 * np.abs(V[..., -1]).max(axis=1, keepdims=True) + TINY
        Sv = np.einsum("kij,kj->ki", Sk, v) * (1 + (c + 2) * EPS)
        lam = _up(np.max(Sv / v, axis=1) * (1 + 4 * EPS))
        out[ok] = _up(np.sqrt(lam) * (1 + 2 * EPS))
    return out


def _svd_norm2(M):
    """‖M‖₂ of real matrices (K, r, c) by LAPACK's SVD, with a relative margin 1e-10 (an
    upper bound: the computed σ_max is within p(n)·ε·σ_max)."""
    out = np.full(M.shape[0], INF)
    ok = np.isfinite(M).all(axis=(1, 2))
    if ok.any():
        out[ok] = np.linalg.svd(M[ok], compute_uv=False)[:, 0] * (1 + 1e-10) + TINY
    return out


def norm_upper(LO, HI, norm: str, vector: bool) -> np.ndarray:
    """An upper bound of ``sup ‖F‖`` over the interval values ``[LO, HI]`` (K, r, c)."""
    mag = np.maximum(np.abs(LO), np.abs(HI))
    if vector:
        mag = mag.reshape(len(mag), -1)
        if norm == "inf":
            return mag.max(axis=1)
        s2 = _sum_up(mag * mag * (1 + 2 * EPS), 1)
        return np.where(s2 == 0, 0.0, _up(np.sqrt(s2) * (1 + 2 * EPS)))
    if norm == "inf":
        return _sum_up(mag, 2).max(axis=1)
    with np.errstate(invalid="ignore", over="ignore"):
        mid = 0.5 * LO + 0.5 * HI
        rad = _up(np.maximum(HI - mid, mid - LO))
    rad = np.where(np.isnan(rad), INF, rad)
    out = np.minimum(_cw_norm2(mag), _up(_svd_norm2(mid) + _cw_norm2(rad)))
    # at most one nonzero per row and column (a scaled partial permutation): ‖J‖₂ = max |J_ij|
    nz = mag > 0
    perm = (nz.sum(axis=2) <= 1).all(axis=1) & (nz.sum(axis=1) <= 1).all(axis=1)
    return np.where(perm, mag.reshape(len(mag), -1).max(axis=1, initial=0.0), out)


def _isum(lo, hi, axis):
    """Outward-rounded interval sum along ``axis``."""
    k = lo.shape[axis]
    a, b = lo.sum(axis), hi.sum(axis)
    m = (np.abs(lo).sum(axis) + np.abs(hi).sum(axis)) * ((k + 1) * EPS)
    return _dn(a - m), _up(b + m)


def norm_upper_mv(LO, HI, CLO, CHI, DLO, DHI, rad, norm: str, vector: bool) -> np.ndarray:
    """The mean-value form: ``F(z) ∈ F(c) + Σ_k ∂F/∂z_k(B) (z_k − c_k)`` on the box ``B``
    with centre ``c`` and half-widths ``rad`` (K, d): ``[CLO, CHI]`` encloses ``F(c)``,
    ``[DLO, DHI]`` (K, r, c, d) encloses ``∂F/∂z`` over ``B``, ``[LO, HI]`` encloses ``F(B)``
    (the natural bound; the smaller of the two is returned). For ``‖·‖∞`` of a matrix, the
    entries of a row with a fixed sign on ``B`` are summed before the form is applied
    (``Σ_j s_ij J_ij`` is smooth there)."""
    nat = norm_upper(LO, HI, norm, vector)
    dmag = np.maximum(np.abs(DLO), np.abs(DHI))
    dmag = np.where(np.isnan(dmag), INF, dmag)
    with np.errstate(invalid="ignore"):
        spread = _up(np.einsum("krcd,kd->krc", dmag, rad) * (1 + (rad.shape[1] + 2) * EPS))
    spread = np.where(np.isnan(spread), INF, spread)
    cmag = np.maximum(np.abs(CLO), np.abs(CHI))
    mag = np.minimum(np.maximum(np.abs(LO), np.abs(HI)), _up(cmag + spread))  # per entry
    if vector:
        mv = norm_upper(-mag, mag, norm, True)
    elif norm == "inf":
        mv = _sum_up(mag, 2).max(axis=1)
        s = np.where(LO > 0, 1.0, np.where(HI < 0, -1.0, 0.0))  # entries of a fixed sign
        sl, sh = np.where(s > 0, CLO, -CHI), np.where(s > 0, CHI, -CLO)
        g_c = _isum(np.where(s != 0, sl, 0.0), np.where(s != 0, sh, 0.0), 2)[1]  # (K, r)
        fixed = s[..., None] != 0
        gl, gh = _isum(np.where(fixed, np.where(s[..., None] > 0, DLO, -DHI), 0.0),
                       np.where(fixed, np.where(s[..., None] > 0, DHI, -DLO), 0.0), 2)  # (K, r, d)
        gmag = np.where(np.isnan(gl) | np.isnan(gh), INF, np.maximum(np.abs(gl), np.abs(gh)))
        with np.errstate(invalid="ignore"):
            g_up = _up(g_c + np.einsum("krd,kd->kr", gmag, rad) * (1 + (rad.shape[1] + 2) * EPS))
        rest = _sum_up(np.where(s == 0, mag, 0.0), 2)
        rows = _up(np.where(np.isnan(g_up), INF, g_up) + rest)
        mv = np.minimum(mv, rows.max(axis=1))
    else:
        cmid = 0.5 * CLO + 0.5 * CHI
        crad = _up(np.maximum(CHI - cmid, cmid - CLO))
        mv = _up(_svd_norm2(cmid) + _cw_norm2(_up(crad + spread)))
    return np.minimum(nat, mv)


def norm_lower(LO, HI, norm: str, vector: bool) -> np.ndarray:
    """A lower bound of ``‖F‖`` for every ``F`` in ``[LO, HI]`` (rigorous for a point
    enclosure: it is then ≤ the value at that point)."""
    mig = np.where((LO <= 0) & (HI >= 0), 0.0, np.minimum(np.abs(LO), np.abs(HI)))
    mig = np.where(np.isfinite(mig), mig, 0.0)
    if vector:
        mig = mig.reshape(len(mig), -1)
        if norm == "inf":
            return mig.max(axis=1)
        return np.sqrt((mig * mig).sum(axis=1)) * (1 - 4 * mig.shape[1] * EPS)
    if norm == "inf":
        return mig.sum(axis=2).max(axis=1) * (1 - 4 * mig.shape[2] * EPS)
    mid = np.where(np.isfinite(LO) & np.isfinite(HI), 0.5 * LO + 0.5 * HI, 0.0)
    rad = np.where(np.isfinite(LO) & np.isfinite(HI), _up(np.maximum(HI - mid, mid - LO)), INF)
    s = np.linalg.svd(mid, compute_uv=False)[:, 0] * (1 - 1e-10)
    out = np.maximum(s - _cw_norm2(rad), 0.0)
    nz = np.maximum(np.abs(LO), np.abs(HI)) > 0  # a scaled partial permutation: max |J_ij| (module)
    perm = (nz.sum(axis=2) <= 1).all(axis=1) & (nz.sum(axis=1) <= 1).all(axis=1)
    return np.where(perm, np.maximum(out, mig.reshape(len(mig), -1).max(axis=1, initial=0.0)), out)


def point_norm(values: np.ndarray, norm: str, vector: bool) -> np.ndarray:
    """``‖F(z)‖`` of float values (K, r, c) (no rounding control: for the search only)."""
    if vector:
        return np.linalg.norm(values.reshape(len(values), -1), np.inf if norm == "inf" else 2, axis=1)
    return np.linalg.norm(values, np.inf if norm == "inf" else 2, axis=(1, 2))


# ----------------------------------------------------------------------------- branch and bound
@dataclass
class Certificate:
    """``lower ≤ sup_{box} ‖F‖ ≤ upper``, both rigorous; ``gap = (upper − lower)/lower``."""

    what: str
    norm: str
    upper: float
    lower: float
    argmax: list
    seconds: float
    boxes: int
    rel_gap: float
    budget: float
    notes: list = field(default_factory=list)

    @property
    def gap(self) -> float:
        if self.upper == self.lower:
            return 0.0
        return (self.upper - self.lower) / self.lower if self.lower > 0 else INF

    @property
    def converged(self) -> bool:
        return self.upper - self.lower <= self.rel_gap * self.lower + ABS_TOL

    @property
    def finite(self) -> bool:
        return math.isfinite(self.upper)

    def summary(self) -> str:
        """``certified ≤ U (lower bound L, gap g)``, the phrase ``rampc check`` prints."""
        if not self.finite:
            return f"no certificate (the interval bound is unbounded; lower bound {_fmt(self.lower)})"
        g = self.gap
        gs = "0" if g == 0 else (f"{100 * g:.2g} %" if math.isfinite(g) else "∞")
        return f"certified ≤ {_fmt(self.upper)} (lower bound {_fmt(self.lower)}, gap {gs})"


ABS_TOL = 1e-12


def _fmt(v: float) -> str:
    return f"{v:.5g}"


def sup_norm(fun, lo, hi, norm: str = "inf", what: str = "", rel_gap: float = 0.05,
             budget: float = 10.0, samples: int = 4096, seed: int = 0, batch: int = 256,
             max_boxes: int = 400_000, mean_value: bool = True, target: float | None = None) -> Certificate:
    """Rigorous ``lower ≤ sup_{z ∈ [lo, hi]} ‖fun(z)‖ ≤ upper`` (module docstring); ``fun`` a
    one-input SX ``Function``; a vector output (one column) is a vector norm, else the
    induced matrix norm. With ``target`` (a value to check), refining also goes on until it is
    decided: ``upper ≤ target`` or ``lower > target`` (or the budget is spent)."""
    t0 = time.perf_counter()
    prog = Program.of(fun)
    vector = prog.cols == 1
    lo, hi = np.asarray(lo, float).reshape(-1), np.asarray(hi, float).reshape(-1)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise NotCertifiable("the box must be bounded")
    z = ca.SX.sym("z", prog.n_in)
    Fz = fun(z)
    dep = np.array(ca.which_depends(ca.vec(Fz), z, 1, False), bool) & (hi > lo)
    dprog = None
    if mean_value and dep.any() and prog.continuous:
        dprog = Program.of(ca.Function("dF", [z], [ca.jacobian(ca.vec(Fz), z)]))
    scale = np.where(hi > lo, hi - lo, 1.0)
    notes: list[str] = []

    # lower bound: vertices (of the coordinates F depends on) + uniform samples, then a local ascent
    rng = np.random.default_rng(seed)
    idx = np.flatnonzero(dep)
    pts = [rng.uniform(lo, hi, (samples, lo.size)), ((lo + hi) / 2)[None, :]]
    if 0 < idx.size <= 12:
        V = np.tile((lo + hi) / 2, (2 ** idx.size, 1))
        V[:, idx] = np.array(list(itertools.product(*zip(lo[idx], hi[idx]))))
        pts.append(V)
    P = np.vstack(pts)
    fmap = fun.map(len(P))
    vals = np.asarray(fmap(P.T), float)
    vals = _unflatten(vals, prog, len(P))
    pn = point_norm(vals, norm, vector)
    best_z = P[int(np.nanargmax(pn))]
    lower = _rigorous_at(prog, best_z, norm, vector)
    lower, best_z = _ascend(fun, prog, P[np.argsort(-np.nan_to_num(pn, nan=-1.0))[:4]], lo, hi, norm, vector,
                            lower, best_z)

    # branch and bound
    ub0 = float(norm_upper(*prog.enclose(lo[None], hi[None]), norm, vector)[0])
    heap = [(-ub0, 0, lo.copy(), hi.copy(), -1)]
    done = 0.0  # the largest bound of a box set aside (its bound is within the gap)
    count, boxes = 1, 1
    def settle(lower):  # a box whose bound is at most this needs no more splitting
        thr = lower + rel_gap * lower + ABS_TOL
        return thr if target is None or lower > target else min(thr, target)

    while heap:
        thr = settle(lower)
        if -heap[0][0] <= thr:
            break
        if time.perf_counter() - t0 > budget:
            notes.append(f"time budget {budget:g} s spent")
            break
        if boxes > max_boxes:
            notes.append(f"box limit {max_boxes} reached")
            break
        take = []
        while heap and len(take) < batch and -heap[0][0] > thr:
            take.append(heapq.heappop(heap))
        L = np.array([t[2] for t in take])
        H = np.array([t[3] for t in take])
        w = np.where(dep, (H - L) / scale, -1.0)
        j = np.argmax(w, axis=1)  # the widest (scaled) coordinate, unless the smear chose one
        pref = np.array([t[4] for t in take])
        r = np.arange(len(take))
        ok = (pref >= 0) & (w[r, np.maximum(pref, 0)] > 1e-13)
        j = np.where(ok, pref, j)
        if np.all(w[r, j] <= 1e-13):  # nothing left to split
            notes.append("boxes at floating-point resolution")
            for t in take:
                heapq.heappush(heap, t)
            break
        M = 0.5 * L[r, j] + 0.5 * H[r, j]
        H1, L2 = H.copy(), L.copy()
        H1[r, j], L2[r, j] = M, M
        CL, CH = np.vstack([L, L2]), np.vstack([H1, H])
        C = 0.5 * CL + 0.5 * CH  # the children's midpoints: lower bounds
        ELO, EHI = prog.enclose(np.vstack([CL, C]), np.vstack([CH, C]))
        k = len(CL)
        nxt = np.full(k, -1)
        if dprog is None:
            ub = norm_upper(ELO[:k], EHI[:k], norm, vector)
        else:
            DLO, DHI = dprog.enclose(CL, CH)
            sh = (k, prog.rows, prog.cols, prog.n_in)
            DLO = DLO.reshape(k, prog.cols, prog.rows, prog.n_in).transpose(0, 2, 1, 3).reshape(sh)
            DHI = DHI.reshape(k, prog.cols, prog.rows, prog.n_in).transpose(0, 2, 1, 3).reshape(sh)
            rad = _up(np.maximum(CH - C, C - CL))
            ub = norm_upper_mv(ELO[:k], EHI[:k], ELO[k:], EHI[k:], DLO, DHI, rad, norm, vector)
            # the next split: the coordinate with the largest smear Σ |∂F/∂z_k| · width_k
            smear = np.where(dep, np.nan_to_num(np.maximum(np.abs(DLO), np.abs(DHI)), nan=1e300,
                                                posinf=1e300).sum(axis=(1, 2)) * (CH - CL), -1.0)
            nxt = np.argmax(smear, axis=1)
        lb = norm_lower(ELO[k:], EHI[k:], norm, vector)
        i = int(np.argmax(lb))
        if lb[i] > lower:
            lower, best_z = float(lb[i]), C[i].copy()
        boxes += k
        thr = settle(lower)
        for q in range(k):
            if ub[q] <= thr:
                done = max(done, float(ub[q]))
            else:
                count += 1
                heapq.heappush(heap, (-float(ub[q]), count, CL[q], CH[q], int(nxt[q])))
    upper = max(done, -heap[0][0] if heap else 0.0)
    if upper > lower * (1 + rel_gap) + ABS_TOL and math.isfinite(upper):  # one more ascent from the best box
        starts = np.array([best_z] + [0.5 * (t[2] + t[3]) for t in heapq.nsmallest(3, heap)])
        lower, best_z = _ascend(fun, prog, starts, lo, hi, norm, vector, lower, best_z)
    upper = max(upper, lower)
    return Certificate(what, norm, float(upper), float(lower), [float(v) for v in best_z],
                       time.perf_counter() - t0, boxes, rel_gap, budget, notes)


def _unflatten(vals: np.ndarray, prog: Program, K: int) -> np.ndarray:
    """``fun.map(K)`` output (rows, cols·K) → (K, rows, cols)."""
    return vals.reshape(prog.rows, K, prog.cols).transpose(1, 0, 2)


def _rigorous_at(prog: Program, z, norm, vector) -> float:
    z = np.asarray(z, float)[None, :]
    return float(norm_lower(*prog.enclose(z, z), norm, vector)[0])


def _ascend(fun, prog, starts, lo, hi, norm, vector, lower, best_z):
    """Local ascent (scipy Powell, bounded) of ``‖fun(z)‖`` from ``starts``; the best point's
    rigorous point bound raises ``lower``."""
    from scipy.optimize import minimize

    def neg(zv):
        v = np.asarray(fun(np.clip(zv, lo, hi)), float).reshape(1, prog.rows, prog.cols)
        r = float(point_norm(v, norm, vector)[0])
        return -r if math.isfinite(r) else 0.0

    for z0 in np.atleast_2d(starts):
        try:
            res = minimize(neg, z0, method="Powell", bounds=list(zip(lo, hi)),
                           options={"xtol": 1e-8, "ftol": 1e-12, "maxfev": 3000})
        except Exception:  # noqa: BLE001 - a failed ascent leaves the lower bound as it is
            continue
        zc = np.clip(res.x, lo, hi)
        v = _rigorous_at(prog, zc, norm, vector)
        if v > lower:
            lower, best_z = v, zc
    return lower, best_z


# ----------------------------------------------------------------------------- plant constants
def constant_function(f, n: int, m: int, what: str):
    """The one-input SX ``Function`` z = (x, u) ↦ ∂f/∂x (``l_x``), ∂f/∂u (``l_u``) or f
    (``f_max``) of a plant's ``f(x, u)`` (or of a drift ``f(x)``: then ``m = 0``)."""
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    args = [x, u][: f.n_in()]
    try:
        F = f(*args)
    except Exception as exc:  # noqa: BLE001 - an MX-only function
        try:
            F = f.expand()(*args)
        except Exception:  # noqa: BLE001
            raise NotCertifiable(f"f is not an SX expression ({exc})") from exc
    expr = {"l_x": lambda: ca.jacobian(F, x), "l_u": lambda: ca.jacobian(F, u), "f_max": lambda: F}[what]()
    return ca.Function(what, [ca.vertcat(x, u)], [expr])


_CACHE: dict = {}


def certify_constant(f, X, U, what: str, norm: str = "2", **kw) -> Certificate:
    """:func:`sup_norm` of :func:`constant_function` over ``X × U`` (``X``, ``U`` with
    ``lower``/``upper``; ``U = None`` for a drift ``f(x)``). Cached in the process by the
    serialised expression graph, the boxes, the norm and the options (a sweep builds the
    same plant once per point)."""
    n, m = len(X.lower), (0 if U is None else len(U.lower))
    lo = np.r_[X.lower] if U is None else np.r_[X.lower, U.lower]
    hi = np.r_[X.upper] if U is None else np.r_[X.upper, U.upper]
    try:
        graph = f.serialize()
    except Exception:  # noqa: BLE001 - not serialisable: no cache
        graph = None
    key = (graph, tuple(lo.tolist()), tuple(hi.tolist()), what, norm, tuple(sorted(kw.items())))
    if graph is not None and key in _CACHE:
        return _CACHE[key]
    cert = sup_norm(constant_function(f, n, m, what), lo, hi, norm, what, **kw)
    if graph is not None:
        _CACHE[key] = cert
    return cert

"""Condensed QP transcription of :class:`~rampc_cli.solvers.ocp.OcpSpec` for linear plants.

The exact discretisation (:class:`~rampc_cli.solvers.ocp.ExactDiscretisation`) makes every
predicted state affine in the decision ``U = [u_0; …; u_{N−1}]`` and the parameter vector
``p = [x̄; w_0; …; w_{N−1}; x_r; u_r]``, and the cost a quadratic form in ``[U; p]``:

    J = ½ Uᵀ H U + pᵀ Fᵀ U + ½ pᵀ Y p,      X_{1..N} = G U + E p.

The matrices are derived once by CasADi's symbolic differentiation of that very
expression (no hand-written condensing to get wrong), then each solve is two
matrix–vector products and one DAQP call on a reused workspace. Exact: the optimum is the
optimum of the sampled-data problem (node constraints only). The same ``H, F, G, E`` are
the multiparametric QP that explicit MPC (Chapter 4) partitions.
"""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path

import numpy as np

try:  # the ufunc np.clip ends in, without np.clip's Python dispatch
    from numpy._core.umath import clip as _clip
except ImportError:  # numpy < 2
    from numpy.core.umath import clip as _clip

from rampc_cli.lazy import lazy
from rampc_cli.solvers.daqp_workspace import BIG, DAQP_STATUS, DaqpWorkspace, daqp_status
from rampc_cli.solvers.ocp import ExactDiscretisation, OcpSpec, SolveResult

ca = lazy("casadi")
sla = lazy("scipy.linalg")  # only an unconstrained problem needs it (not on the start-up path)
_clock = time.perf_counter
_STATUS = DAQP_STATUS  # flag -> status: a dict lookup per solve (daqp_status for the rest)

__all__ = ["BIG", "DAQP_STATUS", "CondensedQP"]


class CondensedQP:
    """Build once, solve many times (DAQP, warm workspace)."""

    path = "qp"

    def __init__(self, spec: OcpSpec, soft: float | None = None):
        """``soft = ρ``: when the hard problem fails, solve it again with every node row
        softened by the exact ℓ1 penalty ρ (:mod:`rampc_cli.solvers.soft_qp`) and return that
        optimum with ``path = "soft"`` and the largest slack in ``extra`` — never the failed
        solver's iterate."""
        self.soft, self._soft_qp = (None if soft is None else float(soft)), None
        plant = spec.plant
        if not plant.is_linear:
            raise ValueError(f"plant '{plant.name}' is not linear: use the NLP transcription")
        self.spec = spec
        n, m, N = plant.n, plant.m, spec.N
        self.n, self.m, self.N = n, m, N
        mats = _matrices(spec)
        self.disc = ExactDiscretisation(*(mats[k] for k in ("Ad", "Bd", "Ed", "M", "S")))
        K, Gall = mats["K"], mats["Gall"]
        nu = N * m
        self.H = K[:nu, :nu]
        self.F = K[:nu, nu:]  # gradient = H U + F p
        self.Y = K[nu:, nu:]
        self.G = Gall[:, :nu]
        self.E = Gall[:, nu:]
        self.np = 2 * n + N * n + m  # p = [x̄; w_0..w_{N−1}; x_r; u_r]

        lo, hi = spec.node_bounds()
        self.x_lo, self.x_hi = lo.reshape(-1), hi.reshape(-1)
        rows = np.isfinite(self.x_lo) | np.isfinite(self.x_hi)
        self.rows = np.flatnonzero(rows)
        self.A_ineq = self.G[self.rows]
        self.u_lo = np.tile(spec.U.lower, N) if spec.U is not None else None
        self.u_hi = np.tile(spec.U.upper, N) if spec.U is not None else None
        self._qp = DaqpWorkspace(self.H, self.A_ineq)
        np.linalg.cholesky(self.H)  # H ≻ 0 or LinAlgError now, not at the first solve
        self._cho = None  # scipy's factor of H, for the unconstrained problem (made on first use)
        self._zero_w = np.zeros(N * n)
        # per-solve work without allocation or fancy indexing: p's slices, E's constrained
        # rows, the default node bounds on those rows, DAQP's bound vectors (input part fixed)
        self._sw, self._sxr = slice(n, n + N * n), slice(n + N * n, 2 * n + N * n)
        self._sur = slice(2 * n + N * n, 2 * n + N * n + m)
        self.E_rows = np.ascontiguousarray(self.E[self.rows])
        self._lo_rows, self._hi_rows = self.x_lo[self.rows], self.x_hi[self.rows]
        k0 = 0 if self.u_lo is None else nu
        # DAQP's bounds as the two rows of one buffer, [bupper; blower], so that the node part
        # of both is ONE add and ONE clip: bupper = min(hi − E p, BIG), blower = max(lo − E p,
        # −BIG). With −E stored, hi + (−E) p is hi − E p to the bit (negation is exact).
        self._nE_rows = -self.E_rows
        self._Fc, self._Gc = np.ascontiguousarray(self.F), np.ascontiguousarray(self.G)  # F, G
        # are views into K, Gall; BLAS gives their products the same bits, faster contiguous
        self._b = np.empty((2, k0 + self.rows.size))
        if k0:
            self._b[0, :k0], self._b[1, :k0] = self.u_hi, self.u_lo
        self._bh, self._bl, self._b_x = self._b[0], self._b[1], self._b[:, k0:]
        self._hilo_rows = np.vstack([self._hi_rows, self._lo_rows])
        self._cap_lo = np.array([[-np.inf], [-BIG]])  # clip(v, lo, hi) = min(max(v, lo), hi)
        self._cap_hi = np.array([[BIG], [np.inf]])
        # the cost ½UᵀHU + pᵀFᵀU + ½pᵀYp as (U·H/2)·U + f·U + (p·Y/2)·p: ×½ is exact and
        # pᵀFᵀ = (F p)ᵀ = f, so the same floating-point numbers with three products fewer
        # (``a.dot(b)`` is the BLAS call of ``a @ b``, without the ufunc dispatch)
        self._H_half, self._Y_half = 0.5 * self.H, 0.5 * self.Y
        self._all_rows = self.rows.size == self.G.shape[0]  # then E p = E_rows p
        self._p, self._w_set = np.zeros(self.np), False  # p = [x̄; w; x_r; u_r], w = 0 unless set
        self._refs = (self._p, self._p)  # the (x_ref, u_ref) last written into p (none yet)

    def params(self, x0, x_ref=None, u_ref=None, w=None) -> np.ndarray:
        n, m = self.n, self.m
        return np.concatenate([
            np.asarray(x0, float).reshape(n),
            self._zero_w if w is None else np.asarray(w, float).reshape(-1),
            np.zeros(n) if x_ref is None else np.asarray(x_ref, float).reshape(n),
            np.zeros(m) if u_ref is None else np.asarray(u_ref, float).reshape(m),
        ])

    def solve(self, x0, *, x_ref=None, u_ref=None, w=None, x_bounds=None,
              warm=None) -> SolveResult:
        """Solve for measured state ``x0``; ``x_bounds=(lo, hi)`` of shape (N, n) override X_i.

        References given as read-only arrays (the controllers' own) are written into ``p``
        only when they are other objects than last time."""
        p, n = self._p, self.n  # p reused: nothing keeps it past this solve
        p[:n] = x0 if getattr(x0, "ndim", 0) == 1 else np.asarray(x0, float).reshape(n)
        if w is not None:
            p[self._sw] = np.asarray(w, float).reshape(-1)
            self._w_set = True
        elif self._w_set:
            p[self._sw] = 0.0
            self._w_set = False
        refs = self._refs
        if x_ref is not refs[0] or u_ref is not refs[1]:
            p[self._sxr] = 0.0 if x_ref is None else x_ref
            p[self._sur] = 0.0 if u_ref is None else u_ref
            self._refs = (x_ref if _frozen(x_ref) else p, u_ref if _frozen(u_ref) else p)
        f = self._Fc.dot(p)
        nEp = self._nE_rows.dot(p)  # −E p on the constrained rows
        if x_bounds is None:
            np.add(self._hilo_rows, nEp, out=self._b_x)
        else:
            lo_r, hi_r = (np.asarray(b, float).reshape(-1)[self.rows] for b in x_bounds)
            np.add(np.vstack([hi_r, lo_r]), nEp, out=self._b_x)
        _clip(self._b_x, self._cap_lo, self._cap_hi, out=self._b_x)
        b_hi, b_lo = self._bh, self._bl  # DAQP copies them into its workspace on update
        t0 = _clock()
        if b_hi.size == 0:  # no constraint at all: the unconstrained optimum, −H⁻¹f
            if self._cho is None:
                self._cho = sla.cho_factor(self.H)
            Uopt = -sla.cho_solve(self._cho, f)
            return self._result(Uopt, p, f, None, True, "optimal", 0, _clock() - t0)
        Uopt, flag, iterations = self._qp.solve(f, b_hi, b_lo)
        dt = _clock() - t0
        if flag <= 0 and self.soft is not None and self.rows.size:
            lo_r, hi_r = (self._lo_rows, self._hi_rows) if x_bounds is None else (lo_r, hi_r)
            return self._solve_soft(p, f, nEp, lo_r, hi_r, daqp_status(flag), dt)
        return self._result(Uopt, p, f, nEp if self._all_rows else None, flag > 0,
                            _STATUS.get(flag) or daqp_status(flag), iterations, dt)

    def _solve_soft(self, p, f, nEp, lo_r, hi_r, hard_status, dt_hard) -> SolveResult:
        """The ℓ1-softened problem of the same data (the hard one failed with ``hard_status``);
        ``nEp = −E p`` on the constrained rows."""
        from rampc_cli.solvers.soft_qp import SoftRowsQP

        if self._soft_qp is None:
            self._soft_qp = SoftRowsQP(self.H, self.A_ineq, soft=self.soft)
        nu = self.N * self.m
        u_lo = self.u_lo if self.u_lo is not None else np.full(nu, -BIG)
        u_hi = self.u_hi if self.u_hi is not None else np.full(nu, BIG)
        r = self._soft_qp.solve(f, u_lo, u_hi, lo_r + nEp, hi_r + nEp)
        res = self._result(r.v, p, f, nEp if self._all_rows else None, r.success,
                           f"soft ({hard_status})" if r.success else r.status, r.iterations,
                           dt_hard + r.solve_time)
        res.path = "soft" if r.success else self.path
        res.extra = {"slack": float(r.slack.max(initial=0.0)), "hard_status": hard_status}
        return res

    def _result(self, Uopt, p, f, nEp, success, status, iterations, dt) -> SolveResult:
        """``f = F p``; ``nEp = −E p`` when already computed (else ``None``)."""
        cost = float(Uopt.dot(self._H_half).dot(Uopt) + f.dot(Uopt) + p.dot(self._Y_half).dot(p))
        n = self.n
        x_pred = np.empty((self.N + 1, n))
        flat = x_pred.reshape(-1)
        flat[:n] = p[:n]
        nodes = flat[n:]
        np.dot(self._Gc, Uopt, out=nodes)  # G U + E p (a − (−b) is a + b to the bit)
        if nEp is None:
            np.add(nodes, self.E.dot(p), out=nodes)
        else:
            np.subtract(nodes, nEp, out=nodes)
        return SolveResult(u_seq=Uopt.reshape(self.N, self.m), x_pred=x_pred, cost=cost,
                           success=success, status=status, iterations=iterations,
                           solve_time=dt, path=self.path)


def _derive(spec: OcpSpec) -> dict[str, np.ndarray]:
    """The exact discretisation and, by CasADi's symbolic differentiation, the Hessian ``K``
    of the cost in ``[U; p]`` and the Jacobian ``Gall`` of the nodes (see the module doc)."""
    plant = spec.plant
    n, m, N, dt = plant.n, plant.m, spec.N, spec.dt
    d = ExactDiscretisation.build(plant.A, plant.B, spec.Q, dt)
    U = ca.SX.sym("U", N * m)
    x0 = ca.SX.sym("x0", n)
    W = ca.SX.sym("W", N * n)
    xr = ca.SX.sym("xr", n)
    ur = ca.SX.sym("ur", m)
    p = ca.vertcat(x0, W, xr, ur)
    Q, R = ca.DM(spec.Q), ca.DM(spec.R)
    QS = ca.mtimes(Q, ca.DM(d.S))
    x, J, nodes = x0, 0, []
    for i in range(N):
        u, w = U[i * m:(i + 1) * m], W[i * n:(i + 1) * n]
        z = ca.vertcat(x, u, w)
        du = u - ur
        J += (ca.bilin(ca.DM(d.M), z, z) - 2 * ca.dot(xr, ca.mtimes(QS, z))
              + dt * ca.bilin(Q, xr, xr) + dt * ca.bilin(R, du, du))
        x = ca.mtimes(ca.DM(d.Ad), x) + ca.mtimes(ca.DM(d.Bd), u) + ca.mtimes(ca.DM(d.Ed), w)
        nodes.append(x)
    if spec.P is not None:
        J += ca.bilin(ca.DM(spec.P), x - xr, x - xr)
    v = ca.vertcat(U, p)
    Kfun = ca.Function("K", [v], [ca.hessian(J, v)[0]])
    Xs = ca.vertcat(*nodes)
    Gfun = ca.Function("G", [v], [ca.jacobian(Xs, v)])
    zero = np.zeros(v.numel())
    K = np.asarray(Kfun(zero))
    Gall = np.asarray(Gfun(zero))
    return {"K": K, "Gall": Gall, "Ad": d.Ad, "Bd": d.Bd, "Ed": d.Ed, "M": d.M, "S": d.S}


_CACHED = ("K", "Gall", "Ad", "Bd", "Ed", "M", "S")


def _cache_key(spec: OcpSpec) -> str:
    """SHA-256 of everything :func:`_derive` reads, the code that derives it (this module
    and :mod:`~rampc_cli.solvers.ocp`) and the versions of the libraries that compute it."""
    import scipy

    from rampc_cli.solvers import ocp

    plant = spec.plant
    h = hashlib.sha256()
    for name, a in (("A", plant.A), ("B", plant.B), ("Q", spec.Q), ("R", spec.R), ("P", spec.P)):
        a = None if a is None else np.ascontiguousarray(a, float)
        h.update(f"{name}:{None if a is None else a.shape}".encode())
        if a is not None:
            h.update(a.tobytes())
    h.update(f"N={spec.N};dt={float(spec.dt).hex()};np={np.__version__};scipy={scipy.__version__};"
             f"casadi={ca.__version__}".encode())
    for module_file in (__file__, ocp.__file__):
        h.update(Path(module_file).read_bytes())
    return h.hexdigest()


def _digest(arrays: dict) -> str:
    h = hashlib.sha256()
    for name in _CACHED:
        a = arrays[name]
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())  # C order, whatever the memory order
    return h.hexdigest()


def _matrices(spec: OcpSpec) -> dict[str, np.ndarray]:
    """:func:`_derive`'s arrays, from the disk cache when an intact entry exists (start-up:
    no matrix exponential, no CasADi graph). ``qp/<key>.npz`` under
    :func:`~rampc_cli.solvers.cachedir.default_cache_dir`; the arrays are stored as they
    were computed (dtype, memory order), so a loaded QP solves to the same bits. An entry
    that does not match its hash or its shapes is rebuilt; a cache that cannot be written
    is skipped."""
    from rampc_cli.solvers.cachedir import default_cache_dir

    if os.environ.get("RAMPC_NO_QP_CACHE"):
        return _derive(spec)
    key = _cache_key(spec)
    path = default_cache_dir() / "qp" / f"{key}.npz"
    n, m, N = spec.plant.n, spec.plant.m, spec.N
    nv = N * m + 2 * n + N * n + m
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in _CACHED}
            stored = str(z["sha256"])
        if (stored == _digest(arrays) and arrays["K"].shape == (nv, nv)
                and arrays["Gall"].shape == (N * n, nv)):
            return arrays
    except Exception:  # noqa: BLE001 - absent, unreadable or damaged: derive it again
        pass
    arrays = _derive(spec)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays, sha256=_digest(arrays))
        os.replace(tmp, path)
    except OSError:
        pass
    return arrays


def _frozen(a) -> bool:
    """``None`` or a read-only array (its content cannot change behind the solver's back)."""
    return a is None or (type(a) is np.ndarray and not a.flags.writeable)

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
from types import MappingProxyType

import numpy as np

from rampc_cli.config.lazy import lazy
from rampc_cli.interfaces import SolvePath, SolveResult
from rampc_cli.solvers.daqp_workspace import BIG, DAQP_STATUS, DaqpWorkspace, daqp_status
from rampc_cli.solvers.ocp import ExactDiscretisation, OcpSpec

ca = lazy("casadi")
sla = lazy("scipy.linalg")  # only an unconstrained problem needs it (not on the start-up path)
_clock = time.perf_counter
_STATUS = DAQP_STATUS  # flag -> status: a dict lookup per solve (daqp_status for the rest)

__all__ = ["BIG", "DAQP_STATUS", "CondensedQP"]


class CondensedQP:
    """Build once, solve many times (DAQP, warm workspace): a :class:`~rampc_cli.interfaces.Solver`.

    The problem, in the module docstring's symbols: ``H`` (N m × N m), ``F`` (N m × n_params),
    ``Y`` (n_params × n_params), ``G`` (N n × N m), ``E`` (N n × n_params), with
    ``p = [x̄; w_0..w_{N−1}; x_r; u_r]`` (``n_params = 2n + N n + m`` entries); ``disc`` the
    exact discretisation they come from. The constraints: ``u_lo ≤ U ≤ u_hi`` (``None``
    without ``U``) and ``x_lo ≤ X_{1..N} ≤ x_hi`` (flattened, N n) on the entries
    ``constrained_rows`` (those with a finite bound); ``A_ineq = G[constrained_rows]``.
    """

    path = SolvePath.QP

    def __init__(self, spec: OcpSpec, soft: float | None = None):
        """``soft = ρ``: when the hard problem fails, solve it again with every node row
        softened by the exact ℓ1 penalty ρ (:mod:`rampc_cli.solvers.soft_qp`) and return that
        optimum with ``path = "soft"`` and the largest slack in ``extra`` — never the failed
        solver's iterate."""
        plant = spec.plant
        if not plant.is_linear:
            raise ValueError(f"plant '{plant.name}' is not linear: use the NLP transcription")
        self.spec, self.soft = spec, (None if soft is None else float(soft))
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
        self._G_contiguous = np.ascontiguousarray(self.G)  # G is a view into Gall; BLAS is faster contiguous

        lo, hi = spec.node_bounds()
        self.x_lo, self.x_hi = lo.reshape(-1), hi.reshape(-1)
        self.constrained_rows = np.flatnonzero(np.isfinite(self.x_lo) | np.isfinite(self.x_hi))
        self.u_lo = np.tile(spec.U.lower, N) if spec.U is not None else None
        self.u_hi = np.tile(spec.U.upper, N) if spec.U is not None else None
        self._daqp = DaqpWorkspace(self.H, self.G[self.constrained_rows])
        np.linalg.cholesky(self.H)  # H ≻ 0 or LinAlgError now, not at the first solve
        self._H_cholesky = None  # scipy's factor of H, for the unconstrained problem (on first use)
        self._soft_qp = None  # the ℓ1-softened twin (on the first failed solve)
        self._warm_update = self._warm_solve = None  # the warm DAQP model's methods (after a solve)
        self._data = _DaqpData(self)
        self._x_shape = (n,)
        self._set_rest(None, None, None)
        self._w_set = False

    @property
    def n_params(self) -> int:
        """Entries of ``p = [x̄; w_0..w_{N−1}; x_r; u_r]``."""
        return 2 * self.n + self.N * self.n + self.m

    @property
    def A_ineq(self) -> np.ndarray:
        """``G[constrained_rows]``: DAQP's general rows."""
        return self._daqp.A

    def params(self, x0, x_ref=None, u_ref=None, w=None) -> np.ndarray:
        """``p = [x̄; w; x_r; u_r]`` (zeros where not given)."""
        n, m = self.n, self.m
        return np.concatenate([
            np.asarray(x0, float).reshape(n),
            np.zeros(self.N * n) if w is None else np.asarray(w, float).reshape(-1),
            np.zeros(n) if x_ref is None else np.asarray(x_ref, float).reshape(n),
            np.zeros(m) if u_ref is None else np.asarray(u_ref, float).reshape(m),
        ])

    def reset(self) -> None:
        """Nothing to forget: DAQP's warm workspace only saves time (its optimum is unique)."""

    def _set_rest(self, w, x_ref, u_ref) -> None:
        """``p[n:] = [w; x_r; u_r]`` as a new array (results keep the old one) and DAQP's ``c``."""
        self._rest = self.params(np.zeros(self.n), x_ref, u_ref, w)[self.n:]
        self._rest.flags.writeable = False
        self._data.set_rest(self._rest)
        self._refs = (x_ref if _frozen(x_ref) else self, u_ref if _frozen(u_ref) else self)

    def solve(self, x0, *, x_ref=None, u_ref=None, w=None, x_bounds=None,
              warm=None) -> SolveResult:
        """Solve for measured state ``x0``; ``x_bounds=(lo, hi)`` of shape (N, n) override X_i;
        ``warm`` is not needed (DAQP starts from its last active set).

        References given as read-only arrays (the controllers' own) are taken to be
        unchanged while they are the same objects as last time. The result's ``cost`` and
        ``x_pred`` are computed when first read (:class:`QpSolveResult`)."""
        refs = self._refs
        if w is not None or self._w_set or x_ref is not refs[0] or u_ref is not refs[1]:
            self._set_rest(w, x_ref, u_ref)
            self._w_set = w is not None
        if x_bounds is None:
            return self.solve_state(x0)
        x0 = np.array(x0, float).reshape(self.n)
        d = self._data
        d.load(x0)
        rows = self.constrained_rows
        lo_r, hi_r = (np.asarray(b, float).reshape(-1)[rows] for b in x_bounds)
        nEp = self._minus_Ep_rows(x0)
        np.clip(hi_r + nEp, -BIG, BIG, out=d.node_upper)
        np.clip(lo_r + nEp, -BIG, BIG, out=d.node_lower)
        return self._solve_data(x0, lo_r, hi_r)

    def set_references(self, x_ref=None, u_ref=None) -> None:
        """The references (and ``w = 0``) that :meth:`solve_state` solves with."""
        self._set_rest(None, x_ref, u_ref)
        self._w_set = False

    def solve_state(self, x0) -> SolveResult:
        """:meth:`solve` for a new ``x0`` with the references and ``w`` last given (to
        :meth:`solve` or :meth:`set_references`) and X: the per-update path of nominal MPC
        (one (rows × n) product and one add give DAQP's data, then DAQP)."""
        # a copy: the result keeps it (a float or int vector of n; anything else converted)
        x0 = x0.copy() if x0.__class__ is np.ndarray and x0.shape == self._x_shape else \
            np.array(x0, float).reshape(self.n)
        d = self._data
        z = d.z
        np.dot(d.M_x, x0, out=z)
        np.add(z, d.c, out=z)
        update = self._warm_update
        if update is None:
            rows = self.constrained_rows
            return self._solve_data(x0, self.x_lo[rows], self.x_hi[rows])
        t0 = _clock()
        update(None, d.f, None, d.b_upper, d.b_lower)
        Uopt, _fval, flag, info = self._warm_solve()
        dt = _clock() - t0
        if flag > 0 or self.soft is None or not self.constrained_rows.size:
            return QpSolveResult(self, Uopt, x0, self._rest, flag, info["iterations"], dt)
        rows = self.constrained_rows
        return self._solve_soft(x0, self.x_lo[rows], self.x_hi[rows], daqp_status(flag), dt)

    def _solve_data(self, x0, lo_r, hi_r) -> SolveResult:
        """DAQP on the data in ``z`` (the first solve sets DAQP up), or the unconstrained
        optimum; the softened problem when DAQP fails and ``soft`` is set."""
        d = self._data
        t0 = _clock()
        if d.unconstrained:  # no constraint at all: the unconstrained optimum, −H⁻¹f
            if self._H_cholesky is None:
                self._H_cholesky = sla.cho_factor(self.H)
            Uopt = -sla.cho_solve(self._H_cholesky, d.f)
            return QpSolveResult(self, Uopt, x0, self._rest, 1, 0, _clock() - t0)
        Uopt, flag, iterations = self._daqp.solve(d.f, d.b_upper, d.b_lower)
        dt = _clock() - t0
        self._warm_update, self._warm_solve = self._daqp.model.update, self._daqp.model.solve
        if flag <= 0 and self.soft is not None and self.constrained_rows.size:
            return self._solve_soft(x0, lo_r, hi_r, daqp_status(flag), dt)
        return QpSolveResult(self, Uopt, x0, self._rest, flag, iterations, dt)

    def _minus_Ep_rows(self, x0) -> np.ndarray:
        """``−E p`` on the constrained rows, for ``p = [x0; rest]``."""
        return self._data.minus_E_rows.dot(np.concatenate([x0, self._rest]))

    def _solve_soft(self, x0, lo_r, hi_r, hard_status, dt_hard) -> SolveResult:
        """The ℓ1-softened problem of the same data (the hard one failed with ``hard_status``)."""
        from rampc_cli.solvers.soft_qp import SoftRowsQP

        if self._soft_qp is None:
            self._soft_qp = SoftRowsQP(self.H, self.A_ineq, soft=self.soft)
        nu = self.N * self.m
        u_lo = self.u_lo if self.u_lo is not None else np.full(nu, -BIG)
        u_hi = self.u_hi if self.u_hi is not None else np.full(nu, BIG)
        nEp = self._minus_Ep_rows(x0)
        r = self._soft_qp.solve(self._data.f, u_lo, u_hi, lo_r + nEp, hi_r + nEp)
        res = QpSolveResult(self, r.z, x0, self._rest, 1 if r.success else 0, r.iterations,
                            dt_hard + r.solve_time, f"soft ({hard_status})" if r.success else r.status)
        res.path = SolvePath.SOFT if r.success else self.path
        res.extra = {"slack": float(r.slack.max(initial=0.0)), "hard_status": hard_status}
        return res

    def cost_of(self, U: np.ndarray, p: np.ndarray) -> float:
        """``J = ½ UᵀHU + pᵀFᵀU + ½ pᵀYp``."""
        d = self._data
        return float(U.dot(d.H_half).dot(U) + self.F.dot(p).dot(U) + p.dot(d.Y_half).dot(p))

    def nodes_of(self, U: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``[x̄; X_1 … X_N]`` with ``X = G U + E p``, shape (N+1, n)."""
        x_pred = np.empty((self.N + 1, self.n))
        x_pred[0] = p[:self.n]
        np.dot(self._G_contiguous, U, out=x_pred.reshape(-1)[self.n:])
        x_pred.reshape(-1)[self.n:] += self.E.dot(p)
        return x_pred


class _DaqpData:
    """DAQP's data for one solve of a :class:`CondensedQP`, kept in one buffer.

    It is affine in ``p``: ``z = [f; b_upper; b_lower] = M p + o`` with ``f = F p``,
    ``b_upper = [u_hi; x_hi − E p]``, ``b_lower = [u_lo; x_lo − E p]`` on the constrained
    rows (infinities as ±BIG, DAQP's own). Only ``x̄ = p[:n]`` changes from solve to solve,
    so ``z = M_x x̄ + c`` with ``c = o + M_rest p[n:]``, recomputed only when ``w`` or a
    reference changes (:meth:`set_rest`): one (rows × n) product and one add per solve,
    into ``z``, whose slices ``f``, ``b_upper``, ``b_lower`` DAQP reads (``node_upper``,
    ``node_lower``: the node rows of the two bound vectors). Also the halves of ``H`` and
    ``Y`` the cost is computed with."""

    __slots__ = ("M_x", "M_rest", "offset", "c", "z", "f", "b_upper", "b_lower", "node_upper",
                 "node_lower", "minus_E_rows", "unconstrained", "H_half", "Y_half")

    def __init__(self, qp: CondensedQP):
        n, rows = qp.n, qp.constrained_rows
        nu = qp.N * qp.m
        k0 = 0 if qp.u_lo is None else nu  # input bounds first (DAQP's simple bounds)
        nb = k0 + rows.size
        self.minus_E_rows = -np.ascontiguousarray(qp.E[rows])
        M = np.zeros((nu + 2 * nb, qp.n_params))
        M[:nu] = qp.F
        M[nu + k0:nu + nb] = M[nu + nb + k0:] = self.minus_E_rows
        o = np.zeros(nu + 2 * nb)
        if k0:
            o[nu:nu + k0], o[nu + nb:nu + nb + k0] = qp.u_hi, qp.u_lo
        o[nu + k0:nu + nb], o[nu + nb + k0:] = qp.x_hi[rows], qp.x_lo[rows]
        self.offset = np.clip(o, -BIG, BIG)
        self.M_x, self.M_rest = np.ascontiguousarray(M[:, :n]), np.ascontiguousarray(M[:, n:])
        self.c = None
        self.z = np.empty(nu + 2 * nb)
        self.f, self.b_upper, self.b_lower = self.z[:nu], self.z[nu:nu + nb], self.z[nu + nb:]
        self.node_upper, self.node_lower = self.z[nu + k0:nu + nb], self.z[nu + nb + k0:]
        self.unconstrained = nb == 0
        self.H_half, self.Y_half = 0.5 * qp.H, 0.5 * qp.Y

    def set_rest(self, rest: np.ndarray) -> None:
        """``c = o + M_rest p[n:]`` for ``p[n:] = rest``."""
        self.c = self.offset + self.M_rest.dot(rest)

    def load(self, x0: np.ndarray) -> None:
        """``z = M_x x̄ + c``."""
        np.dot(self.M_x, x0, out=self.z)
        np.add(self.z, self.c, out=self.z)


class QpSolveResult(SolveResult):
    """A :class:`~rampc_cli.interfaces.SolveResult` of the condensed QP (the same fields,
    and ``U``, the decision vector ``[u_0; …; u_{N−1}]``, and ``flag``, DAQP's exit flag)
    whose ``cost`` and ``x_pred`` are computed from ``(U, p)`` when first read: the input is
    known without them, and the runner logs them after the input is applied (issue 13)."""

    __slots__ = ("U", "flag", "_qp", "_x0", "_rest", "_status", "_cost", "_x_pred", "_p")

    def __init__(self, qp: CondensedQP, U, x0, rest, flag, iterations, solve_time, status=None):
        self.U, self.flag, self.success, self.iterations = U, flag, flag > 0, iterations
        self.solve_time, self.path, self.extra, self._status = solve_time, _QP, _NO_EXTRA, status
        self._qp, self._x0, self._rest = qp, x0, rest
        self._cost = self._x_pred = self._p = None

    @property
    def u_seq(self) -> np.ndarray:
        return self.U.reshape(self._qp.N, self._qp.m)

    @property
    def status(self) -> str:
        return self._status or _STATUS.get(self.flag) or daqp_status(self.flag)

    def params(self) -> np.ndarray:
        """``p = [x̄; w; x_r; u_r]`` of this solve (made once, for cost and x_pred alike)."""
        if self._p is None:
            self._p = np.concatenate([self._x0, self._rest])
        return self._p

    @property
    def cost(self) -> float:
        if self._cost is None:
            self._cost = self._qp.cost_of(self.U, self.params())
        return self._cost

    @property
    def x_pred(self) -> np.ndarray:
        if self._x_pred is None:
            self._x_pred = self._qp.nodes_of(self.U, self.params())
        return self._x_pred


_NO_EXTRA = MappingProxyType({})  # a result's ``extra`` when it has none (read-only, shared)
_QP = SolvePath.QP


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


MAX_QP_ENTRY_BYTES = 500_000_000  # N = 1000 (the cap) on a 2-state plant is ~100 MB


def _matrices(spec: OcpSpec) -> dict[str, np.ndarray]:
    """:func:`_derive`'s arrays, from the disk cache when a trusted, intact entry exists
    (start-up: no matrix exponential, no CasADi graph). ``qp/<key>.npz`` under
    :func:`~rampc_cli.solvers.cachedir.default_cache_dir`, under the cache folders' trust
    rules (:mod:`rampc_cli.solvers.cachedir`: a private folder of the user's, a private
    regular file, checked before it is opened); the arrays are stored as they were computed
    (dtype, memory order), so a loaded QP solves to the same bits. An entry that fails a
    check (trust, hash, shapes, finite values) is rebuilt with a warning; a cache that
    cannot be written is skipped."""
    from rampc_cli.solvers import cachedir

    if os.environ.get("RAMPC_NO_QP_CACHE"):
        return _derive(spec)
    key = _cache_key(spec)
    try:
        folder = cachedir.private_dir(cachedir.default_cache_dir() / "qp", tighten=True)
    except cachedir.UnsafeDirectory as exc:
        cachedir.warn(f"QP cache not used: {exc}")
        return _derive(spec)
    except OSError:  # no cache folder can be made: derive
        return _derive(spec)
    path = folder / f"{key}.npz"
    n, m, N = spec.plant.n, spec.plant.m, spec.N
    nv = N * m + 2 * n + N * n + m
    why = None
    try:
        with cachedir.open_entry(path, MAX_QP_ENTRY_BYTES) as fh, np.load(fh, allow_pickle=False) as z:
            arrays = {name: z[name] for name in _CACHED}
            stored = str(z["sha256"])
        if stored != _digest(arrays):
            why = "integrity hash mismatch (damaged or edited)"
        elif arrays["K"].shape != (nv, nv) or arrays["Gall"].shape != (N * n, nv) \
                or arrays["Ad"].shape != (n, n) or arrays["Bd"].shape != (n, m):
            why = "shapes do not fit the problem"
        elif not all(np.all(np.isfinite(a)) for a in arrays.values()):
            why = "non-finite values"
        else:
            return arrays
    except FileNotFoundError:
        pass
    except cachedir.UntrustedEntry as exc:
        why = str(exc)
    except Exception as exc:  # noqa: BLE001 - unreadable or damaged: derive it again
        why = f"unreadable ({type(exc).__name__})"
    if why:
        cachedir.warn(f"QP cache entry {path} rejected ({why}); rebuilt")
    arrays = _derive(spec)
    try:
        cachedir.write_entry(path, lambda fh: np.savez(fh, **arrays, sha256=_digest(arrays)))
    except OSError:
        pass
    return arrays


def _frozen(a) -> bool:
    """``None`` or a read-only array (its content cannot change behind the solver's back)."""
    return a is None or (type(a) is np.ndarray and not a.flags.writeable)

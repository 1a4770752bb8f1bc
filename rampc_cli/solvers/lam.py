"""The FHOCP (3.5) on the Lebesgue approximation model (3.4), transcribed for CasADi solvers.

Given the LAM as CasADi functions (:class:`LamModel`, built by the controller from its
cost and threshold (3.14)), :class:`LamNlp` states, once,

    min  J = Σ_{i<N} L(x̂^i, û^i) Δt_i + V_f(x̂^N)                         (3.3)
    s.t. x̂^0 = x̄,  x̂^{i+1} = x̂^i + f(x̂^i, û^i) Δt_i  (3.4),  x̂^i ∈ X_i,  û^i ∈ U

in two equivalent transcriptions, which have the same optimum:

- **multiple shooting** (decision ``z = [vec x̂^0..x̂^N; vec û^0..û^{N−1}]``, the LAM as
  equalities ``g = 0``): solved by IPOPT (``solver: ipopt``, the reference). Its ``g``,
  ``J`` and bounds are also the yardstick of the warm-start check (3.11);
- **single shooting** (decision ``û`` only, the states rolled out symbolically, ``x̂^i ∈ X_i``
  as nonlinear inequalities): solved by CasADi's ``sqpmethod`` with DAQP as the QP solver
  and a limited-memory BFGS Hessian (the exact Lagrangian Hessian is indefinite here; DAQP
  needs a positive definite one), warm-started from the caller's guess (the shifted plan
  (3.11)). ``success`` is sqpmethod's own convergence test (primal and dual infeasibility
  ≤ ``tol``) inside ``sqp_max_iter`` iterations; a caller falls back to IPOPT when it fails.
  With ``jit`` the whole SQP (loop, derivatives, DAQP calls) is compiled to C once per
  machine and kept in the cache (:mod:`rampc_cli.solvers.compiled`); it computes the same
  iterates as the interpreted one. Without a C compiler the interpreted SQP runs
  (:attr:`LamNlp.jit_note` says why).

Both are local solvers (the dissertation used the global solver BARON).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rampc_cli.config.lazy import lazy
from rampc_cli.interfaces import SolvePath, SolveResult
from rampc_cli.solvers import compiled, memo
from rampc_cli.solvers.nlp import ipopt_options

ca = lazy("casadi")

SQP_QUIET = {"print_time": False, "print_header": False, "print_iteration": False,
             "print_status": False}


@dataclass
class LamModel:
    """CasADi functions of the LAM for one configuration (smooth and exact variants)."""

    dt: ca.Function  # (x, u) -> Δt (smooth, the NLP's)
    step: ca.Function  # (x, u) -> x + f Δt (smooth)
    stage: ca.Function  # (x, u) -> L (smooth)
    terminal: ca.Function  # x -> V_f (smooth)
    dt_exact: ca.Function  # (x, u) -> Δt with exact norms and max
    stage_exact: ca.Function  # (x, u) -> L with exact norms
    terminal_exact: ca.Function  # x -> V_f with exact norms
    eps_exact: ca.Function  # (x, u) -> ε(x, u) of Lemma 1 (exact)
    ls_exact: ca.Function  # (x, u) -> vec ∂(f Δt)/∂x (exact)
    flow: ca.Function  # (x, u) -> f(x, u)


@dataclass(slots=True, kw_only=True, eq=False)
class LamSolve(SolveResult):
    """One solve of (3.5): a :class:`~rampc_cli.interfaces.SolveResult` (``u_seq``, ``x_pred``
    the LAM plan, unpacked from ``z``; ``path`` ``nlp`` for IPOPT, ``sqp`` for the SQP) with
    the multiple-shooting vector ``z`` itself and ``post``, :meth:`LamNlp.post` of ``z`` when
    the solver computed it already."""

    z: np.ndarray
    post: tuple | None = None


class LamNlp:
    """Build once, solve many times: the LAM FHOCP (3.5) for IPOPT and for SQP (DAQP)."""

    def __init__(self, model: LamModel, N: int, x_lo: np.ndarray, x_hi: np.ndarray,
                 u_lo: np.ndarray, u_hi: np.ndarray, *, tol: float, max_iter: int,
                 sqp_max_iter: int | None = None, jit: bool = False):
        """``x_lo, x_hi``: node bounds (N+1, n) (node 0 free); ``sqp_max_iter=None``: no SQP;
        ``jit``: the SQP compiled (kept in the cache), where a C compiler exists."""
        n, m = x_lo.shape[1], len(u_lo)
        self.model, self.n, self.m, self.N = model, n, m, N
        Xv, Uv, xbar = ca.SX.sym("X", n, N + 1), ca.SX.sym("U", m, N), ca.SX.sym("xbar", n)
        J, J_ex, g, dts = 0, 0, [Xv[:, 0] - xbar], []
        for i in range(N):
            dt = model.dt(Xv[:, i], Uv[:, i])
            dts.append(dt)
            J += model.stage(Xv[:, i], Uv[:, i]) * dt
            J_ex += model.stage_exact(Xv[:, i], Uv[:, i]) * model.dt_exact(Xv[:, i], Uv[:, i])
            g.append(model.step(Xv[:, i], Uv[:, i]) - Xv[:, i + 1])
        J += model.terminal(Xv[:, N])
        J_ex += model.terminal_exact(Xv[:, N])
        z = ca.vertcat(ca.vec(Xv), ca.vec(Uv))
        g = ca.vertcat(*g)
        self.ipopt = memo.nlpsol("lampc", "ipopt", {"x": z, "p": xbar, "f": J, "g": g},
                               ipopt_options(tol, max_iter))
        self.g_fun = ca.Function("g", [z, xbar], [g])
        self.J_fun = ca.Function("J", [z, xbar], [J])
        self.J_exact_fun = ca.Function("J_exact", [z], [J_ex])
        self.dt_fun = ca.Function("dts", [z], [ca.vertcat(*dts)])
        self.nz_x = n * (N + 1)
        self.lbg = np.zeros(g.shape[0])
        self.ubg = np.zeros(g.shape[0])
        self.lbx = np.concatenate([x_lo.reshape(-1), np.tile(u_lo, N)])
        self.ubx = np.concatenate([x_hi.reshape(-1), np.tile(u_hi, N)])
        self.u_lo, self.u_hi = np.tile(u_lo, N), np.tile(u_hi, N)
        # x̂^1..x̂^k from x̂^0 under û^0..û^{k−1}, one call (the LAM (3.4) accumulated)
        self.roll = {k: model.step.mapaccum(f"roll{k}", k) for k in {N, N - 1} if k > 0}
        self._build_fused(z, xbar, g, ca.vertcat(*dts), J_ex)
        self.sqp = self._sqp_call = self._sqp_exit = None
        self.jit_note = None  # why the SQP is not compiled, or a cache entry was refused
        if sqp_max_iter is not None:
            self._build_sqp(x_lo, x_hi, tol, sqp_max_iter)
            if jit:
                self._compile_sqp()

    def _build_fused(self, z, xbar, g, dts, J_ex):
        """Few CasADi calls around each solve (each Python call costs ~20 µs):

        - ``warm_tail(x̄, X (n×N), U (m×N)) -> (z, violation)``: the candidate (3.11) from
          the LAM rollout ``X`` of ``U[:, :N−1]`` (:meth:`rollout`) and ``h`` (numpy, the
          controller's) appended: its last state, packed, and its largest violation of the
          problem at ``x̄`` (as :meth:`violation`);
        - ``post(z) -> (Δt_0..Δt_{N−1}, J_exact, f(x̂^0, û^0))``;
        - ``post_u(x̄, U) -> (z, …post)`` with the states rolled out from the inputs.
        """
        n, m, N, model = self.n, self.m, self.N, self.model
        Xv, Uv = ca.reshape(z[: self.nz_x], n, N + 1), ca.reshape(z[self.nz_x:], m, N)
        self.post = ca.Function("post", [z], [dts, J_ex, model.flow(Xv[:, 0], Uv[:, 0])])
        xb, Xh, Uh = ca.SX.sym("xbar", n), ca.SX.sym("X", n, N), ca.SX.sym("U", m, N)
        zw = ca.vertcat(ca.vec(Xh), model.step(Xh[:, N - 1], Uh[:, N - 1]), ca.vec(Uh))
        gw = ca.substitute(g, ca.vertcat(z, xbar), ca.vertcat(zw, xb))
        parts = [ca.fmax(ca.DM(self.lbg) - gw, 0), ca.fmax(gw - ca.DM(self.ubg), 0),
                 ca.fmax(ca.DM(self.lbx) - zw, 0), ca.fmax(zw - ca.DM(self.ubx), 0)]
        self.warm_tail = ca.Function("warm_tail", [xb, Xh, Uh], [zw, ca.mmax(ca.vertcat(*parts))])
        Uu = ca.SX.sym("U", m, N)
        x, X = xb, [xb]
        for i in range(N):
            x = model.step(x, Uu[:, i])
            X.append(x)
        zu = ca.vertcat(*X, ca.vec(Uu))
        self.post_u = ca.Function("post_u", [xb, Uu], [zu, *self.post(zu)])

    def _build_sqp(self, x_lo, x_hi, tol, max_iter):
        n, m, N, model = self.n, self.m, self.N, self.model
        Uv, xbar = ca.SX.sym("U", m, N), ca.SX.sym("xbar", n)
        x, J, nodes = xbar, 0, []
        for i in range(N):
            J += model.stage(x, Uv[:, i]) * model.dt(x, Uv[:, i])
            x = model.step(x, Uv[:, i])
            nodes.append(x)
        J += model.terminal(x)
        lo, hi = x_lo[1:].reshape(-1), x_hi[1:].reshape(-1)
        rows = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
        g = ca.vertcat(*nodes)[rows.tolist()] if len(rows) else ca.SX(0, 1)
        self.sqp_lbg, self.sqp_ubg = lo[rows], hi[rows]
        opts = {**SQP_QUIET, "qpsol": "daqp", "qpsol_options": {"error_on_fail": False},
                "hessian_approximation": "limited-memory", "lbfgs_memory": max(10, N * m),
                "max_iter": max_iter,
                "tol_pr": tol, "tol_du": tol}
        self.sqp = memo.nlpsol("lampc_sqp", "sqpmethod",
                             {"x": ca.vec(Uv), "p": xbar, "f": J, "g": g}, opts)
        self._sqp_call = self.sqp

    def _compile_sqp(self):
        """The SQP as C (:func:`~rampc_cli.solvers.compiled.compile_functions`), its exit
        read back as ``stats()`` (:class:`~rampc_cli.solvers.compiled.SqpExit`)."""
        out = compiled.compile_functions([self.sqp], patch=compiled.sqpmethod_exit_patch,
                                         patch_tag=compiled.SQP_PATCH_TAG)
        if out is None:
            self.jit_note = f"LAMPC SQP interpreted (not compiled): {compiled.STATUS['note']}"
            return
        self._sqp_call, self._sqp_exit = out.functions[0], compiled.SqpExit(out.lib)
        if "refused" in out.note:
            self.jit_note = f"LAMPC SQP compiled: {out.note}"

    @property
    def jit(self) -> bool:
        """Whether the SQP runs compiled."""
        return self._sqp_exit is not None

    # -- packing ------------------------------------------------------------------------
    def pack(self, X, U) -> np.ndarray:
        return np.concatenate([np.asarray(X, float).reshape(-1), np.asarray(U, float).reshape(-1)])

    def unpack(self, z) -> tuple[np.ndarray, np.ndarray]:
        z = np.asarray(z, float).reshape(-1)
        return z[: self.nz_x].reshape(self.N + 1, self.n), z[self.nz_x:].reshape(self.N, self.m)

    def rollout(self, xbar, U) -> np.ndarray:
        """LAM states ``(k+1, n)`` from ``x̄`` under the inputs ``U`` (k, m), k ∈ {N−1, N}."""
        xbar = np.asarray(xbar, float).reshape(self.n)
        U = np.asarray(U, float)
        if len(U) == 0:
            return xbar[None, :]
        out = np.empty((len(U) + 1, self.n))  # C order: its rows are contiguous vectors
        out[0] = xbar
        out[1:] = np.asarray(self.roll[len(U)](xbar, U.T), float).T
        return out

    # -- solving ------------------------------------------------------------------------
    def solve_ipopt(self, xbar, guess_z) -> LamSolve:
        """IPOPT on the multiple-shooting form from the initial point ``guess_z``."""
        t0 = time.perf_counter()
        sol = self.ipopt(x0=guess_z, p=xbar, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        dt = time.perf_counter() - t0
        st = self.ipopt.stats()
        return self._result(np.asarray(sol["x"], float).reshape(-1), float(sol["f"]), st, dt,
                            SolvePath.NLP)

    def solve_sqp(self, xbar, guess_U) -> LamSolve:
        """SQP (DAQP, L-BFGS) on the single-shooting form from the inputs ``guess_U`` (N, m);
        the returned ``z`` holds the LAM rollout of the solution's inputs (one ``post_u``)."""
        if self.sqp is None:
            raise RuntimeError("LamNlp was built without the SQP path (sqp_max_iter=None)")
        exit_ = self._sqp_exit
        t0 = time.perf_counter()
        if exit_ is not None:
            exit_.clear()
        sol = self._sqp_call(x0=np.asarray(guess_U, float).reshape(-1), p=xbar, lbx=self.u_lo,
                             ubx=self.u_hi, lbg=self.sqp_lbg, ubg=self.sqp_ubg)
        dt = time.perf_counter() - t0
        st = self.sqp.stats() if exit_ is None else exit_.stats()
        z, *post = self.post_u(xbar, sol["x"].reshape((self.m, self.N)))
        return self._result(np.asarray(z, float).reshape(-1), float(sol["f"]), st, dt,
                            SolvePath.SQP, tuple(post))

    def _result(self, z, cost, stats, dt, path, post=None) -> LamSolve:
        X, U = self.unpack(z)
        return LamSolve(u_seq=U, x_pred=X, cost=cost, success=bool(stats["success"]),
                        status=str(stats["return_status"]), iterations=int(stats.get("iter_count", 0)),
                        solve_time=dt, path=path, z=z, post=post)

    def violation(self, z, xbar) -> float:
        """Largest violation of the problem at ``x̄`` by ``z``: ``g(z)`` against
        ``lbg``/``ubg`` and ``z`` against ``lbx``/``ubx`` (0 when feasible)."""
        g = np.asarray(self.g_fun(z, xbar), float).reshape(-1)
        z = np.asarray(z, float).reshape(-1)
        parts = [np.maximum(self.lbg - g, 0), np.maximum(g - self.ubg, 0),
                 np.maximum(self.lbx - z, 0), np.maximum(z - self.ubx, 0)]
        return float(max(p.max(initial=0.0) for p in parts))

"""Multiple-shooting NLP transcription of :class:`~rampc_cli.solvers.ocp.OcpSpec` (any plant).

Decision variables: the node states ``x_0..x_N`` and the held inputs ``u_0..u_{N−1}``.
Each interval is integrated by ``substeps`` classic RK4 steps of the augmented system
``(ẋ, q̇) = (f(x, u) + w, ℓ(x, u))`` so the cost quadrature is as accurate as the
dynamics (4th order; approximate, error O((δ/substeps)⁴)). Solved by IPOPT (MUMPS) built
once; each solve is warm-started from the caller's guess (the shifted previous plan) and,
with ``warm_duals`` (default), from the previous solve's multipliers shifted by one interval
(IPOPT ``warm_start_init_point``, a small initial barrier ``mu_init`` and the adaptive barrier
update): on do-mpc's CSTR 8 IPOPT iterations a solve instead of 28, the same optimum to
IPOPT's tolerance (benchmarks/peer_dompc_cstr.py). Most of an iteration is the exact
Hessian of the RK4 transcription (``t_proc_nlp_hess_l`` in ``stats()``).
"""

from __future__ import annotations

import time

import numpy as np

from rampc_cli.config.lazy import lazy
from rampc_cli.interfaces import SolvePath, SolveResult
from rampc_cli.solvers import memo
from rampc_cli.solvers.ocp import OcpSpec

ca = lazy("casadi")


def ipopt_options(tol: float = 1e-8, max_iter: int = 200) -> dict:
    """The IPOPT options of every rampc NLP (silent; MUMPS, the only linear solver here)."""
    return {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.tol": tol, "ipopt.max_iter": max_iter}


IPOPT_OPTIONS = ipopt_options()
# a primal-dual warm start: IPOPT starts from the given multipliers, close to the optimum
WARM_DUAL_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                     "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_init": 1e-4,
                     "ipopt.mu_strategy": "adaptive"}


def rk4_interval(f: ca.Function, n: int, m: int, dt: float, substeps: int, stage):
    """CasADi Function ``(x, u, w, xr, ur) -> (x_next, ∫ℓ)`` over one held interval."""
    x, u, w = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("w", n)
    xr, ur = ca.SX.sym("xr", n), ca.SX.sym("ur", m)

    def rhs(xx):
        return f(xx, u) + w, stage(xx, u, xr, ur)

    h = dt / substeps
    xk, q = x, 0
    for _ in range(substeps):
        k1, l1 = rhs(xk)
        k2, l2 = rhs(xk + h / 2 * k1)
        k3, l3 = rhs(xk + h / 2 * k2)
        k4, l4 = rhs(xk + h * k3)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q = q + h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
    return ca.Function("interval", [x, u, w, xr, ur], [xk, q])


class MultipleShootingNLP:
    """Build once, solve many times (IPOPT): a :class:`~rampc_cli.interfaces.Solver`."""

    path = SolvePath.NLP

    def __init__(self, spec: OcpSpec, substeps: int = 4, options: dict | None = None,
                 warm_duals: bool = True):
        plant = spec.plant
        n, m, N = plant.n, plant.m, spec.N
        self.spec, self.n, self.m, self.N = spec, n, m, N
        Q, R = ca.DM(spec.Q), ca.DM(spec.R)

        def stage(x, u, xr, ur):
            return ca.bilin(Q, x - xr, x - xr) + ca.bilin(R, u - ur, u - ur)

        interval = rk4_interval(plant.f, n, m, spec.dt, substeps, stage)
        Xv = ca.SX.sym("X", n, N + 1)
        Uv = ca.SX.sym("U", m, N)
        x0, W = ca.SX.sym("x0", n), ca.SX.sym("W", n, N)
        xr, ur = ca.SX.sym("xr", n), ca.SX.sym("ur", m)
        J, g = 0, [Xv[:, 0] - x0]
        for i in range(N):
            xn, q = interval(Xv[:, i], Uv[:, i], W[:, i], xr, ur)
            J += q
            g.append(xn - Xv[:, i + 1])
        if spec.P is not None:
            J += ca.bilin(ca.DM(spec.P), Xv[:, N] - xr, Xv[:, N] - xr)
        z = ca.vertcat(ca.vec(Xv), ca.vec(Uv))
        p = ca.vertcat(x0, ca.vec(W), xr, ur)
        self.solver = memo.nlpsol("ocp", "ipopt", {"x": z, "p": p, "f": J, "g": ca.vertcat(*g)},
                                {**IPOPT_OPTIONS, **(WARM_DUAL_OPTIONS if warm_duals else {}),
                                 **(options or {})})
        self.warm_duals = warm_duals
        self.nx = n * (N + 1)
        self.ng = n * (N + 1)
        lo, hi = spec.node_bounds()
        self.x_lo, self.x_hi = lo, hi
        ulo = spec.U.lower if spec.U is not None else np.full(m, -np.inf)
        uhi = spec.U.upper if spec.U is not None else np.full(m, np.inf)
        self.u_lo, self.u_hi = np.tile(ulo, N), np.tile(uhi, N)
        self._guess = None
        self._duals = None  # (lam_x, lam_g) of the last solve, for warm_duals

    def reset(self) -> None:
        """Forget the last multipliers (the next solve starts IPOPT's duals afresh, as the
        first solve of a run does); the last solution is only IPOPT's start."""
        self._duals = None

    def shifted_duals(self) -> dict:
        """``lam_x0``, ``lam_g0``: the last solve's multipliers advanced by one interval, the
        last node's (and input's) repeated, as the warm start shifts the plan."""
        if self._duals is None:
            return {}
        n, m, N = self.n, self.m, self.N
        lx, lg = self._duals
        LX, LU, LG = lx[: self.nx].reshape(N + 1, n), lx[self.nx:].reshape(N, m), lg.reshape(N + 1, n)
        return {"lam_x0": np.concatenate([LX[1:].reshape(-1), LX[-1], LU[1:].reshape(-1), LU[-1]]),
                "lam_g0": np.concatenate([LG[1:].reshape(-1), LG[-1]])}

    def solve(self, x0, *, x_ref=None, u_ref=None, w=None, x_bounds=None,
              warm=None) -> SolveResult:
        n, m, N = self.n, self.m, self.N
        x0 = np.asarray(x0, float).reshape(n)
        xr = np.zeros(n) if x_ref is None else np.asarray(x_ref, float)
        ur = np.zeros(m) if u_ref is None else np.asarray(u_ref, float)
        W = np.zeros((N, n)) if w is None else np.asarray(w, float).reshape(N, n)
        lo, hi = (self.x_lo, self.x_hi) if x_bounds is None else x_bounds
        lbx = np.concatenate([np.full(n, -np.inf), np.asarray(lo).reshape(-1), self.u_lo])
        ubx = np.concatenate([np.full(n, np.inf), np.asarray(hi).reshape(-1), self.u_hi])
        if warm is not None:
            guess = np.concatenate([np.asarray(warm[0]).reshape(-1), np.asarray(warm[1]).reshape(-1)])
        elif self._guess is not None:
            guess = self._guess
        else:
            guess = np.concatenate([np.tile(x0, N + 1), np.zeros(N * m)])
        p = np.concatenate([x0, W.reshape(-1), xr, ur])
        t0 = time.perf_counter()
        duals = self.shifted_duals() if self.warm_duals and warm is not None else {}
        sol = self.solver(x0=guess, p=p, lbx=lbx, ubx=ubx, lbg=0, ubg=0, **duals)
        dt = time.perf_counter() - t0
        stats = self.solver.stats()
        z = np.asarray(sol["x"]).reshape(-1)
        self._guess = z
        if stats["success"]:
            self._duals = (np.asarray(sol["lam_x"]).reshape(-1), np.asarray(sol["lam_g"]).reshape(-1))
        else:  # a failed solve's multipliers are no start for the next
            self._duals = None
        X = z[: self.nx].reshape(N + 1, n)
        U = z[self.nx:].reshape(N, m)
        return SolveResult(
            u_seq=U, x_pred=X, cost=float(sol["f"]), success=bool(stats["success"]),
            status=str(stats["return_status"]), iterations=int(stats.get("iter_count", 0)),
            solve_time=dt, path=self.path,
        )

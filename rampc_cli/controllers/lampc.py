"""Controller ``lampc``: Lebesgue-approximation MPC, self-triggered (Yang 2021, Ch. 3; docs/algorithms.md §3).

At each sample ``t_k`` the controller gets ``x̄(t_k) = x(t_k) + ω_k`` (``‖ω‖ ≤ σ``) and
solves the FHOCP (3.5) on the **Lebesgue approximation model** (3.4)::

    x̂^0 = x̄(t_k),   x̂^{i+1} = x̂^i + f(x̂^i, û^i) Δt_i,   t^{i+1} = t^i + Δt_i
    Δt_i = D(x̂^i, û^i)/‖f(x̂^i, û^i)‖ = log(max{ρ L(x̂^i, û^i)/‖f‖, δ} + 1) / L_f     (3.14)
    J = Σ_{i<N} L(x̂^i, û^i) Δt_i + V_f(x̂^N)                                          (3.3)
    x̂^i ∈ X_i (i = 1..N−1),  x̂^N ∈ X_f,  û^i ∈ U

and applies ``û^{0,*}`` until the self-triggered next sample ``t_{k+1} = t_k + Δt_0*`` (3.6),
which it returns as ``Command.t_next``. ``Δt_i ≥ log(1 + δ)/L_f > 0`` always (no Zeno):
the implementation keeps this exactly (the smooth max below is ≥ the max). The horizon
``T_k = t^N − t^0`` varies with the plan.

**Tightened sets** (3.12): ``X_i = X ⊖ B(r_i)``, ``r_i = ε (Σ_{p=1}^{i} (L_s+1)^{p−1} + 1)``;
a box minus a Euclidean ball of radius ``r`` is the box shrunk by ``r`` on every side
(exact). ``terminal_set: tightened`` takes ``X_f = X ⊖ B(r_N)`` — the same formula at
``i = N`` — which is the largest box with ``X_f ⊕ B(ε(L_s+1)^{N−1}) ⊂ X_{N−1}`` that (3.9)
requires. Node 0 (the noisy measurement) is never constrained. ``ε`` and ``L_s`` are
(``tightening``):

- ``theory``: computed from their definitions over ``X × U`` (Lemma 1 and (3.7))::

      ε   = max_{X×U} D (e^{L_f D/‖f‖} − 1) + σ e^{L_f D/‖f‖}
      L_s = sup_{X×U} ‖∂/∂x [D f/‖f‖]‖₂ = sup ‖∂(f Δt)/∂x‖₂

  by a grid (``theory_grid`` points per coordinate, even so no coordinate is 0 where the
  norms have kinks) plus a bounded local refinement (Powell) from the best grid points —
  a maximum up to local optimality, with exact norms and max. For the crane with
  σ = 0.05 these empty ``X_1`` already (see ``scenarios/crane_lampc.yaml``); the
  controller then refuses to build and says which set is empty.
- ``{type: given, epsilon, L_s}``: values from the scenario (stated and justified there);
- ``none``: ``X_i = X``.

The theory values are computed and logged in every case (``/lampc/tightening``).

**Terminal law** ``h`` (3.11) (``terminal_law``): ``zero``; ``{type: linear, K}``:
``h(x) = sat_U(−K x)``; ``{type: lqr, Q, R}``: the same with ``K`` the continuous-time LQR
gain of the linearisation of ``f`` at the origin. Saturation keeps ``h(x) ∈ U`` everywhere
(the role of ``X_U`` in (3.9)). Conditions (3.10) and (3.16) are *not* verified by the code
(for the crane with ``V_f = w‖x‖``, (3.16) fails at every ``x = (0, 0, φ, 0)``, ``φ ≠ 0``,
whatever ``h``: the LAM step cannot decrease ``‖x‖`` there while ``L Δt > 0``).

**Warm start and fallback** (3.11): from the previous applied plan ``û_k`` the candidate
``û_{k+1}^i = û_k^{i+1}`` (``i ≤ N−2``), ``û_{k+1}^{N−1} = h(x̂_{k+1}^{N−1})``, with the states
rolled out on the LAM from ``x̄(t_{k+1})``. It is the solver's initial point and, when the
solve fails, the applied plan (path ``shifted_fallback``, an event is logged). Its
constraint violation for the new problem (``g`` against ``lbg = ubg = 0`` and the variable
bounds, evaluated with the NLP's own functions) is logged as ``/lampc/warm_start`` —
Theorem 1 says it is feasible. With no previous plan, the first failure applies the
solver's iterate clipped to ``U`` (``unsolved_clipped``).

**Ablation** (``fixed_step``): replaces (3.14) by a constant ``Δt_i``, which turns LAMPC
into a periodic Euler-model MPC with the same cost, to isolate what self-triggering buys.
The theory constants still use (3.14)'s ``Δt``, ``epsilon_k`` the applied interval; the
``log(1 + δ)/L_f`` floor then no longer applies.

**Smooth norms** (the NLP needs derivatives): every ``‖z‖`` in ``L``, ``V_f`` and ``Δt`` is
``‖z‖_s = √(‖z‖² + ε_s²) − ε_s`` (``smoothing`` = ``ε_s``, default 1e-2): convex, smooth,
0 at 0 and within ``ε_s`` of ``‖z‖`` (``‖z‖ − ε_s ≤ ‖z‖_s ≤ ‖z‖``). The max in (3.14) is
``smax(a, b) = (a + b + √((a − b)² + ε_s²))/2 ≥ max(a, b)``. ``ρL/‖f‖`` is taken from the
cost in closed form where it has one (``flow_norm``: ``ρ(‖x‖ + ‖u‖ + 1)``, so ``‖f‖`` cancels
and the ``δ`` floor is inactive whenever ``ρ > δ``), else ``ρL/√(‖f‖² + ε_s²)``.

**Solver** (:mod:`rampc_cli.solvers.lam`, built once): ``solver: sqp`` (default) solves
the single-shooting form by SQP (DAQP QPs, L-BFGS Hessian) from the candidate (3.11);
when it does not pass its convergence test within ``sqp_max_iter`` iterations, IPOPT solves
the multiple-shooting form from the same candidate (path ``ipopt_rescue``, an ``info``
event). ``solver: ipopt`` is IPOPT on the multiple-shooting form only (the reference).
``jit`` (default true): the SQP is compiled to C by the system compiler once per machine and
kept in the cache, hash-checked before it is loaded (:mod:`rampc_cli.solvers.compiled`); it
computes the same iterates. Without a compiler (or ``RAMPC_NO_JIT=1``) the interpreted SQP
runs and one ``info`` event says so at the first sample, as it does when a cache entry was
refused and rebuilt. The
``δ`` of (3.14) is the key ``threshold_floor``. The dissertation used the global solver
BARON; both are local.

Logged per sample (``Command.info``): ``/controller/cost`` {cost}, ``/controller/solve_time``
{solve_time}, ``/controller/status`` {status, success, iterations, path: ``sqp`` | ``nlp``
(IPOPT) | ``ipopt_rescue`` | ``shifted_fallback`` | ``unsolved_clipped``}, ``/controller/prediction`` {t (cumulative LAM
times from ``t_k``), x (N+1, n), u (N, m)}, ``/lampc/value`` {V: the NLP cost of the applied
plan, ``V(x̄(t_k))`` when solved; V_exact: (3.3) of the same plan with exact norms and max},
``/lampc/interval`` {dt0, epsilon_k (Lemma 1's bound for
this sample)}, ``/lampc/horizon`` {T}, ``/lampc/steps`` {dt: all ``Δt_i``},
``/lampc/warm_start`` {violation} (from the second sample on), and once, at the first
sample, ``/lampc/tightening`` {epsilon, L_s, L_f, radii (r_0..r_N), source,
theory_epsilon, theory_L_s, dt_min = log(1 + δ)/L_f}.
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal, Union

import numpy as np
from pydantic import Field, NonNegativeFloat, PositiveFloat, PositiveInt, StrictBool

from rampc_cli.config.base import (
    BoxSpec,
    Strict,
    VectorOrMatrix,
    as_matrix,
    problem_size_problems,
    weight_shape_problem,
)
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.config.lazy import lazy
from rampc_cli.controllers.compensation import DelayCompensation
from rampc_cli.controllers.costs import FlowNormCostConfig, QuadraticCostConfig
from rampc_cli.guarantees.check import Theory
from rampc_cli.guarantees.lampc import LAMPC, theory_constants, tightening_radii
from rampc_cli.interfaces import Command, SolvePath
from rampc_cli.plants.base import Box, Plant
from rampc_cli.solvers.lam import LamModel, LamNlp, LamSolve

ca = lazy("casadi")
sla = lazy("scipy.linalg")  # on first use (loading a scenario needs none)

LampcCost = Annotated[Union[FlowNormCostConfig, QuadraticCostConfig], Field(discriminator="type")]


class GivenTightening(Strict):
    """ε and L_s of (3.12) given by the scenario (say there where they come from)."""

    type: Literal["given"] = "given"
    epsilon: NonNegativeFloat = Field(description="ε of Lemma 1, in state units")
    L_s: NonNegativeFloat = Field(description="L_s of (3.7)")


class LinearLaw(Strict):
    """h(x) = sat_U(−K x)."""

    type: Literal["linear"] = "linear"
    K: VectorOrMatrix = Field(description="gain, m×n (a list of n numbers when m = 1)")


class LqrLaw(Strict):
    """h(x) = sat_U(−K x), K the continuous-time LQR gain of the linearisation at 0."""

    type: Literal["lqr"] = "lqr"
    Q: VectorOrMatrix = Field(description="LQR state weight (n diagonal entries or n×n)")
    R: VectorOrMatrix = Field(description="LQR input weight (m diagonal entries or m×m)")


class LampcConfig(DelayCompensation):
    """LAMPC: Lebesgue-approximation MPC with self-triggered sampling (Yang 2021, Ch. 3)."""

    type: Literal["lampc"] = "lampc"
    needs: ClassVar[frozenset[C]] = frozenset({C.L_F})
    waivers: ClassVar[dict] = {C.L_F: "lipschitz"}  # a given L_f stands in for the plant's
    theory: ClassVar[Theory] = LAMPC
    N: PositiveInt = Field(description="LAM iterations per FHOCP (the horizon T_k varies)")
    rho: float = Field(gt=0.0, lt=1.0, description="ρ ∈ (0, 1) of the threshold (3.14)")
    threshold_floor: PositiveFloat = Field(
        description="δ > 0 of (3.14), the floor of the threshold ρL/‖f‖: Δt_i ≥ log(1 + δ)/L_f")
    cost: LampcCost = Field(description="L and V_f: flow_norm (§3.5) or quadratic")
    noise_bound: NonNegativeFloat = Field(description="σ with ‖ω‖ ≤ σ (3.2), state units; enters ε")
    lipschitz: PositiveFloat | None = Field(
        default=None, description="L_f (default: the plant's constants.L_f, over its X × U)")
    tightening: Union[Literal["theory", "none"], GivenTightening] = Field(
        default="theory", description="ε, L_s of (3.12): theory (computed), none, or given")
    terminal_set: Union[Literal["tightened", "X", "none"], BoxSpec] = Field(
        default="tightened", description="X_f: tightened = X ⊖ B(r_N), X, none, or a box")
    terminal_law: Union[Literal["zero"], LinearLaw, LqrLaw] = Field(
        default="zero", description="h of (3.11): zero, {type: linear, K} or {type: lqr, Q, R}")
    fixed_step: PositiveFloat | None = Field(
        default=None, description="ablation only: Δt_i ≡ fixed_step s (periodic sampling, same cost and LAM); not Ch. 3")
    smoothing: PositiveFloat = Field(default=1e-2, description="ε_s of the smooth norm √(‖z‖²+ε_s²) − ε_s")
    theory_grid: PositiveInt = Field(default=6, description="grid points per coordinate for the theory ε, L_s")
    solver: Literal["sqp", "ipopt"] = Field(
        default="sqp", description="sqp: SQP (DAQP, L-BFGS) warm-started, IPOPT when it does not "
        "converge; ipopt: IPOPT only (the reference)")
    sqp_max_iter: PositiveInt = Field(default=50, description="SQP iteration budget per solve")
    max_iter: PositiveInt = Field(default=100, description="IPOPT iteration limit per solve")
    tol: PositiveFloat = Field(default=1e-6, description="tolerance of IPOPT and of the SQP's convergence test")
    jit: StrictBool = Field(
        default=True, description="compile the SQP to C with the system compiler, once per machine "
        "(kept in the cache, hash-checked); false, or no compiler: interpreted (same iterates)")

    def size_problems(self, n: int, m: int) -> list[str]:
        problems = super().size_problems(n, m)  # cost, terminal_set
        law = self.terminal_law
        if isinstance(law, LinearLaw):
            K = np.asarray(law.K, float)
            if K.ndim == 1:
                K = K.reshape(1, -1)
            if K.shape != (m, n):
                problems.append(f"[terminal_law.K] must be {m}×{n} (got {K.shape[0]}×{K.shape[1]})")
        elif isinstance(law, LqrLaw):
            for name, value, dim in (("Q", law.Q, n), ("R", law.R, m)):
                why = weight_shape_problem(value, dim)
                if why:
                    problems.append(f"[terminal_law.{name}] {why}")
        if isinstance(self.cost, QuadraticCostConfig) and self.cost.P == "riccati":
            problems.append("[cost.P] lampc needs P given (or 'none'), not 'riccati'")
        if self.rho <= self.threshold_floor:
            problems.append(f"[threshold_floor] δ = {self.threshold_floor} should be small "
                            f"against ρ = {self.rho} (docs/algorithms.md §3)")
        # the FHOCP: N LAM steps of state and input, their boxes and the terminal set
        problems += problem_size_problems("N", self.N * (n + m) + n, self.N * (n + m) + n,
                                          "use fewer LAM iterations N")
        return problems

    def build(self, plant: Plant) -> LampcController:
        return self.compensated(LampcController(self, plant), plant)

    def lam_model(self, plant: Plant, L_f: float) -> LamModel:
        """The LAM model this config builds on ``plant`` (:func:`lam_model`)."""
        return lam_model(self, plant, L_f)

    def terminal_gain(self, plant: Plant) -> np.ndarray:
        """``K`` of the terminal law ``h(x) = −K x`` (:func:`terminal_gain`)."""
        return terminal_gain(self, plant)


# ------------------------------------------------------------------ model pieces (CasADi)


def smooth_norm(eps: float):
    return lambda z: ca.sqrt(ca.sumsqr(z) + eps * eps) - eps


def exact_norm(z):
    return ca.norm_2(z)


def smooth_max(eps: float):
    return lambda a, b: 0.5 * (a + b + ca.sqrt((a - b) ** 2 + eps * eps))


def _quadratic_parts(cost: QuadraticCostConfig, n: int, m: int):
    Q, R = (ca.DM(w) for w in cost.matrices(n, m))
    xr, ur = (ca.DM(r) for r in cost.references(n, m))
    P = None if cost.P == "none" else ca.DM(as_matrix(cost.P, n))

    def stage(x, u, fx, norm):
        return ca.bilin(Q, x - xr, x - xr) + ca.bilin(R, u - ur, u - ur)

    def terminal(x, norm):
        return 0 if P is None else ca.bilin(P, x - xr, x - xr)

    return stage, terminal


def cost_parts(cost, n: int, m: int, flow_floor: float):
    """``(stage(x,u,f,norm), terminal(x,norm), ratio(x,u,f,norm) = L/‖f‖)``."""
    if isinstance(cost, FlowNormCostConfig):
        return (cost.stage_casadi, cost.terminal_casadi,
                lambda x, u, fx, norm: cost.stage_over_flow_casadi(x, u, norm))
    stage, terminal = _quadratic_parts(cost, n, m)

    def ratio(x, u, fx, norm):
        return stage(x, u, fx, norm) / ca.sqrt(ca.sumsqr(fx) + flow_floor ** 2)

    return stage, terminal, ratio


def lam_model(cfg: LampcConfig, plant: Plant, L_f: float) -> LamModel:
    n, m, es = plant.n, plant.m, cfg.smoothing
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    fx = plant.f(x, u)
    stage, terminal, ratio = cost_parts(cfg.cost, n, m, es)
    sn, smax = smooth_norm(es), smooth_max(es)
    dt = ca.log(smax(cfg.rho * ratio(x, u, fx, sn), cfg.threshold_floor) + 1.0) / L_f
    if cfg.fixed_step is not None:  # the periodic ablation: same cost, same Euler model
        dt = ca.SX(cfg.fixed_step)
    dt_ex = ca.log(ca.fmax(cfg.rho * ratio(x, u, fx, exact_norm), cfg.threshold_floor) + 1.0) / L_f
    D = ca.norm_2(fx) * dt_ex
    eps = D * (ca.exp(L_f * dt_ex) - 1.0) + cfg.noise_bound * ca.exp(L_f * dt_ex)
    jac = ca.jacobian(fx * dt_ex, x)
    return LamModel(
        dt=ca.Function("dt", [x, u], [dt]),
        step=ca.Function("lam_step", [x, u], [x + fx * dt]),
        stage=ca.Function("L", [x, u], [stage(x, u, fx, sn)]),
        terminal=ca.Function("Vf", [x], [terminal(x, sn)]),
        dt_exact=ca.Function("dt_exact", [x, u], [dt_ex]),
        stage_exact=ca.Function("L_exact", [x, u], [stage(x, u, fx, exact_norm)]),
        terminal_exact=ca.Function("Vf_exact", [x], [terminal(x, exact_norm)]),
        eps_exact=ca.Function("eps_exact", [x, u], [eps]),
        ls_exact=ca.Function("ls_exact", [x, u], [ca.vec(jac)]),
        flow=ca.Function("f", [x, u], [fx]),
    )


def shrink(box: Box, r: float) -> Box:
    """``box ⊖ B(r)`` for the Euclidean ball: the box shrunk by ``r`` on every side (exact)."""
    return Box(box.lower + r, box.upper - r)


def terminal_gain(cfg: LampcConfig, plant: Plant) -> np.ndarray:
    n, m = plant.n, plant.m
    law = cfg.terminal_law
    if law == "zero":
        return np.zeros((m, n))
    if isinstance(law, LinearLaw):
        return np.asarray(law.K, float).reshape(m, n)
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    fx = plant.f(x, u)
    lin = ca.Function("lin", [x, u], [ca.jacobian(fx, x), ca.jacobian(fx, u)])
    A, B = (np.asarray(M, float) for M in lin(np.zeros(n), np.zeros(m)))
    Q, R = as_matrix(law.Q, n), as_matrix(law.R, m)
    P = sla.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


# ------------------------------------------------------------------ the controller


class LampcController:
    """LAMPC (a Controller, rampc_cli.interfaces): solve the LAM problem at each self-triggered sample t_k + Δt_0*."""

    self_triggered = True  # t_next is its own: delay_compensation counts it from when u acts

    def __init__(self, cfg: LampcConfig, plant: Plant):
        self.cfg, self.plant = cfg, plant
        n, m, N = plant.n, plant.m, cfg.N
        self.n, self.m, self.N = n, m, N
        L_f = cfg.lipschitz if cfg.lipschitz is not None else plant.constants.get("L_f")
        if L_f is None:
            raise ValueError(f"plant {plant.name} has no constants.L_f: give controller.lipschitz")
        self.L_f = float(L_f)
        self.dt_min = float(np.log1p(cfg.threshold_floor) / self.L_f)
        self.model = lam_model(cfg, plant, self.L_f)
        self.theory_epsilon, self.theory_L_s = theory_constants(self.model, plant, cfg.theory_grid)
        t = cfg.tightening
        if t == "theory":
            self.epsilon, self.L_s, self.tightening_source = self.theory_epsilon, self.theory_L_s, "theory"
        elif t == "none":
            self.epsilon, self.L_s, self.tightening_source = 0.0, 0.0, "none"
        else:
            self.epsilon, self.L_s, self.tightening_source = t.epsilon, t.L_s, "given"
        self.radii = tightening_radii(self.epsilon, self.L_s, N)
        self.K = terminal_gain(cfg, plant)
        self.U = plant.U
        self._node_bounds()
        self._build_nlp()
        self.reset()

    # -- constraint sets (3.12) -----------------------------------------------------------
    def _node_bounds(self):
        cfg, X, N, n = self.cfg, self.plant.X, self.N, self.n
        lo, hi = np.full((N + 1, n), -np.inf), np.full((N + 1, n), np.inf)
        for i in range(1, N):
            lo[i], hi[i] = X.lower + self.radii[i], X.upper - self.radii[i]
        ts = cfg.terminal_set
        if ts == "tightened":
            lo[N], hi[N] = X.lower + self.radii[N], X.upper - self.radii[N]
        elif ts == "X":
            lo[N], hi[N] = X.lower, X.upper
        elif ts != "none":
            lo[N], hi[N] = np.asarray(ts.lower, float), np.asarray(ts.upper, float)
        empty = [i for i in range(1, N + 1) if np.any(lo[i] > hi[i])]
        if empty:
            first = empty[0]
            raise ValueError(
                f"lampc: the tightened set X_{first} is empty (ε = {self.epsilon:.4g}, "
                f"L_s = {self.L_s:.4g} [{self.tightening_source}], r_{first} = {self.radii[first]:.4g} "
                f"exceeds a half-width of X = {X.upper.tolist()}); use a smaller N or ρ, "
                "or tightening: {type: given, epsilon, L_s}")
        self.x_lo, self.x_hi = lo, hi
        self.Xf = Box(lo[N], hi[N])

    def h(self, x) -> np.ndarray:
        """The terminal law ``h(x) = sat_U(−K x)``."""
        # contiguous: numpy's matmul sums in another order for a strided vector
        return self.U.clip(-self.K @ np.ascontiguousarray(x, float).reshape(self.n))

    # -- the NLP (rampc_cli.solvers.lam) ---------------------------------------------------
    def _build_nlp(self):
        cfg = self.cfg
        self.nlp = nlp = LamNlp(self.model, self.N, self.x_lo, self.x_hi, self.U.lower, self.U.upper,
                                tol=cfg.tol, max_iter=cfg.max_iter,
                                sqp_max_iter=cfg.sqp_max_iter if cfg.solver == "sqp" else None,
                                jit=cfg.jit)
        self.g_fun, self.J_fun, self.J_exact_fun, self.dt_fun = nlp.g_fun, nlp.J_fun, nlp.J_exact_fun, nlp.dt_fun
        self.lbg, self.ubg, self.lbx, self.ubx = nlp.lbg, nlp.ubg, nlp.lbx, nlp.ubx
        self.pack, self.unpack, self.rollout = nlp.pack, nlp.unpack, nlp.rollout
        self.constraint_violation = nlp.violation

    def warm_start(self, xbar, U_prev) -> tuple[np.ndarray, np.ndarray]:
        """The candidate (3.11): ``U_prev`` shifted by one LAM step, ``h`` appended, rolled
        out on the LAM from ``x̄``."""
        U = np.empty((self.N, self.m))
        U[:-1] = U_prev[1:]
        X = np.empty((self.N + 1, self.n))
        X[:-1] = self.rollout(xbar, U[:-1])
        U[-1] = self.h(X[-2])
        X[-1] = np.asarray(self.model.step(X[-2], U[-1]), float).reshape(-1)
        return X, U

    def law_rollout(self, xbar) -> tuple[np.ndarray, np.ndarray]:
        """``û^i = h(x̂^i)`` along the LAM (the first initial guess)."""
        U = np.empty((self.N, self.m))
        X = np.empty((self.N + 1, self.n))
        X[0] = xbar
        for i in range(self.N):
            U[i] = self.h(X[i])
            X[i + 1] = np.asarray(self.model.step(X[i], U[i]), float).reshape(-1)
        return X, U

    def solve(self, t: float, xbar, zw) -> tuple[LamSolve, SolvePath, list]:
        """Solve (3.5) from the initial point ``zw``: ``(result, path, events)``. ``solver:
        sqp`` tries SQP first and, when it does not converge, IPOPT (path ``ipopt_rescue``,
        an event); ``solver: ipopt`` runs IPOPT only (path ``nlp``)."""
        if self.cfg.solver == "ipopt":
            res = self.nlp.solve_ipopt(xbar, zw)
            return res, res.path, []
        fast = self.nlp.solve_sqp(xbar, zw[self.nlp.nz_x:])
        if fast.success:
            return fast, fast.path, []
        res = self.nlp.solve_ipopt(xbar, zw)
        res.solve_time += fast.solve_time
        res.path = SolvePath.IPOPT_RESCUE
        msg = (f"t={t:.3f}s: SQP {fast.status} after {fast.iterations} iterations; "
               f"IPOPT from the same start: {res.status}")
        return res, res.path, [("info", msg)]

    # -- the controller interface ---------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        self._U_prev = None  # inputs of the last applied plan
        self._first = True

    def step(self, t: float, y: np.ndarray) -> Command:
        xbar = np.asarray(y, float).reshape(self.n)
        info = {}
        if self._U_prev is not None:  # the candidate (3.11) and its violation
            U = np.empty((self.N, self.m))
            U[:-1] = self._U_prev[1:]
            X = self.rollout(xbar, U[:-1])
            U[-1] = self.h(X[-1])
            zw, viol = self.nlp.warm_tail(xbar, X.T, U.T)
            zw = np.asarray(zw, float).reshape(-1)
            info["/lampc/warm_start"] = {"violation": float(viol)}
        else:
            zw = self.pack(*self.law_rollout(xbar))
        res, path, events = self.solve(t, xbar, zw)
        z, cost, success, status, post = res.z, res.cost, res.success, res.status, res.post
        if not success:
            if self._U_prev is not None:
                z, path = zw, SolvePath.SHIFTED_FALLBACK
                events.append(("warning", f"t={t:.3f}s: solver {status}; applying the shifted "
                                          "previous plan with h appended (3.11)"))
            else:
                X, U = self.unpack(z)
                U = np.clip(U, self.U.lower, self.U.upper)
                z, path = self.pack(self.rollout(xbar, U), U), SolvePath.UNSOLVED_CLIPPED
                events.append(("error", f"t={t:.3f}s: solver {status} and no previous plan; "
                                        "applying its iterate clipped to U"))
            cost, post = float(self.J_fun(z, xbar)), None
        X, U = self.unpack(z)
        if post is None:
            post = self.nlp.post(z)
        dts = np.asarray(post[0], float).reshape(-1)  # of the solver's plan
        Uc = np.clip(U, self.U.lower, self.U.upper)  # IPOPT may overshoot a bound by ~1e-8
        if np.array_equal(Uc, U):
            V_exact, f0 = float(post[1]), np.asarray(post[2], float).reshape(-1)
        else:  # (3.3) and Lemma 1 of the applied (clipped) plan
            V_exact, f0 = float(self.J_exact_fun(self.pack(X, Uc))), self.plant.f_numpy(X[0], Uc[0])
        U = Uc
        self._U_prev = U
        dt0 = float(dts[0])
        q0 = np.exp(self.L_f * dt0)
        eps_k = float(np.linalg.norm(f0) * dt0 * (q0 - 1.0) + self.cfg.noise_bound * q0)
        info.update({
            "/controller/cost": {"cost": cost},
            "/controller/solve_time": {"solve_time": res.solve_time},
            "/controller/status": {"status": status, "success": success,
                                   "iterations": res.iterations, "path": path},
            "/controller/prediction": {"t": t + np.concatenate([[0.0], np.cumsum(dts)]),
                                       "x": X, "u": U},
            "/lampc/value": {"V": cost, "V_exact": V_exact},
            "/lampc/interval": {"dt0": dt0, "epsilon_k": eps_k},
            "/lampc/horizon": {"T": float(dts.sum())},
            "/lampc/steps": {"dt": dts},
        })
        if self._first:
            if self.nlp.jit_note:  # no compiler, or a refused cache entry (rebuilt)
                events.append(("info", self.nlp.jit_note))
            info["/lampc/tightening"] = {
                "epsilon": self.epsilon, "L_s": self.L_s, "L_f": self.L_f, "radii": self.radii,
                "source": self.tightening_source, "theory_epsilon": self.theory_epsilon,
                "theory_L_s": self.theory_L_s, "dt_min": self.dt_min}
            self._first = False
        return Command(u=U[0].copy(), t_next=t + dt0, info=info, events=events)

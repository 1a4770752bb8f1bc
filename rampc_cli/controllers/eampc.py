"""Controller ``eampc``: explicit adaptive MPC (Yang 2021, Chapter 4; docs/algorithms.md §4).

For a control-affine plant ``ẋ = f(x) + B u`` sampled every ``T``:

**Estimator** (4.11)–(4.12), ``Γ ∈ (0, 1)``, ``x̂_0 = x_0``::

    ε_k = x̂_k − x_k,   σ_k = −(Γ/T) ε_k + f(x_k),   x̂_{k+1} = Γ ε_k + x_k + B T u_k + T σ_k

(``x_k`` is the measurement ``y``; the controller never sees the true state.)

**FHOCP** (Problem 3), parameters ``θ = (x_k, σ_k)``, ``N = horizon / T`` steps::

    x̄^{i+1} = x̄^i + B T ū^i + T σ_k,  x̄^0 = x_k
    J = Σ_{i<N} w (x̄^iᵀQx̄^i + ū^iᵀRū^i) + x̄^NᵀPx̄^N,   x̄^i ∈ X̄_i (i = 1..N),  ū^i ∈ U

with ``w = 1`` (``stage_cost: sum``, (4.9) as printed) or ``w = T`` (``stage_cost: riemann``:
the rectangle rule for ``∫ℓ dt + V_f``, the cost ``nmpc`` minimises and ``rampc`` scores).
The model is Euler with the drift frozen at ``σ_k`` — the approximation EAMPC makes and
bounds (Lemma 1); the QP itself is solved exactly.

**Tightening** (4.13), (4.19)–(4.21), in the chosen ``norm``::

    φ(τ) = l_x (f_max + max_U‖Bu‖)(τ + ΓT),   Λ = T(Γ l_x + Γ + l_x)(f_max + max_U‖Bu‖)
    γ_j = Tφ(T) + j T Λ,   X̄_i = X ⊖ B(ε_i)
    theory  (default, (4.21) as printed):  ε_i = (i+1)Tφ(T) + Σ_{p<i} pTΛ = Tφ(T) + Σ_{j<i} γ_j
    example (§4.7's numbers, heuristic):   ε_i = Σ_{j<i} γ_j   (drops the margin Tφ(T))

for i = 1..N (node 0, the measurement, is never constrained: ε_0 = 0). ``theory`` is what
Theorem 1 (4.17) (``X̄_1 = X ⊖ 2B(Tφ)``) and Lemma 3 need — given constants that hold,
it keeps x(t) ∈ X between the samples; ``example`` reproduces 4.85, 4.56, 4.12, 3.52 on
poly2 but tightens too little by Tφ(T) (the state may leave X between samples by up to
that), so it is a heuristic; ``none`` uses ``X`` (no guarantee). ``f_max = l_x max_X ‖x‖``
(4.7) unless given. A box minus a ball of radius ε (∞- or 2-norm) is the box shrunk by ε
on every side. ``node_sets: uniform`` uses the tightest ``X̄_N`` at every node (what §4.7
does), ``per_step`` uses ``X̄_i`` at node ``i``; only ``per_step`` meets Theorem 2's
recursion ``X̄_{i+1} ⊕ B(γ_i) ⊆ X̄_i`` (the check reads the imposed sets). Node ``N`` is also
in ``X_f`` (``terminal_set``: ``tightened`` = ``X̄_N``; ``certified`` = the largest ``s·X̄_N``,
``s ≤ 1``, on which (4.23) is certified for ``h = sat_U(−B⁺(x/T + f(x)))``,
:mod:`rampc_cli.guarantees.eampc_terminal`, a validation error if none; ``X``, ``none`` or a box).

Config keys use the dissertation's letters, one meaning each: ``T`` the sampling period,
``Gamma`` the estimator gain Γ (γ_j are the bounds (4.20)); the old ``period``/``gamma``
keys are refused with the new name (:func:`migrate_legacy` converts a stored run's dict).

**Solvers** (``solver``): ``explicit`` — the offline partition of :mod:`rampc_cli.solvers.explicit.mpqp`
evaluated by point location (blockwise when the matrices decouple,
:mod:`rampc_cli.solvers.explicit.blocks`; ``explicit.grow`` adds the critical region of every new
θ met online to the partition and its cache, :func:`rampc_cli.solvers.explicit.build.grow`); ``online`` — the same QP solved by DAQP every step; ``auto`` —
explicit where the partition has a region at ``θ``, DAQP otherwise (outside the parameter
box, in a part the build did not reach, or when the build stopped at its limits; an event
says so). When no solution exists the previous plan shifted by one step is applied
(``shifted_fallback``), or with no plan left the dissertation's law
``h(x) = −B⁺(x/T + f(x))`` clipped to ``U`` (``terminal_law``).

Logged per step (``Command.info``): ``/estimator/sigma`` {sigma}, ``/estimator/epsilon``
{epsilon} (the estimator error ``ε_k``), ``/estimator/x_hat`` {x_hat}, ``/controller/region``
{region} (−1 when not explicit; for a separable law the mixed-radix number of the blocks'
region ids), ``/controller/status`` {status, success, iterations, path: explicit | online |
shifted_fallback | terminal_law, region: known | grown | none (was θ's region in the
partition, added by ``explicit.grow`` at this step, or neither)}, ``/controller/cost``,
``/controller/solve_time`` (point location + law evaluation, or the DAQP call),
``/controller/prediction``; once, at the first step, ``/controller/explicit_law`` {summary,
n_regions, blocks (regions per block), source, coverage, complete, reason} (the start-up
event's facts as fields; ``rampc run`` prints ``summary``). The true ``f(x_k)`` is not logged by the controller (it must
not see the truth): :mod:`rampc_cli.analysis.figures.eampc` computes it from ``/truth/x``.
"""

from __future__ import annotations

import time
from typing import ClassVar, Literal, Union

import numpy as np
from pydantic import Field, PositiveFloat, PositiveInt, model_validator

from rampc_cli.config.base import BoxSpec, HorizonPeriod, Strict, problem_size_problems
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.controllers.compensation import DelayCompensation
from rampc_cli.controllers.costs import QuadraticCostConfig
from rampc_cli.guarantees.check import Theory
from rampc_cli.guarantees.eampc import EAMPC, Tightening, max_norm_over_box
from rampc_cli.interfaces import Command, SolvePath
from rampc_cli.plants.base import Box, Plant
from rampc_cli.solvers.explicit.blocks import BlockPartition, build_explicit
from rampc_cli.solvers.explicit.build import BuildSettings, grow
from rampc_cli.solvers.explicit.kernel import STATUS as kernel_status
from rampc_cli.solvers.explicit.mpqp import OnlineQP, ParametricQP, Partition

MAX_SWITCH_EVENTS = 10  # explicit ↔ online changes reported as events per run (all are in the status)

# --------------------------------------------------------------------------- estimator


class DiscreteAdaptiveEstimator:
    """(4.11)–(4.12): call :meth:`measure` at ``t_k`` with ``x_k``, then :meth:`apply` with ``u_k``."""

    def __init__(self, drift, B, T: float, Gamma: float):
        self.drift, self.B, self.T, self.Gamma = drift, np.asarray(B, float), float(T), float(Gamma)
        self.reset()

    def reset(self) -> None:
        self.x_hat = None
        self._last = None

    def measure(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``(σ_k, ε_k)`` from the sampled state ``x_k``; ``x̂_0 = x_0`` on the first call."""
        x = np.asarray(x, float)
        if self.x_hat is None:
            self.x_hat = x.copy()
        eps = self.x_hat - x
        sigma = -(self.Gamma / self.T) * eps + self.drift(x)
        self._last = (x, eps, sigma)
        return sigma, eps

    def apply(self, u) -> np.ndarray:
        """``x̂_{k+1} = Γε_k + x_k + BTu_k + Tσ_k`` (4.11); returns ``x̂_{k+1}``."""
        x, eps, sigma = self._last
        self.x_hat = self.Gamma * eps + x + self.T * (self.B @ np.asarray(u, float)) + self.T * sigma
        return self.x_hat


# --------------------------------------------------------------------------- config

LEGACY_KEYS = {"period": "T", "gamma": "Gamma"}
LEGACY_WHY = {"period": "EAMPC's sampling period is T; `period` is δ in nmpc",
              "gamma": "the estimator gain is Γ; γ_j are the bounds (4.20)"}


def migrate_legacy(cfg: dict) -> dict:
    """A stored (older) EAMPC controller dict in today's keys: ``period`` → ``T``,
    ``gamma`` → ``Gamma``, ``tightening: uniform|per_step`` → ``example`` + ``node_sets``
    (what those runs computed), ``explicit.cache_dir`` dropped."""
    cfg = dict(cfg)
    for old, new in LEGACY_KEYS.items():
        if old in cfg:
            cfg[new] = cfg.pop(old)
    if cfg.get("tightening") in ("uniform", "per_step"):
        cfg["node_sets"], cfg["tightening"] = cfg["tightening"], "example"
    if isinstance(cfg.get("explicit"), dict):
        cfg["explicit"] = {k: v for k, v in cfg["explicit"].items() if k != "cache_dir"}
    return cfg



class ExplicitConfig(Strict):
    """The offline explicit solution: parameter box, limits, cache (location: $RAMPC_CACHE_DIR)."""

    @model_validator(mode="before")
    @classmethod
    def _no_cache_dir(cls, data):
        if isinstance(data, dict) and "cache_dir" in data:
            raise ValueError("[cache_dir] a scenario cannot choose where rampc writes: set the "
                             "environment variable RAMPC_CACHE_DIR instead (default ~/.cache/rampc)")
        return data

    x_box: BoxSpec | None = Field(default=None, description="box of x_k in θ (default: the plant's X)")
    sigma_box: BoxSpec | None = Field(
        default=None, description="box of σ_k in θ, unit of ẋ (default: ±f_max in every component)")
    max_regions: PositiveInt = Field(default=5000, description="stop exploring after this many regions")
    time_limit: PositiveFloat = Field(default=60.0, description="stop exploring after this wall time, s")
    samples: PositiveInt = Field(default=20000, description="Monte Carlo points for the gap check and the feasible-share estimate")
    cache: bool = Field(default=True, description="reuse/store the partition on disk, keyed by a hash of the problem")
    separable: bool = Field(default=True, description="detect independent blocks from the matrices (cost, dynamics, constraints) and build one small partition per block")
    grow: bool = Field(default=False, description="outside the known regions: solve online, add that θ's critical region to the partition and the disk cache (partial enumeration)")


class EampcConfig(HorizonPeriod, DelayCompensation):
    """Explicit adaptive MPC (Ch. 4): discrete estimator + mp-QP partition, online-QP fallback."""

    type: Literal["eampc"] = "eampc"
    theory: ClassVar[Theory] = EAMPC  # rampc_cli.guarantees.eampc: its check and monitors
    needs: ClassVar[frozenset[C]] = frozenset({C.CONTROL_AFFINE, C.L_X})
    waivers: ClassVar[dict] = {C.L_X: "l_x"}  # a given l_x stands in for the plant's
    symbols: ClassVar[tuple[str, str]] = ("T", "N·T")
    period_key: ClassVar[str] = "T"
    horizon: PositiveFloat = Field(description="prediction horizon N·T in s (§4.7: 4 × 0.05 = 0.2)")
    T: PositiveFloat = Field(description="sampling period T in s (§4.7: 0.05)")
    Gamma: float = Field(gt=0.0, lt=1.0, description="estimator gain Γ ∈ (0, 1) of (4.11) (§4.7: 0.04)")
    cost: QuadraticCostConfig = Field(description="stage and terminal weights Q, R, P of (4.9) (references must be 0)")
    stage_cost: Literal["sum", "riemann"] = Field(
        default="sum", description="sum: J = Σ ℓ + V_f as (4.9); riemann: J = Σ T·ℓ + V_f ≈ ∫ℓ dt + V_f")
    l_x: PositiveFloat | None = Field(default=None, description="Lipschitz constant of f (4.6) in `norm` (default: the plant's constants.l_x)")
    f_max: PositiveFloat | None = Field(default=None, description="bound on ‖f(x)‖ over X (4.7) (default l_x · max_X ‖x‖)")
    norm: Literal["inf", "2"] = Field(default="inf", description="norm of the balls B(ε) and of the bounds (§4.7 uses inf)")
    tightening: Literal["theory", "example", "none"] = Field(
        default="theory", description="theory: ε_i of (4.21) as printed (guaranteed); example: §4.7's numbers, without the margin Tφ(T) (heuristic); none: X")
    node_sets: Literal["uniform", "per_step"] = Field(
        default="uniform", description="uniform: X̄_N at every node (§4.7); per_step: X̄_i at node i")
    terminal_set: Union[Literal["tightened", "certified", "X", "none"], BoxSpec] = Field(
        default="tightened", description="X_f at node N: tightened (X̄_N); certified (the largest "
        "s·X̄_N, s ≤ 1, on which (4.23) is certified for h = sat_U(−B⁺(x/T + f(x))): "
        "guarantees/eampc_terminal.py); X; none; or a box")
    state_constraints: bool = Field(default=True, description="impose x̄^i ∈ X̄_i at nodes 1..N")
    input_constraints: bool = Field(default=True, description="impose ū^i ∈ U")
    solver: Literal["explicit", "online", "auto"] = Field(
        default="auto", description="explicit: partition only; online: DAQP every step; auto: explicit, DAQP outside the partition")
    explicit: ExplicitConfig = Field(default_factory=ExplicitConfig, description="offline partition options")

    @model_validator(mode="before")
    @classmethod
    def _renamed_keys(cls, data):
        if isinstance(data, dict):
            for old, new in LEGACY_KEYS.items():
                if old in data:
                    raise ValueError(f"[{old}] renamed: write `{new}:` ({LEGACY_WHY[old]})")
            if data.get("tightening") in ("uniform", "per_step"):
                raise ValueError(f"[tightening] `{data['tightening']}` moved to `node_sets:`; "
                                 "tightening is now theory (4.21, default) | example (§4.7) | none")
        return data

    def size_problems(self, n: int, m: int) -> list[str]:
        problems = super().size_problems(n, m)  # cost, terminal_set, explicit.x_box/sigma_box
        # the mp-QP: N inputs, the state and input rows at every node
        problems += problem_size_problems("horizon", self.N * m, 2 * self.N * (n + m) + n,
                                          "shorten the horizon or lengthen the period T")
        for name, ref in (("x_ref", self.cost.x_ref), ("u_ref", self.cost.u_ref)):
            if ref is not None and any(v != 0 for v in ref):
                problems.append(f"[cost.{name}] EAMPC regulates to the origin: leave it out")
        if self.cost.P == "riccati":
            problems.append("[cost.P] EAMPC needs P given (or 'none'), not 'riccati'")
        return problems

    def imposed_sets(self, plant: Plant, tight: Tightening):
        """The state bounds the FHOCP imposes at nodes 1..N (:func:`node_bounds`)."""
        return node_bounds(self, plant.X, tight, plant)

    def weights(self, n: int, m: int):
        """``Q, R, P`` of (4.9) as matrices."""
        return _weights(self, n, m)

    def plant_problems(self, plant_cfg) -> list[str]:
        """``terminal_set: certified`` must find its box (a validation error otherwise)."""
        problems = super().plant_problems(plant_cfg)
        if problems or self.terminal_set != "certified":
            return problems
        from rampc_cli.guarantees.eampc import eampc_constants

        plant = plant_cfg.build()
        try:
            k = eampc_constants(self, plant)
            tight = Tightening(float(k["l_x"]), float(k["f_max"]), float(k["bu_max"]), self.T,
                               self.Gamma, self.N, self.tightening)
            node_bounds(self, plant.X, tight, plant)
        except (ValueError, TypeError) as exc:
            return [f"[terminal_set] {exc}"]
        return []

    def build(self, plant: Plant) -> EampcController:
        return self.compensated(EampcController(self, plant), plant)


# --------------------------------------------------------------------------- Problem 3


def _weights(cfg: EampcConfig, n: int, m: int):
    Q, R = cfg.cost.matrices(n, m)
    P = cfg.cost.P
    if P == "none":
        Pm = np.zeros((n, n))
    else:
        Pm = np.diag(P) if not isinstance(P[0], list) else np.asarray(P, float)
    return Q, R, Pm


def node_bounds(cfg: EampcConfig, X: Box, tight: Tightening, plant: Plant | None = None):
    """State bounds at nodes 1..N, (N, n) each; raises if a tightened set is empty (or, for
    ``terminal_set: certified``, needing ``plant``, if no certified terminal box exists)."""
    N, n = cfg.N, X.dim
    lo = np.full((N, n), -np.inf)
    hi = np.full((N, n), np.inf)
    eps = tight.eps
    if cfg.state_constraints:
        for i in range(1, N + 1):
            e = eps[N] if cfg.node_sets == "uniform" else eps[i]
            lo[i - 1], hi[i - 1] = X.lower + e, X.upper - e
    if cfg.terminal_set == "tightened":
        flo, fhi = X.lower + eps[N], X.upper - eps[N]
    elif cfg.terminal_set == "certified":
        flo, fhi = _certified_box(cfg, X, tight, plant)
    elif cfg.terminal_set == "X":
        flo, fhi = X.lower, X.upper
    elif cfg.terminal_set == "none":
        flo, fhi = np.full(n, -np.inf), np.full(n, np.inf)
    else:
        flo, fhi = np.asarray(cfg.terminal_set.lower, float), np.asarray(cfg.terminal_set.upper, float)
    lo[-1], hi[-1] = np.maximum(lo[-1], flo), np.minimum(hi[-1], fhi)
    bad = np.flatnonzero(np.any(lo > hi, axis=1))
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(f"the tightened state set at node {i} is empty (ε = {eps}; X = "
                         f"[{X.lower.tolist()}, {X.upper.tolist()}]): reduce T, l_x, f_max or N, "
                         "or choose tightening: none (no guarantee)")
    return lo, hi


def _certified_box(cfg, X, tight, plant):
    from rampc_cli.guarantees.eampc_terminal import certified_terminal_box

    if plant is None:
        raise ValueError("terminal_set: certified needs the plant")
    N, T = cfg.N, cfg.T
    lo, hi = X.lower + tight.eps[N], X.upper - tight.eps[N]  # X̄_N
    got = certified_terminal_box(plant, T, lo, hi, float(tight.gammas[N - 1]), T * tight.phi(N * T))
    if got is None:
        raise ValueError(f"terminal_set: certified: no box s·X̄_N (s ∈ (0, 1]) satisfies (4.23) with "
                         f"γ_{{N−1}} = {tight.gammas[N - 1]:.4g}, Tφ(NT) = {T * tight.phi(N * T):.4g}: "
                         "shorten T or N, or choose another terminal_set (no guarantee)")
    return got[0], got[1]


def problem3(cfg: EampcConfig, plant: Plant, Bu: np.ndarray, tight: Tightening,
             theta_lo, theta_hi) -> tuple[ParametricQP, dict]:
    """Condense Problem 3 into the mp-QP of :mod:`rampc_cli.solvers.explicit.mpqp` in ``θ = (x_k, σ_k)``."""
    n, m, N, T = plant.n, plant.m, cfg.N, cfg.T
    d, nu = 2 * n, N * m
    Q, R, P = _weights(cfg, n, m)
    w = 1.0 if cfg.stage_cost == "sum" else T
    # nodes 0..N: x̄^i = x + iTσ + Σ_{j<i} BT u_j
    Sx = np.zeros(((N + 1) * n, d))
    Su = np.zeros(((N + 1) * n, nu))
    for i in range(N + 1):
        Sx[i * n:(i + 1) * n, :n] = np.eye(n)
        Sx[i * n:(i + 1) * n, n:] = i * T * np.eye(n)
        for j in range(i):
            Su[i * n:(i + 1) * n, j * m:(j + 1) * m] = T * Bu
    Qb = np.zeros(((N + 1) * n, (N + 1) * n))
    for i in range(N):
        Qb[i * n:(i + 1) * n, i * n:(i + 1) * n] = w * Q
    Qb[N * n:, N * n:] = P
    Rb = np.kron(np.eye(N), w * R)
    H = 2 * (Su.T @ Qb @ Su + Rb)
    F = 2 * Su.T @ Qb @ Sx
    Y = 2 * Sx.T @ Qb @ Sx
    lo, hi = node_bounds(cfg, plant.X, tight, plant)
    lo, hi = lo.reshape(-1), hi.reshape(-1)
    rows = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
    C, S = Su[n:][rows], Sx[n:][rows]
    if cfg.input_constraints:
        lb, ub = np.tile(plant.U.lower, N), np.tile(plant.U.upper, N)
    else:
        lb, ub = np.full(nu, -np.inf), np.full(nu, np.inf)
    qp = ParametricQP(H, F, Y, lb, ub, C, S, lo[rows], hi[rows], theta_lo, theta_hi, n_out=m)
    return qp, {"Sx": Sx, "Su": Su, "node_lo": lo.reshape(N, n), "node_hi": hi.reshape(N, n)}


# --------------------------------------------------------------------------- controller


class EampcController:
    """Explicit adaptive MPC (a Controller, rampc_cli.interfaces): estimator (4.11), explicit law or online QP every T."""

    def __init__(self, cfg: EampcConfig, plant: Plant):
        drift = getattr(plant, "drift", None)
        Bu = getattr(plant, "input_matrix", None)
        if drift is None or Bu is None:
            raise ValueError(f"EAMPC needs a control-affine plant ẋ = f(x) + B u with constant B; "
                             f"plant '{plant.name}' does not expose `drift` and `input_matrix`")
        self.cfg, self.plant = cfg, plant
        self.n, self.m, self.N, self.T = plant.n, plant.m, cfg.N, cfg.T
        self.Bu = np.asarray(Bu, float)
        if hasattr(plant, "drift_numpy"):
            self._drift = plant.drift_numpy
        else:
            self._drift = lambda x: np.asarray(drift(x), float).reshape(-1)
        l_x = cfg.l_x if cfg.l_x is not None else plant.constants.get("l_x")
        if l_x is None:
            raise ValueError(f"[controller.l_x] plant '{plant.name}' has no constants.l_x: give l_x")
        X, U = plant.X, plant.U
        f_max = cfg.f_max if cfg.f_max is not None else l_x * max_norm_over_box(np.eye(self.n), X.lower, X.upper, cfg.norm)
        bu_max = max_norm_over_box(self.Bu, U.lower, U.upper, cfg.norm)
        self.tight = Tightening(float(l_x), float(f_max), bu_max, self.T, cfg.Gamma, self.N,
                                cfg.tightening)
        ex = cfg.explicit
        xb = ex.x_box or Box(X.lower, X.upper)
        sb = ex.sigma_box
        s_lo = np.asarray(sb.lower, float) if sb else np.full(self.n, -f_max)
        s_hi = np.asarray(sb.upper, float) if sb else np.full(self.n, f_max)
        theta_lo = np.concatenate([np.asarray(xb.lower, float), s_lo])
        theta_hi = np.concatenate([np.asarray(xb.upper, float), s_hi])
        self.qp, self.cond = problem3(cfg, plant, self.Bu, self.tight, theta_lo, theta_hi)
        self.online = OnlineQP(self.qp)
        self.estimator = DiscreteAdaptiveEstimator(self._drift, self.Bu, self.T, cfg.Gamma)
        self.B_pinv = np.linalg.pinv(self.Bu)
        self._t_grid = np.arange(self.N + 1) * self.T
        self.partition: Partition | None = None
        self.build_events: list[tuple[str, str]] = []
        self.law_summary: dict | None = None  # /controller/explicit_law, set with the partition
        eps = self.tight.eps if cfg.tightening != "none" else self.tight.eps_of("theory")
        eps_txt = (", ".join(f"{e:.4g}" for e in eps) if len(eps) <= 11 else
                   ", ".join(f"{e:.4g}" for e in eps[:3]) + f", …, ε_{self.N}={eps[-1]:.4g}")
        if cfg.tightening == "none":
            eps_txt += " (what (4.21) would give; not applied)"
        self.build_events.append(("info", (
            f"EAMPC: N={self.N}, T={self.T:g}, Γ={cfg.Gamma:g}, l_x={l_x:g}, f_max={f_max:g}, "
            f"max‖Bu‖={bu_max:g} ({cfg.norm}-norm); Tφ(T)={self.T * self.tight.phi(self.T):.4g}, "
            f"Λ={self.tight.Lambda:.4g}; ε_i = [{eps_txt}]; tightening={cfg.tightening} "
            f"({'(4.21) as printed: guaranteed if the constants hold' if self.tight.guaranteed else 'heuristic: no inter-sample guarantee'}), "
            f"node_sets={cfg.node_sets}")))
        if cfg.solver == "explicit":
            self._build_partition()
        elif cfg.solver == "auto":
            try:
                self._build_partition()
            except Exception as exc:  # noqa: BLE001 - auto degrades to the online QP, and says so
                self.partition = None
                self.build_events.append(("warning", f"explicit partition could not be built "
                                          f"({type(exc).__name__}: {exc}); solving online (DAQP)"))
        self.reset()

    def _build_partition(self):
        ex = self.cfg.explicit
        settings = BuildSettings(max_regions=ex.max_regions, time_limit=ex.time_limit,
                                 samples=ex.samples)
        part = build_explicit(self.qp, settings, separable=ex.separable, use_cache=ex.cache)
        self.partition = part
        if isinstance(part, BlockPartition):
            self._block_online = [OnlineQP(b.qp) for b in part.blocks]
        if part.info.get("cache_warning"):
            self.build_events.append(("warning", part.info["cache_warning"]))
        self.build_events.append(self._complexity_event())

    def complexity(self) -> dict:
        """What the explicit law costs and covers (the start-up event, ``figure partition``)."""
        part, i = self.partition, self.partition.info
        blocks = i.get("blocks") or []
        return {"n_regions": part.n_regions, "product_regions": i.get("product_regions", part.n_regions),
                "blocks": blocks, "free_parameters": i.get("free_parameters", []),
                "coverage": i["coverage"], "feasible_share": i["feasible_share"],
                "feasible_share_stderr": i["feasible_share_stderr"], "samples": i["samples"],
                "complete": i["complete"], "reason": i.get("reason"),
                "worst_case_ops": part.worst_case_ops(), "offline_time_s": i["offline_time_s"],
                "source": i.get("source"), "load_time_s": i.get("load_time_s"),
                "kernel": part.kernel}

    def _complexity_event(self) -> tuple[str, str]:
        c = self.complexity()
        per = ", ".join(f"{b['n_regions']}" + (f" (θ{b['theta']})" if len(c["blocks"]) > 1 else "")
                        for b in c["blocks"])
        lay = (f"{len(c['blocks'])} independent blocks, regions {per}"
               f" (product {c['product_regions']})" if len(c["blocks"]) > 1 else f"{c['n_regions']} regions")
        if c["free_parameters"]:
            lay += f"; θ{c['free_parameters']} do not enter the law"
        src = (f"loaded from cache in {(c['load_time_s'] or 0) * 1e3:.1f} ms (built in "
               f"{c['offline_time_s']:.2f} s)" if c["source"] == "cache"
               else f"built in {c['offline_time_s']:.2f} s")
        ops = c["worst_case_ops"]
        msg = (f"explicit partition: {lay}, {src}; feasible share of the parameter box "
               f"{c['feasible_share']:.3f} ± {c['feasible_share_stderr']:.3f} (Monte Carlo, "
               f"{c['samples']} samples), coverage of it {c['coverage']:.4f} (the law is defined on "
               f"{c['feasible_share'] * c['coverage']:.1%} of the box); worst case per "
               f"update {ops['multiply_adds']} multiply-adds + {ops['comparisons']} comparisons; "
               f"point location: {c['kernel']}")
        note = kernel_status.get("note") or ""
        if "refused" in note or "unusable" in note:
            msg += f" ({note})"
        # the same, in a line a user can act on (`rampc run` prints it; the event is for -v)
        if len(c["blocks"]) > 1:
            counts = [b["n_regions"] for b in c["blocks"]]
            short = f"{len(counts)} blocks, {sum(counts)} regions ({' + '.join(map(str, counts))})"
        else:
            short = f"{c['n_regions']} regions"
        short = f"explicit law: {short}, {'from the cache' if c['source'] == 'cache' else 'built now'}"
        self.law_summary = {"summary": "", "n_regions": int(c["n_regions"]),
                            "blocks": [int(b["n_regions"]) for b in c["blocks"]],
                            "source": c["source"] or "built", "coverage": float(c["coverage"]),
                            "complete": bool(c["complete"]), "reason": c["reason"] or ""}
        if c["complete"]:
            self.law_summary["summary"] = f"{short}, complete: it covers every feasible (x, σ)"
            return "info", msg + "; complete"
        if self.cfg.explicit.grow:
            self.law_summary["summary"] = (f"{short}, partial ({c['reason']}): grown online where "
                                           "the system goes")
            return "info", (f"{msg}; partial ({c['reason']}): grown online where the system goes "
                            "(explicit.grow), DAQP at new parameters")
        fb = ("the online DAQP QP is used where no region holds θ" if self.cfg.solver == "auto"
              else "outside it the shifted previous plan is applied")
        advice = "raise controller.explicit.max_regions/time_limit, or set explicit.grow: true"
        self.law_summary["summary"] = (f"{short}, incomplete ({c['reason']}): it covers "
                                       f"{c['coverage']:.0%} of the feasible (x, σ): {fb}; {advice} "
                                       "(details: -v)")
        return "warning", f"{msg}; INCOMPLETE ({c['reason']}): {fb}; {advice}"

    def _grow(self, theta):
        """θ is in no known region: solve online, add the critical region(s) found (per block
        for a separable law). Returns ``(U, online result or None, grown)``."""
        part = self.partition
        if isinstance(part, BlockPartition):
            U = np.empty(self.qp.nu)
            grown, iters, dt = False, 0, 0.0
            for j, (blk, sub) in enumerate(zip(part.blocks, part.parts)):
                th = theta[blk.p]
                r, Ub = sub.evaluate(th)
                if r < 0:
                    new, res = grow(sub, blk.qp, th, self._block_online[j])
                    if res is None:
                        return None, None, False
                    iters, dt = iters + res.iterations, dt + res.solve_time
                    grown |= new is not sub
                    part.replace_part(j, new)
                    Ub = res.z
                U[blk.u] = Ub
            info = part.info
            info["n_regions"] = part.n_regions
            for b, sub in zip(info.get("blocks", []), part.parts):
                b["n_regions"] = sub.n_regions
            from rampc_cli.solvers.explicit.mpqp import OnlineResult

            return U, OnlineResult(z=U, success=True, status="optimal", iterations=iters, solve_time=dt,
                                   lam=np.zeros(0)), grown
        new, res = grow(part, self.qp, theta, self.online)
        grown = new is not part
        self.partition = new
        return (res.z if res is not None else None), res, grown

    def reset(self, seed: int | None = None) -> None:
        self.estimator.reset()
        self._plan = None  # (k, U (N, m))
        self._k = 0
        self._last_path = None
        self._switches = 0

    def _fallback(self, y, sigma):
        if self._plan is not None:
            k0, Up = self._plan
            shift = self._k - k0
            if shift < self.N:
                U = np.vstack([Up[shift:], np.repeat(Up[-1:], shift, 0)])
                return U, SolvePath.SHIFTED_FALLBACK
        h = -self.B_pinv @ (y / self.T + self._drift(y))
        return np.tile(h, (self.N, 1)), SolvePath.TERMINAL_LAW

    def step(self, t: float, y: np.ndarray) -> Command:
        y = np.asarray(y, float)
        sigma, eps = self.estimator.measure(y)
        theta = np.concatenate([y, sigma])
        events = list(self.build_events) if self._k == 0 else []
        region, res, status, success, iters = -1, None, "optimal", True, 0
        path, source = None, "none"
        t0 = time.perf_counter()
        if self.partition is not None and self.cfg.solver in ("explicit", "auto"):
            region, U = self.partition.evaluate(theta)
            if region >= 0:
                path, source = SolvePath.EXPLICIT, "known"
        solve_time = time.perf_counter() - t0
        if path is None and self.partition is not None and self.cfg.explicit.grow:
            t1 = time.perf_counter()
            Ug, res, grown = self._grow(theta)
            solve_time += time.perf_counter() - t1
            status = res.status if res is not None else "infeasible"
            success = res is not None
            if res is not None:
                iters = res.iterations
                U, path, source = Ug, SolvePath.ONLINE, ("grown" if grown else "none")
        elif path is None and self.cfg.solver in ("online", "auto"):
            res = self.online.solve(theta)
            solve_time += res.solve_time
            status, success, iters = res.status, res.success, res.iterations
            if res.success:
                U, path = res.z, SolvePath.ONLINE
        elif path is None:
            status, success = "outside_partition", False
        if path is None:
            U, path = self._fallback(y, sigma)
            U = U.reshape(-1)
            events.append(("warning", f"t={t:.3f}s: no solution at θ ({status}); applying {path}"))
        else:
            self._plan = (self._k, U.reshape(self.N, self.m).copy())
        if path != self._last_path and self._k > 0 and path in (SolvePath.EXPLICIT, SolvePath.ONLINE):
            self._switches += 1
            if self._switches <= MAX_SWITCH_EVENTS:
                why = " (θ outside the explored regions)" if path is SolvePath.ONLINE else ""
                more = ("; further path changes are not logged as events"
                        if self._switches == MAX_SWITCH_EVENTS else "")
                events.append(("info", f"t={t:.3f}s: solve path {self._last_path} → {path}{why}{more}"))
        self._last_path = path
        U = np.asarray(U, float).reshape(-1)
        u = self.plant.U.clip(U[:self.m])
        x_hat = self.estimator.apply(u)
        self._k += 1
        Useq = U.reshape(self.N, self.m)
        x_pred = (self.cond["Sx"] @ theta + self.cond["Su"] @ U).reshape(self.N + 1, self.n)
        info = {
            "/estimator/sigma": {"sigma": sigma.tolist()},
            "/estimator/epsilon": {"epsilon": eps.tolist()},
            "/estimator/x_hat": {"x_hat": x_hat.tolist()},
            "/controller/region": {"region": int(region)},
            "/controller/cost": {"cost": self.qp.cost(theta, U)},
            "/controller/solve_time": {"solve_time": solve_time},
            "/controller/status": {"status": status, "success": bool(success),
                                   "iterations": int(iters), "path": path, "region": source},
            "/controller/prediction": {"t": (t + self._t_grid).tolist(), "x": x_pred.tolist(),
                                       "u": Useq.tolist()},
        }
        if self._k == 1 and self.law_summary is not None:
            info["/controller/explicit_law"] = dict(self.law_summary)
        return Command(u=u, t_next=t + self.T, info=info, events=events)

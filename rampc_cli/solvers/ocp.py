"""The finite-horizon optimal control problem, stated once and transcribed twice.

Problem statement (the nominal problem every MPC in rampc re-solves; Yang 2021 §1.2.2
with the erratum ``uᵀRu``), at time ``t_k`` from the measured state ``x̄``:

    min_{u_0..u_{N-1}}  Σ_i ∫_{iδ}^{(i+1)δ} ℓ(x(s), u_i) ds + V_f(x(T))
    s.t.   ẋ = f(x, u_i) + w_i  on [iδ, (i+1)δ)   (u and the offset w_i held constant)
           x(0) = x̄,  x(iδ) ∈ X_i (i = 1..N),  u_i ∈ U,  x(T) ∈ X_f,

with ``ℓ = (x−x_r)ᵀQ(x−x_r) + (u−u_r)ᵀR(u−u_r)``, ``V_f = (x−x_r)ᵀP(x−x_r)``, ``T = Nδ``.
The per-interval offsets ``w_i`` (zero for nominal MPC) and the per-node state bounds
``X_i`` are solve-time parameters so that adaptive controllers can feed their disturbance
estimate and tightened sets without rebuilding anything.

State constraints are imposed at the shooting nodes ``iδ`` only (not between them), and
never on the measured initial state (a noisy measurement outside ``X`` must not make the
problem infeasible).

Transcriptions (:mod:`rampc_cli.solvers.qp`, :mod:`rampc_cli.solvers.nlp`):

- linear plant → condensed QP with **exact** zero-order-hold discretisation of both the
  dynamics (matrix exponential) and the stage-cost integral (Van Loan), solved by DAQP;
- otherwise → multiple-shooting NLP with RK4 (dynamics and cost quadrature), IPOPT.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rampc_cli.config.lazy import lazy
from rampc_cli.interfaces import SolveResult  # noqa: F401 - the solvers' result record, re-exported
from rampc_cli.plants.base import Box, Plant

sla = lazy("scipy.linalg")  # on first use: loading a scenario (its config classes) needs none


@dataclass
class OcpSpec:
    """One finite-horizon problem as stated above: the plant, ``N`` held inputs of ``dt``
    seconds, the weights ``Q``, ``R``, ``P`` and the boxes ``X`` (nodes 1..N), ``U``, ``X_f``."""

    plant: Plant
    N: int
    dt: float
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray | None  # None: no terminal cost
    X: Box | None  # state box at nodes 1..N (None: unconstrained)
    U: Box | None
    Xf: Box | None  # terminal set, intersected with X at node N

    def node_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Default state bounds at nodes 1..N, shape (N, n) each (±inf where free)."""
        n = self.plant.n
        lo = np.full((self.N, n), -np.inf)
        hi = np.full((self.N, n), np.inf)
        if self.X is not None:
            lo[:] = self.X.lower
            hi[:] = self.X.upper
        if self.Xf is not None:
            lo[-1] = np.maximum(lo[-1], self.Xf.lower)
            hi[-1] = np.minimum(hi[-1], self.Xf.upper)
        return lo, hi


@dataclass
class ExactDiscretisation:
    """ZOH discretisation of ``ẋ = A x + B u + w`` and of the stage cost over one ``δ``.

    With ``z = [x_i; u_i; w_i]``: ``x_{i+1} = Ad x_i + Bd u_i + Ed w_i`` and

        ∫_0^δ ℓ ds = zᵀ M z − 2 x_rᵀ Q S z + δ x_rᵀ Q x_r + δ (u−u_r)ᵀ R (u−u_r)

    where ``M = ∫ e^{Fᵀs} CᵀQC e^{Fs} ds`` (Van Loan, 1978) and ``S = C ∫ e^{Fs} ds`` for the
    augmented generator ``F = [[A, B, I], [0, 0, 0], [0, 0, 0]]``, ``C = [I 0 0]``. Exact.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Ed: np.ndarray
    M: np.ndarray
    S: np.ndarray

    @classmethod
    def build(cls, A, B, Q, dt) -> ExactDiscretisation:
        n, m = B.shape
        nz = 2 * n + m
        F = np.zeros((nz, nz))
        F[:n, :n] = A
        F[:n, n:n + m] = B
        F[:n, n + m:] = np.eye(n)
        C = np.zeros((n, nz))
        C[:, :n] = np.eye(n)
        # Van Loan: expm([[-Fᵀ, CᵀQC], [0, F]] δ) = [[·, G12], [0, e^{Fδ}]], M = e^{Fδ}ᵀ G12
        G = np.zeros((2 * nz, 2 * nz))
        G[:nz, :nz] = -F.T
        G[:nz, nz:] = C.T @ Q @ C
        G[nz:, nz:] = F
        E = sla.expm(G * dt)
        Phi = E[nz:, nz:]
        M = Phi.T @ E[:nz, nz:]
        M = 0.5 * (M + M.T)
        H = np.zeros((2 * nz, 2 * nz))
        H[:nz, :nz] = F
        H[:nz, nz:] = np.eye(nz)
        S = C @ sla.expm(H * dt)[:nz, nz:]
        return cls(Phi[:n, :n], Phi[:n, n:n + m], Phi[:n, n + m:], M, S)

    def lqr_weights(self, R, dt):
        """Discrete weights ``(Qd, Rd, Nd)`` of the exact sampled cost with ``x_r = u_r = 0``."""
        n, m = self.Bd.shape
        Qd = self.M[:n, :n]
        Rd = self.M[n:n + m, n:n + m] + dt * R
        Nd = self.M[:n, n:n + m]
        return Qd, Rd, Nd


def riccati_terminal_weight(plant: Plant, Q, R, dt) -> np.ndarray:
    """Infinite-horizon cost-to-go of the exactly sampled problem (DARE with cross term)."""
    if not plant.is_linear:
        raise ValueError("a Riccati terminal weight needs a linear plant")
    d = ExactDiscretisation.build(plant.A, plant.B, Q, dt)
    Qd, Rd, Nd = d.lqr_weights(R, dt)
    return sla.solve_discrete_are(d.Ad, d.Bd, Qd, Rd, s=Nd)


def refuse_unsupported(solver: str, **given) -> None:
    """``ValueError`` naming each solve argument in ``given`` that is not None: the
    :class:`~rampc_cli.interfaces.Solver` arguments ``solver``'s problem has no place for."""
    bad = [name for name, value in given.items() if value is not None]
    if bad:
        raise ValueError(f"{solver} takes no {' or '.join(bad)}: its problem has no place for them")


def shifted_plan(u_seq: np.ndarray, shift: int) -> np.ndarray:
    """The previous plan advanced by ``shift`` intervals, the last input repeated."""
    if shift <= 0:
        return u_seq.copy()
    tail = np.repeat(u_seq[-1:], min(shift, len(u_seq)), axis=0)
    return np.vstack([u_seq[shift:], tail])[: len(u_seq)]

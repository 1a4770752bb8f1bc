"""Stage and terminal costs (docs/algorithms.md §5), shared by controllers and by the run metrics.

``quadratic``: ``ℓ(x, u) = (x−x_r)ᵀQ(x−x_r) + (u−u_r)ᵀR(u−u_r)``,
``V_f(x) = (x−x_r)ᵀP(x−x_r)`` (Yang 2021 §1.2.2, with the erratum ``uᵀRu``).
Weights are given as diagonals (a list of n numbers) or full matrices; ``P: riccati``
takes the infinite-horizon cost-to-go of the exactly sampled linear problem, which makes
the finite-horizon MPC equal to LQR where no constraint is active.
"""

from __future__ import annotations

from typing import Literal, Union

import numpy as np
from pydantic import Field

from rampc_cli.config.base import (
    Strict,
    Vector,
    VectorOrMatrix,
    as_matrix,
    check_len,
    weight_shape_problem,
)


class QuadraticCostConfig(Strict):
    """Quadratic tracking cost ℓ = ‖x−x_r‖²_Q + ‖u−u_r‖²_R, V_f = ‖x−x_r‖²_P."""

    type: Literal["quadratic"] = "quadratic"
    Q: VectorOrMatrix = Field(description="state weight: n diagonal entries or n×n matrix")
    R: VectorOrMatrix = Field(description="input weight: m diagonal entries or m×m matrix (positive definite)")
    P: Union[VectorOrMatrix, Literal["riccati", "none"]] = Field(
        default="none", description="terminal weight, 'riccati' (linear plants) or 'none'")
    x_ref: Vector | None = Field(default=None, description="state reference x_r (default 0)")
    u_ref: Vector | None = Field(default=None, description="input reference u_r (default 0)")

    def size_problems(self, n: int, m: int) -> list[str]:
        problems = []
        for name, dim in (("Q", n), ("R", m), ("P", n)):
            why = weight_shape_problem(getattr(self, name), dim)
            if why:
                problems.append(f"[{name}] {why}")
        check_len(problems, "x_ref", self.x_ref, n, "state")
        check_len(problems, "u_ref", self.u_ref, m, "input")
        return problems

    def plant_problems(self, plant) -> list[str]:
        return ["[P] 'riccati' needs a linear plant"] if self.P == "riccati" and not plant.linear else []

    def matrices(self, n: int, m: int):
        return as_matrix(self.Q, n), as_matrix(self.R, m)

    def references(self, n: int, m: int):
        xr = np.zeros(n) if self.x_ref is None else np.asarray(self.x_ref, float)
        ur = np.zeros(m) if self.u_ref is None else np.asarray(self.u_ref, float)
        return xr, ur

    def stage_numpy(self, x: np.ndarray, u: np.ndarray, plant=None) -> np.ndarray:
        """ℓ on a trajectory: ``x`` (k, n), ``u`` (k, m) → (k,)."""
        n, m = x.shape[1], u.shape[1]
        Q, R = self.matrices(n, m)
        xr, ur = self.references(n, m)
        dx, du = x - xr, u - ur
        return np.einsum("ki,ij,kj->k", dx, Q, dx) + np.einsum("ki,ij,kj->k", du, R, du)


# ---------------------------------------------------------------------------------------
# ``flow_norm``: the cost of the LAMPC crane experiment (Yang 2021 §3.5, docs/algorithms.md §5 crane).

class FlowNormCostConfig(Strict):
    """ℓ = ‖f(x, u)‖·(‖x‖ + ‖u‖ + 1), V_f = w‖x‖ (Yang 2021 §3.5: w = 5; Euclidean norms).

    ``ℓ`` needs the plant's nominal ``f``. A plant may name it in
    ``comparison_costs`` (the crane does): the run metrics then score every run on that plant
    with it (``total_cost.flow_norm``), whatever cost its controller minimises.
    """

    type: Literal["flow_norm"] = "flow_norm"
    terminal_weight: float = Field(default=5.0, ge=0, description="w in V_f = w‖x‖ (§3.5: 5)")

    def stage_numpy(self, x: np.ndarray, u: np.ndarray, plant=None) -> np.ndarray:
        """ℓ on a trajectory: ``x`` (k, n), ``u`` (k, m) → (k,) (exact norms)."""
        if plant is None:
            raise ValueError("the flow_norm cost needs the plant's f")
        x, u = np.atleast_2d(np.asarray(x, float)), np.atleast_2d(np.asarray(u, float))
        fx = np.asarray(plant.f.map(x.shape[0])(x.T, u.T), float).T
        return np.linalg.norm(fx, axis=1) * (np.linalg.norm(x, axis=1) + np.linalg.norm(u, axis=1) + 1.0)

    def terminal_numpy(self, x: np.ndarray) -> float:
        return float(self.terminal_weight * np.linalg.norm(x))

    # CasADi forms for controllers; ``norm`` is the (smooth) norm the controller chooses.
    def stage_casadi(self, x, u, fx, norm):
        return norm(fx) * (norm(x) + norm(u) + 1.0)

    def stage_over_flow_casadi(self, x, u, norm):
        """``ℓ/‖f‖ = ‖x‖ + ‖u‖ + 1`` in closed form (no 0/0 where ``f = 0``)."""
        return norm(x) + norm(u) + 1.0

    def terminal_casadi(self, x, norm):
        return self.terminal_weight * norm(x)


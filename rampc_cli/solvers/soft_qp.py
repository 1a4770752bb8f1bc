"""A DAQP QP with general rows that are hard or softened by an exact ℓ1 penalty.

    min_v ½vᵀHv + fᵀv   s.t.  v_lo ≤ v ≤ v_hi,   r_lo ≤ A v ≤ r_hi          (hard)

or, softened (``soft = ρ``), with one slack ``σ_r ≥ 0`` per row,

    min_{v,σ} ½vᵀHv + fᵀv + ρ1ᵀσ + ½ε‖σ‖²  s.t.  v_lo ≤ v ≤ v_hi,  A v − σ ≤ r_hi,  A v + σ ≥ r_lo.

The softened problem is a relaxation that agrees with the hard one at ``σ = 0``; for ``ρ``
above the hard problem's multipliers it returns the hard optimum whenever that exists
(exact penalty), else the least ρ-weighted violation. ``ε = 10⁻³`` keeps the Hessian
definite for DAQP, as in :mod:`rampc_cli.solvers.minmax`. Built once; each solve updates
``f`` and the bounds in DAQP's warm workspace.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import daqp
import numpy as np
import scipy.linalg as sla

from rampc_cli.interfaces import SolveStats
from rampc_cli.solvers.daqp_workspace import BIG, DAQP_STATUS


@dataclass(slots=True, kw_only=True, eq=False)
class SoftSolve(SolveStats):
    """One solve of :class:`SoftRowsQP`: ``z`` the decision ``v`` of the module docstring and
    ``slack`` its ``σ``, one per row (zeros when hard)."""

    z: np.ndarray
    slack: np.ndarray


class SoftRowsQP:
    def __init__(self, H: np.ndarray, A: np.ndarray, soft: float | None = None,
                 eps_slack: float = 1e-3, A_hard: np.ndarray | None = None):
        self.nv, self.L = H.shape[0], A.shape[0]
        self.soft = None if soft is None else float(soft)
        A_hard = np.zeros((0, self.nv)) if A_hard is None else np.atleast_2d(A_hard)
        self.Lh = A_hard.shape[0]
        if self.soft is None:
            self.H, self.A = H, np.vstack([A, A_hard])
        else:
            eye = np.eye(self.L)
            self.H = sla.block_diag(H, eps_slack * np.eye(self.L))
            self.A = np.vstack([np.hstack([A, -eye]), np.hstack([A, eye]),
                                np.hstack([A_hard, np.zeros((self.Lh, self.L))])])
        self.H = np.ascontiguousarray(0.5 * (self.H + self.H.T))
        self.A = np.ascontiguousarray(self.A)
        self._model = None

    def solve(self, f, v_lo, v_hi, r_lo, r_hi, h_lo=None, h_hi=None) -> SoftSolve:
        """``r_lo ≤ A v ≤ r_hi`` (soft or hard), ``h_lo ≤ A_hard v ≤ h_hi`` (always hard)."""
        clip = lambda b: np.clip(np.asarray(b, float), -BIG, BIG)  # noqa: E731
        v_lo, v_hi, r_lo, r_hi = clip(v_lo), clip(v_hi), clip(r_lo), clip(r_hi)
        h_lo = np.zeros(0) if h_lo is None else clip(h_lo)
        h_hi = np.zeros(0) if h_hi is None else clip(h_hi)
        f = np.asarray(f, float)
        if self.soft is None:
            bu = np.concatenate([v_hi, r_hi, h_hi])
            bl = np.concatenate([v_lo, r_lo, h_lo])
        else:
            L = self.L
            f = np.concatenate([f, np.full(L, self.soft)])
            bu = np.concatenate([v_hi, np.full(L, BIG), r_hi, np.full(L, BIG), h_hi])
            bl = np.concatenate([v_lo, np.zeros(L), np.full(L, -BIG), r_lo, h_lo])
        t0 = time.perf_counter()
        if self._model is None:
            model = daqp.Model()
            flag, _ = model.setup(self.H, f, self.A, bu, bl)
            if flag < 0:  # e.g. crossing bounds: nothing to solve, try a fresh setup next time
                v = np.zeros(self.nv)
                return SoftSolve(z=v, slack=np.zeros(self.L), success=False,
                                 status=DAQP_STATUS.get(int(flag), f"daqp_{flag}"), iterations=0,
                                 solve_time=time.perf_counter() - t0)
            self._model = model
        else:
            self._model.update(f=f, bupper=bu, blower=bl)
        x, _fval, flag, info = self._model.solve()
        dt = time.perf_counter() - t0
        x = np.asarray(x, float)
        slack = x[self.nv:] if self.soft is not None else np.zeros(self.L)
        return SoftSolve(z=x[:self.nv], slack=np.maximum(slack, 0.0), success=int(flag) > 0,
                         status=DAQP_STATUS.get(int(flag), f"daqp_{int(flag)}"),
                         iterations=int(info.get("iterations", 0)), solve_time=dt)

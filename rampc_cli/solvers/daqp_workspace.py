"""One warm DAQP workspace: the facts about calling DAQP, kept in one place.

Every QP in rampc that is re-solved with the same Hessian ``H`` (and usually the same
constraint matrix ``A``) — the condensed nominal QP (:mod:`~rampc_cli.solvers.qp`), the
scenario min-max QP (:mod:`~rampc_cli.solvers.minmax`), the online explicit-MPC fallback
(:mod:`~rampc_cli.solvers.explicit.mpqp`) — goes through :class:`DaqpWorkspace`:

- the first solve calls ``daqp.Model.setup`` (allocates the workspace and factors ``H``),
  every later one ``update`` (``f``, the bounds and, if given, ``A``) then ``solve``: DAQP
  starts from the previous active set (warm start), no allocation inside DAQP;
- DAQP's bound convention: ``blower ≤ [x; A x] ≤ bupper`` where the first ``len(b) − rows(A)``
  entries bound ``x`` itself ("simple bounds"); infinity is :data:`BIG` (``±1e30``);
- :data:`DAQP_STATUS` turns DAQP's exit flag into the status string rampc logs
  (``flag > 0`` is success).
"""

from __future__ import annotations

import daqp
import numpy as np

BIG = 1e30  # DAQP's infinity
DAQP_STATUS = {1: "optimal", 2: "soft_optimal", -1: "infeasible", -2: "cycling",
               -3: "unbounded", -4: "iteration_limit", -5: "nonconvex", -6: "initial_infeasible"}


def daqp_status(flag: int) -> str:
    """The logged status string of DAQP exit flag ``flag``."""
    return DAQP_STATUS.get(int(flag), f"daqp_{int(flag)}")


class DaqpWorkspace:
    """``min ½ xᵀHx + fᵀx  s.t.  blower ≤ [x_simple; A x] ≤ bupper``, ``H`` fixed, kept warm.

    ``solve(f, bupper, blower, A=None)`` returns ``(x, flag, iterations)``; pass ``A`` only
    when it changed since the last solve (the min-max QP's cut rows do).
    """

    def __init__(self, H: np.ndarray, A: np.ndarray):
        self.H = np.ascontiguousarray(H, float)
        self.A = A
        self.model: daqp.Model | None = None  # after the first solve: the warm model itself

    def solve(self, f, bupper, blower, A=None) -> tuple[np.ndarray, int, int]:
        if A is not None:
            self.A = A
        if self.model is None:
            self.model = daqp.Model()
            self.model.setup(self.H, f, self.A, bupper, blower)
        else:
            self.model.update(f=f, A=A, bupper=bupper, blower=blower)
        x, _fval, flag, info = self.model.solve()
        return x, flag, info["iterations"]

    def reset(self) -> None:
        """Forget the workspace (the next solve sets DAQP up cold)."""
        self.model = None

"""Multi-stage (scenario-tree) MPC with robust horizon 1 on a nonlinear plant (Lucia et al. 2013).

The nonlinear twin of :mod:`rampc_cli.solvers.multistage_qp`: branch ``j`` sees the constant
offset ``d_j`` over the whole horizon (``ẋ = f(x, u) + d_j``, RK4) and has its own inputs
``u^j_0..u^j_{N−1}``; non-anticipativity makes the first input common. The expected cost
(equal weights ``1/J``, as do-mpc's default) is minimised subject to every branch's node
constraints, hard or softened (exact ℓ1): one NLP
(:class:`~rampc_cli.solvers.scenario_nlp.ScenarioNLP`, ``recourse=True``,
``objective="mean"``), IPOPT. Robust for the branch disturbances only, at the nodes, up to
the RK4 error; IPOPT returns a local optimum.
"""

from __future__ import annotations

import numpy as np

from rampc_cli.interfaces import SolvePath, SolveResult
from rampc_cli.solvers.ocp import OcpSpec, refuse_unsupported
from rampc_cli.solvers.scenario_nlp import ScenarioNLP


class MultistageNLP:
    path = SolvePath.NLP

    def __init__(self, spec: OcpSpec, branches: np.ndarray, soft: float | None = None,
                 substeps: int = 4):
        self.spec, self.n, self.m, self.N = spec, spec.plant.n, spec.plant.m, spec.N
        self.branches = np.atleast_2d(np.asarray(branches, float))
        self.J = len(self.branches)
        self.nlp = ScenarioNLP(spec, self.J, objective="mean", recourse=True, constrain="all",
                               soft=soft, substeps=substeps)
        self.W = np.repeat(self.branches[:, None, :], self.N, 1)  # (J, N, n)
        self.centre = int(np.argmin(np.linalg.norm(self.branches, axis=1)))
        self.last: dict = {}

    def reset(self) -> None:
        self.nlp.reset()

    def solve(self, x, *, x_ref=None, u_ref=None, w=None, x_bounds=None, warm=None) -> SolveResult:
        """The tree NLP from the measured ``x`` (node bounds ``x_bounds``, else X): ``u_seq``,
        ``x_pred`` of the centre branch, the expected cost (``last``: every branch). The
        branches are its offsets: ``w`` is refused; ``warm`` is ignored (each branch starts
        from its own last solution)."""
        refuse_unsupported("the multi-stage NLP", w=w)
        n, m = self.n, self.m
        x = np.asarray(x, float).reshape(n)
        xr = np.zeros(n) if x_ref is None else np.asarray(x_ref, float)
        ur = np.zeros(m) if u_ref is None else np.asarray(u_ref, float)
        r = self.nlp.solve(x, self.W, xr, ur, self.nlp.guess(x), x_bounds)
        Us = self.nlp.inputs(r.z)
        preds = [self.nlp.states(r.z, j) for j in range(self.J)]
        costs = self.nlp.scenario_costs(r.z, x, self.W, xr, ur)
        slack = self.nlp.largest_slack(r.z) if r.success else 0.0
        self.last = {"u_branches": list(Us), "x_branches": preds, "costs": costs.tolist(), "slack": slack}
        c = self.centre
        return SolveResult(u_seq=Us[c], x_pred=preds[c], cost=float(costs.mean()), success=r.success,
                           status=r.status, iterations=r.iterations, solve_time=r.solve_time,
                           path=self.path, extra={"slack": slack})

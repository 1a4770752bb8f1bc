"""Controller ``multistage``: scenario-tree MPC, robust horizon 1 (Lucia et al. 2013; do-mpc).

Branches (``branches: vertices``, the default): the centre of Ω = B(θ) and the ``2ⁿ``
vertices of its bounding box ``[−θ, θ]ⁿ`` (θ from the ``uncertainty`` constants, (2.6)), or
an explicit list of offset vectors. Each branch keeps its disturbance constant over the
horizon; the first input is shared (non-anticipativity); the expected cost (equal weights)
is minimised subject to every branch's node constraints, hard or softened (exact ℓ1).
One QP per update on a linear plant (:mod:`rampc_cli.solvers.multistage_qp`, DAQP), one
NLP otherwise or with ``solver: nlp`` (:mod:`rampc_cli.solvers.multistage_nlp`, RK4, IPOPT).

Logged like ``nmpc``: ``/controller/cost`` (expected cost), ``/controller/solve_time``,
``/controller/status`` (``path``: ``qp`` | ``nlp``; ``soft`` with ``relaxed: true`` and the ``slack``
when a slack is positive; ``shifted_fallback`` after a failed solve), ``/controller/prediction``
(the centre branch); ``/controller/multistage`` ``{x_branches, slack}`` every update.
"""

from __future__ import annotations

import itertools
import math
from typing import ClassVar, Literal, Union

import numpy as np
from pydantic import Field, PositiveFloat

from rampc_cli.config.base import Matrix
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.controllers.ampc import UncertaintyConfig
from rampc_cli.controllers.nmpc import MpcConfigBase, NmpcController
from rampc_cli.controllers.uncertainty import Bounds
from rampc_cli.guarantees.check import Theory
from rampc_cli.guarantees.multistage import MULTISTAGE
from rampc_cli.interfaces import Command, SolvePath
from rampc_cli.plants.base import Plant


class MultistageConfig(MpcConfigBase):
    """Multi-stage MPC, robust horizon 1: branches at Ω's box vertices and centre (QP or NLP)."""

    type: Literal["multistage"] = "multistage"
    theory: ClassVar[Theory] = MULTISTAGE  # rampc_cli.guarantees.multistage: its check and monitors
    needs: ClassVar[frozenset[C]] = frozenset({C.L_X})  # solver qp: LINEAR (MpcConfigBase)
    uncertainty: UncertaintyConfig = Field(description="constants of Assumption 1 for Δ: Ω = B(θ), (2.6)")
    branches: Union[Literal["vertices"], Matrix] = Field(
        default="vertices", description="'vertices': centre + the 2ⁿ vertices of [−θ, θ]ⁿ ⊇ Ω; "
        "or a list of constant disturbance offsets (one n-vector per branch)")
    constraints: Literal["hard", "soft"] = Field(
        default="soft", description="node constraints of every branch: hard, or exact ℓ1 penalty")
    soft_penalty: PositiveFloat = Field(default=1e3, description="ρ per unit slack (constraints: soft)")


    def problem_size(self, n: int, m: int) -> tuple[int, int]:
        """One prediction per branch (``2ⁿ + 1`` at the vertices and the centre): the
        variables of every branch × the constraints of one (a branch's rows touch only its
        own prediction, so the constraint matrix is that many blocks)."""
        branches = len(self.branches) if isinstance(self.branches, list) else 2 ** n + 1
        v, c = super().problem_size(n, m)
        return branches * v, c

    def size_problems(self, n: int, m: int) -> list[str]:
        held = super().size_problems(n, m)
        if held:
            return held
        if isinstance(self.branches, list):
            bad = [i for i, r in enumerate(self.branches) if len(r) != n]
            if bad:
                return [f"[branches] every branch needs {n} entries (branch {bad[0]} has "
                        f"{len(self.branches[bad[0]])})"]
        return []

    def branch_offsets(self, plant: Plant) -> np.ndarray:
        if isinstance(self.branches, list):
            return np.asarray(self.branches, float)
        theta = Bounds.compute(self.uncertainty.constants(), self.uncertainty.plant_constants(plant),
                               math.nan, math.nan).theta
        verts = np.array(list(itertools.product((-theta, theta), repeat=plant.n)), float)
        return np.vstack([np.zeros(plant.n), verts])

    def build_solver(self, plant: Plant, spec=None):
        spec = spec or self.ocp_spec(plant)
        soft = self.soft_penalty if self.constraints == "soft" else None
        if self.uses_qp(plant.is_linear):
            from rampc_cli.solvers.multistage_qp import MultistageQP

            if not plant.is_linear:
                raise ValueError(f"[solver] multistage: the QP path needs a linear plant ('{plant.name}' is not)")
            return MultistageQP(spec, self.branch_offsets(plant), soft)
        from rampc_cli.solvers.multistage_nlp import MultistageNLP

        return MultistageNLP(spec, self.branch_offsets(plant), soft, self.substeps)

    def build(self, plant: Plant) -> MultistageController:
        return self.compensated(MultistageController(self, plant), plant)


class MultistageController(NmpcController):
    """``nmpc``'s loop (shifted fallback included) on the scenario-tree QP or NLP."""

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.solver.reset()  # the NLP's warm start (a Solver: interfaces.Solver)

    def step(self, t: float, y: np.ndarray) -> Command:
        res, path, events = self.plan(t, y)
        u_seq, x_pred = res.u_seq, res.x_pred
        slack = float(res.extra.get("slack", 0.0)) if res.success else 0.0
        if path in (SolvePath.QP, SolvePath.NLP) and slack > 1e-7:
            path = SolvePath.SOFT
        u = u_seq[0] if self.U is None else self.U.clip(u_seq[0])
        info = {
            "/controller/cost": {"cost": float(res.cost)},
            "/controller/solve_time": {"solve_time": float(res.solve_time)},
            "/controller/status": {"status": res.status, "success": bool(res.success),
                                   "iterations": int(res.iterations), "path": path,
                                   "relaxed": path is SolvePath.SOFT, "slack": slack},
            "/controller/prediction": {"t": (t + self._t_grid).tolist(),
                                       "x": np.asarray(x_pred).tolist(),
                                       "u": np.asarray(u_seq).tolist()},
            "/controller/multistage": {
                "x_branches": [np.asarray(x).tolist() for x in self.solver.last.get("x_branches", [])],
                "slack": slack},
        }
        return Command(u=u, t_next=t + self.dt, info=info, events=events)

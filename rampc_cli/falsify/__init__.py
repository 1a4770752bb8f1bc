"""``rampc falsify``: search the assumption class a scenario declares for the disturbance,
measurement noise and initial state that do the most harm (CMA-ES over parameterised
signals that lie provably inside the class; each candidate a sweep point on the sweep's
executors). ``space`` is the class and its candidates, ``stl`` a user's STL specification
(``rtamt``), ``objective`` the score of one run, ``search`` the optimiser loop, ``report``
the JSON, the plot and the counterexample scenario file."""

from rampc_cli.falsify.objective import Score, score_run
from rampc_cli.falsify.search import FalsifyResult, run_falsify
from rampc_cli.falsify.space import AssumptionClass, Candidate, assumption_class
from rampc_cli.falsify.stl import Spec, SpecError

__all__ = ["AssumptionClass", "Candidate", "FalsifyResult", "Score", "Spec", "SpecError",
           "assumption_class", "run_falsify", "score_run"]

"""One run: its phases (:mod:`~rampc_cli.runner.run`: prepare, open, loop, close, finalise),
the closed loop (``loop``), the parts it is built from (``components``), its sinks
(``sinks``), how it ended (``ending``) and the fallback rule that stands between a failed
solve and the actuator (``guard``)."""

from rampc_cli.runner.components import Components, build
from rampc_cli.runner.ending import close_backend
from rampc_cli.runner.loop import QueuedWrites, StopFlag, closed_loop
from rampc_cli.runner.run import RunOutcome, execute, process_age

__all__ = ["Components", "QueuedWrites", "RunOutcome", "StopFlag", "build", "close_backend",
           "closed_loop", "execute", "process_age"]

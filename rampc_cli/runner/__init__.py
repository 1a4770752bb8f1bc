"""The closed loop of one run and everything around it (:mod:`rampc_cli.runner.run`); the
fallback rule that stands between a failed solve and the actuator (``guard``)."""

from rampc_cli.runner.run import (
    Components,
    QueuedWrites,
    RunOutcome,
    StopFlag,
    build,
    close_backend,
    closed_loop,
    execute,
    process_age,
)

__all__ = ["Components", "QueuedWrites", "RunOutcome", "StopFlag", "build", "close_backend",
           "closed_loop", "execute", "process_age"]

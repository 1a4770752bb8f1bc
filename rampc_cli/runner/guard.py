"""A run that cannot succeed ends ``failed``, not ``completed``.

:class:`FallbackGuard` watches the controller's ``/controller/status`` ``path``: a
controller that has produced ``u`` only by a fallback (``shifted_fallback``,
``unsolved_clipped``) for ``limit`` updates in a row has had no plan for that long and the
run is ended ``failed`` (a rule of thumb, not a proof of infeasibility: the shipped
``aircraft_nmpc_tracking`` baseline has stretches of 26 fallbacks and recovers, so the
limit is well above that). (Divergence, non-finite inputs and measurements are detected by the
backends themselves: :mod:`rampc_cli.backends.sim`, :mod:`rampc_cli.backends.noisy`.)
"""

from __future__ import annotations

from rampc_cli.interfaces import SolvePath

FALLBACK_PATHS = frozenset({SolvePath.SHIFTED_FALLBACK, SolvePath.UNSOLVED_CLIPPED})
FALLBACKS_IN_A_ROW = 50


class FallbackGuard:
    """``check(t, cmd_info)`` after every update; raises RuntimeError after ``limit``
    fallbacks in a row."""

    def __init__(self, limit: int = FALLBACKS_IN_A_ROW):
        self.limit, self.run, self.since = limit, 0, None

    def check(self, t: float, info: dict) -> None:
        status = info.get("/controller/status")
        path = status.get("path") if isinstance(status, dict) else None
        if path is None:
            return
        if path not in FALLBACK_PATHS:
            self.run, self.since = 0, None
            return
        self.run += 1
        self.since = t if self.since is None else self.since
        if self.run >= self.limit:
            raise RuntimeError(f"the controller found no plan for {self.run} updates in a row "
                               f"(only fallbacks since t = {self.since:.4g} s); the run is ended as failed")

"""The controller interface (DESIGN.md): ``reset(seed)``, ``step(t, y) -> Command``.

``Command.t_next`` lets one runner loop serve every clock: a periodic MPC asks for
``t + δ``, AMPC for ``t + T_s`` (re-planning every δ), LAMPC for its self-triggered
``t + Δt_0*``. ``Command.info`` maps topics to the messages the runner logs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass
class Command:
    u: np.ndarray
    t_next: float
    info: dict[str, dict[str, Any]] = field(default_factory=dict)
    events: list[tuple[str, str]] = field(default_factory=list)  # (level, message)


class Controller(Protocol):
    def reset(self, seed: int | None = None) -> None: ...

    def step(self, t: float, y: np.ndarray) -> Command: ...

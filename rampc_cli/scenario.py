"""The scenario file: one experiment, validated before anything runs.

A scenario names a plant, a controller, the disturbance ``Δ`` (a list is summed), the
measurement noise ``ω``, the backend and the logging options. Every component is a
discriminated union on ``type:`` (``rampc list`` prints the catalogue, ``rampc schema``
the JSON Schema). Cross-field checks (sizes against the plant's n and m, x0 ∈ X) run
here, so a bad file never reaches the runner.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, NonNegativeInt, PositiveFloat, StrictBool, model_validator

from rampc_cli.backends.disturbances import (
    DisturbanceSpec,
    NoDisturbanceConfig,
    disturbance_size_problems,
)
from rampc_cli.backends.noise import GaussianConfig, NoNoiseConfig
from rampc_cli.backends.sim import SimConfig
from rampc_cli.config import Strict, check_len, weight_shape_problem
from rampc_cli.registry import BackendConfig, ControllerConfig, NoiseConfig, PlantConfig
from rampc_cli.yamlio import Problem, ScenarioError, load_model


class LoggingConfig(Strict):
    """What the run records and how often the record is made durable."""

    flush_interval: PositiveFloat = Field(
        default=0.5, description="wall-clock seconds between MCAP chunk flushes (bounds data lost on a kill)")
    compression: Literal["zstd", "lz4", "none"] = Field(default="zstd", description="MCAP chunk compression")
    prediction: StrictBool = Field(default=True, description="log the predicted trajectories every update")


class Scenario(Strict):
    """One closed-loop experiment."""

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$",
                      description="run directory name under runs/ (letters, digits, _ . -)")
    description: str = Field(default="", description="free text shown by `rampc show`")
    seed: NonNegativeInt = Field(default=0, description="seeds every random source of the run")
    duration: PositiveFloat = Field(description="simulated time in s")
    plant: PlantConfig
    controller: ControllerConfig
    disturbance: DisturbanceSpec = Field(default_factory=NoDisturbanceConfig,
                                         description="Δ(t, x); a list is summed")
    noise: NoiseConfig = Field(default_factory=NoNoiseConfig, description="measurement noise ω")
    backend: BackendConfig = Field(default_factory=SimConfig, description="where the plant lives")
    logging: LoggingConfig = Field(default_factory=LoggingConfig)

    @model_validator(mode="after")
    def _cross_field(self):
        n, m = self.plant.n_states, self.plant.n_inputs
        problems: list[str] = []
        p = self.plant
        check_len(problems, "plant.x0", p.x0, n, "state")
        check_len(problems, "plant.x_max", getattr(p, "x_max", None), n, "state")
        check_len(problems, "plant.u_max", getattr(p, "u_max", None), m, "input")
        c = self.controller
        cost = getattr(c, "cost", None)
        if cost is not None:
            for name, dim in (("Q", n), ("R", m), ("P", n)):
                value = getattr(cost, name, None)
                why = weight_shape_problem(value, dim)
                if why:
                    problems.append(f"[controller.cost.{name}] {why}")
            check_len(problems, "controller.cost.x_ref", getattr(cost, "x_ref", None), n, "state")
            check_len(problems, "controller.cost.u_ref", getattr(cost, "u_ref", None), m, "input")
            if getattr(cost, "P", None) == "riccati" and not p.linear:
                problems.append("[controller.cost.P] 'riccati' needs a linear plant")
        terminal = getattr(c, "terminal_set", None)
        if terminal is not None and not isinstance(terminal, str):
            check_len(problems, "controller.terminal_set.lower", terminal.lower, n, "state")
            check_len(problems, "controller.terminal_set.upper", terminal.upper, n, "state")
        problems += c.size_problems(n, m) if hasattr(c, "size_problems") else []
        problems += c.plant_problems(p) if hasattr(c, "plant_problems") and not problems else []
        problems += disturbance_size_problems(self.disturbance, n, "disturbance")
        if isinstance(self.noise, GaussianConfig) and isinstance(self.noise.std, list):
            check_len(problems, "noise.std", self.noise.std, n, "state")
        check_len(problems, "plant.x_min", getattr(p, "x_min", None), n, "state")
        if not problems and hasattr(p, "x_max"):
            x0, xm = np.asarray(p.x0), np.asarray(p.x_max)
            if getattr(p, "x_min", None) is None:  # symmetric box |x_i| ≤ x_max_i
                if np.any(np.abs(x0) > xm):
                    problems.append(f"[plant.x0] the initial state must lie in X = {{|x_i| ≤ {p.x_max}}} (got {p.x0})")
            elif np.any(x0 < np.asarray(p.x_min)) or np.any(x0 > xm):
                problems.append(f"[plant.x0] the initial state must lie in X = {{{p.x_min} ≤ x ≤ "
                                f"{p.x_max}}} (got {p.x0})")
        if getattr(c, "period", 0.0) > self.duration:
            problems.append(f"[controller.period] δ = {c.period} s exceeds the duration {self.duration} s")
        if problems:
            raise ValueError("\n".join(problems))
        return self

    def resolved(self) -> dict:
        """The scenario with every default filled in, JSON-able (written to the run dir)."""
        return self.model_dump(mode="json")


def load_scenario(path: str, sets=(), seed=None, duration=None):
    """Read, override and validate a scenario; raises :class:`ScenarioError`."""
    sets = list(sets)
    if seed is not None:
        sets.append(f"seed={seed}")
    if duration is not None:
        sets.append(f"duration={duration}")
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([Problem(path, 1, 1, "", f"cannot read the file: {exc}")]) from None
    return load_model(Scenario, text, path, sets)

"""The scenario file: one experiment, validated before anything runs.

A scenario names a plant, a controller, the disturbance ``Δ`` (a list is summed), the
measurement noise ``ω``, the backend and the logging options. Every component is a
discriminated union on ``type:`` (``rampc list`` prints the catalogue, ``rampc schema``
the JSON Schema). Cross-field checks run here, so a bad file never reaches the runner:
every component's ``size_problems(n, m)`` and ``plant_problems(plant)`` (the same two
hooks on every config, :class:`rampc_cli.config.Strict`; the plant's own include
``x0 ∈ X``), the controller's needs against the plant's capabilities
(:mod:`rampc_cli.capabilities`), and the first controller period against the duration.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, NonNegativeInt, PositiveFloat, StrictBool, model_validator

from rampc_cli.backends.disturbances import DisturbanceSpec, NoDisturbanceConfig
from rampc_cli.backends.noise import NoNoiseConfig
from rampc_cli.backends.sim import SimConfig
from rampc_cli.config import Strict, problems_of, under
from rampc_cli.registry import (
    BackendConfig,
    ControllerConfig,
    NoiseConfig,
    PlantConfig,
    capability_problems,
)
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
        p = self.plant
        n, m = p.n_states, p.n_inputs
        problems: list[str] = []
        paths = ("plant", "controller", "disturbance", "noise", "backend")
        for path in paths:
            problems += problems_of(getattr(self, path), path, "size_problems", n, m)
        refused = under("controller", capability_problems(self.controller, p))  # capabilities.py
        if not problems:  # what needs the plant assumes the sizes fit (a tube design builds it)
            for path in paths:
                if not (refused and path == "controller"):
                    problems += problems_of(getattr(self, path), path, "plant_problems", p)
        problems += refused
        period = getattr(self.controller, "period", 0.0)
        if period > self.duration:
            problems.append(f"[controller.period] δ = {period} s exceeds the duration {self.duration} s")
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

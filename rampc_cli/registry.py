"""One list per catalogue: every component a scenario can name with ``type:``.

Each family is declared once, here; the scenario's discriminated unions, ``rampc list``,
``rampc schema`` and the conformance tests (``tests/test_conformance.py``) all come from
these tuples. Adding a plant, controller, backend, disturbance, noise model or cost is one
module with its pydantic ``Config`` (``type: Literal[...]``) plus one entry below
(``docs/adding-a-component.md``). Sinks are listed in :mod:`rampc_cli.record.sink` (they are
chosen by the command line, not the scenario).
"""

from __future__ import annotations

from typing import Annotated, Union

from pydantic import BaseModel, Field

from rampc_cli.backends.disturbances import DISTURBANCES
from rampc_cli.backends.dynamixel import DynamixelConfig
from rampc_cli.backends.noise import GaussianConfig, NoNoiseConfig, UniformBallConfig
from rampc_cli.backends.pincherx_sim import PincherxSimConfig
from rampc_cli.backends.sim import SimConfig
from rampc_cli.controllers.ampc import AmpcConfig, MinmaxConfig
from rampc_cli.controllers.costs import FlowNormCostConfig, QuadraticCostConfig
from rampc_cli.controllers.eampc import EampcConfig
from rampc_cli.controllers.lampc import LampcConfig
from rampc_cli.controllers.multistage import MultistageConfig
from rampc_cli.controllers.nmpc import NmpcConfig
from rampc_cli.controllers.tube import TubeConfig
from rampc_cli.plants.aircraft import AircraftConfig
from rampc_cli.plants.crane import CraneConfig
from rampc_cli.plants.double_integrator import DoubleIntegratorConfig
from rampc_cli.plants.pincherx import PincherxConfig
from rampc_cli.plants.poly2 import Poly2Config
from rampc_cli.plants.twolink import TwolinkConfig

PLANTS = (AircraftConfig, Poly2Config, TwolinkConfig, CraneConfig, PincherxConfig, DoubleIntegratorConfig)
CONTROLLERS = (NmpcConfig, EampcConfig, AmpcConfig, MinmaxConfig, LampcConfig, TubeConfig,
               MultistageConfig)
BACKENDS = (SimConfig, DynamixelConfig, PincherxSimConfig)
NOISE = (NoNoiseConfig, UniformBallConfig, GaussianConfig)
COSTS = (QuadraticCostConfig, FlowNormCostConfig)
# DISTURBANCES is declared in backends/disturbances.py: affine_state nests the union itself.

FAMILIES: dict[str, tuple[type[BaseModel], ...]] = {
    "plants": PLANTS, "controllers": CONTROLLERS, "disturbances": DISTURBANCES,
    "noise": NOISE, "backends": BACKENDS, "costs": COSTS,
}


def type_name(cls: type[BaseModel]) -> str:
    """The ``type:`` tag of a config class."""
    return cls.model_fields["type"].default


def tagged_union(classes):
    """The discriminated union (on ``type``) of a family."""
    return Annotated[Union[tuple(classes)], Field(discriminator="type")]


def catalogue(family: str) -> dict[str, type[BaseModel]]:
    """``{type: Config}`` of a family, in declaration order."""
    return {type_name(c): c for c in FAMILIES[family]}


PlantConfig = tagged_union(PLANTS)
ControllerConfig = tagged_union(CONTROLLERS)
BackendConfig = tagged_union(BACKENDS)
NoiseConfig = tagged_union(NOISE)


def cost_from_dict(data: dict):
    """The cost config a resolved scenario names (``controller.cost``)."""
    return catalogue("costs")[data.get("type", "quadratic")].model_validate(data)

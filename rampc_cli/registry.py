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
from rampc_cli.config import capabilities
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
from rampc_cli.plants.ode import OdeConfig
from rampc_cli.plants.pincherx import PincherxConfig
from rampc_cli.plants.poly2 import Poly2Config
from rampc_cli.plants.twolink import TwolinkConfig

PLANTS = (AircraftConfig, Poly2Config, TwolinkConfig, CraneConfig, PincherxConfig, DoubleIntegratorConfig,
          OdeConfig)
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


# --------------------------------------------------------------------------- capabilities


def solver_options(cls) -> list[str | None]:
    """The values of a controller's ``solver:`` field (``[None]`` when it has none)."""
    field = cls.model_fields.get("solver")
    return list(field.annotation.__args__) if field is not None else [None]


def works(ctrl_cls, plant_cls, solver: str | None = None) -> str:
    """``"yes"``, ``"given <field>"`` (only with a config field that stands in for a missing
    constant, e.g. ``lipschitz``) or ``"no"``: can ``ctrl_cls`` run on ``plant_cls``."""
    if not capabilities.missing(ctrl_cls, plant_cls.provides, solver):
        return "yes"
    waivers = getattr(ctrl_cls, "waivers", {})
    if not capabilities.missing(ctrl_cls, plant_cls.provides, solver, given=set(waivers)):
        lacking = {c for _, need in capabilities.missing(ctrl_cls, plant_cls.provides, solver)
                   for c in need}
        return "given " + ", ".join(waivers[c] for c in waivers if c in lacking)
    return "no"


def compatibility() -> list[tuple[str, str | None, dict[str, str]]]:
    """The plant × controller matrix: ``[(controller, solver option, {plant: works(...)})]``,
    one row per controller and per ``solver:`` value that changes what it needs."""
    rows = []
    for c in CONTROLLERS:
        base = {type_name(p): works(c, p) for p in PLANTS}
        rows.append((type_name(c), None, base))
        for s in solver_options(c):
            row = {type_name(p): works(c, p, s) for p in PLANTS}
            if row != base:
                rows.append((type_name(c), s, row))
    return rows


def compatible_plants(ctrl_cfg, solver: str | None = None) -> list[str]:
    """The plants a controller config (with its waiver fields, and ``solver``) runs on."""
    cls, given = type(ctrl_cfg), capabilities.given(ctrl_cfg)
    return [type_name(p) for p in PLANTS if not capabilities.missing(cls, p.provides, solver, given)]


def capability_problems(ctrl_cfg, plant_cfg) -> list[str]:
    """``"[type] …"`` / ``"[solver] …"`` (relative to the controller) when the controller
    needs what the plant does not provide, naming the plants it does run on."""
    cls, solver = type(ctrl_cfg), getattr(ctrl_cfg, "solver", None)
    gaps = capabilities.missing(cls, plant_cfg.provides, solver, capabilities.given(ctrl_cfg))
    problems = []
    for path, need in gaps:
        name = type_name(cls) if path == "type" else f"{type_name(cls)} with solver '{solver}'"
        if need is None:
            problems.append(f"[solver] {name} is not implemented on any plant; use another solver")
            continue
        fits = compatible_plants(ctrl_cfg, solver if path == "solver" else None)
        lacking = need - frozenset(plant_cfg.provides)
        hint = "".join(f" (or give controller.{f})" for c, f in getattr(cls, "waivers", {}).items()
                       if c in lacking)
        problems.append(f"[{path}] {name} needs {capabilities.describe(lacking)}; plant "
                        f"'{plant_cfg.type}' does not provide it{hint}; {name} works with: "
                        f"{', '.join(fits) if fits else 'no plant'}")
    return problems


def compatibility_table() -> list[str]:
    """The matrix as text lines (``rampc list``): ``yes``, ``given F`` (only with
    ``controller.F`` set) or ``-`` (refused by ``rampc validate``)."""
    rows = compatibility()
    plants = list(rows[0][2])
    head = [f"{'controller':<20}"] + [f"{p:<{max(len(p), 16)}}" for p in plants]
    lines = ["plant × controller (yes: runs; given F: with controller.F set; -: refused by validate):",
             "  " + " ".join(head).rstrip()]
    for ctrl, solver, row in rows:
        name = ctrl if solver is None else f"  solver: {solver}"
        cells = [f"{(v if v != 'no' else '-'):<{max(len(p), 16)}}" for p, v in row.items()]
        lines.append("  " + " ".join([f"{name:<20}", *cells]).rstrip())
    return lines

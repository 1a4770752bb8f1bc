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
from rampc_cli.backends.noise import (
    GaussianConfig,
    MultisineNoiseConfig,
    NoNoiseConfig,
    UniformBallConfig,
)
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
NOISE = (NoNoiseConfig, UniformBallConfig, GaussianConfig, MultisineNoiseConfig)
COSTS = (QuadraticCostConfig, FlowNormCostConfig)
# DISTURBANCES is declared in backends/disturbances.py: affine_state nests the union itself.

FAMILIES: dict[str, tuple[type[BaseModel], ...]] = {
    "plants": PLANTS, "controllers": CONTROLLERS, "disturbances": DISTURBANCES,
    "noise": NOISE, "backends": BACKENDS, "costs": COSTS,
}


def type_name(cls: type[BaseModel]) -> str:
    """Returns the ``type:`` tag of the config class ``cls``."""
    return cls.model_fields["type"].default


def tagged_union(classes):
    """Returns the discriminated union (on ``type``) of the config ``classes`` of a family."""
    return Annotated[Union[tuple(classes)], Field(discriminator="type")]


def family(name: str) -> tuple[type[BaseModel], ...]:
    """Returns the config classes of the family ``name``: the built-in ones, then the loaded
    plugins' (in load order; :func:`load_plugin_file`)."""
    ensure_plugins()
    return FAMILIES[name] + tuple(_PLUGINS.get(name, ()))


def catalogue(family_name: str) -> dict[str, type[BaseModel]]:
    """Returns ``{type: Config}`` of the family ``family_name`` (built-ins and loaded
    plugins), in declaration order."""
    return {type_name(c): c for c in family(family_name)}


PlantConfig = tagged_union(PLANTS)
ControllerConfig = tagged_union(CONTROLLERS)
BackendConfig = tagged_union(BACKENDS)
NoiseConfig = tagged_union(NOISE)


def plant_from_dict(data: dict):
    """Returns the plant config that ``data`` (a resolved scenario's ``plant``) names
    (built-in or a loaded plugin's)."""
    return catalogue("plants")[data["type"]].model_validate(data)


def cost_from_dict(data: dict):
    """Returns the cost config that ``data`` (a resolved scenario's ``controller.cost``) names."""
    return catalogue("costs")[data.get("type", "quadratic")].model_validate(data)


def cost_builtins(ctrl_cls) -> tuple[type[BaseModel], ...]:
    """Returns the built-in cost classes the ``cost:`` field of controller class ``ctrl_cls``
    takes (``()`` without one): a plugin cost joins that field when it subclasses one."""
    import typing

    field = ctrl_cls.model_fields.get("cost")
    if field is None:
        return ()
    found, todo = [], [field.annotation]
    while todo:
        t = todo.pop(0)
        if isinstance(t, type) and t in COSTS:
            found.append(t)
        else:
            todo += list(typing.get_args(t))
    return tuple(found)


def cost_users(cost_cls) -> list[str]:
    """Returns the controller types whose ``cost:`` can take the cost class ``cost_cls``."""
    return [type_name(c) for c in family("controllers")
            if any(issubclass(cost_cls, b) for b in cost_builtins(c))]


# --------------------------------------------------------------------------- capabilities


def solver_options(cls) -> list[str | None]:
    """Returns the values of the ``solver:`` field of controller config class ``cls``
    (``[None]`` when it has none)."""
    field = cls.model_fields.get("solver")
    return list(field.annotation.__args__) if field is not None else [None]


def works(ctrl_cls, plant_cls, solver: str | None = None) -> str:
    """``"yes"``, ``"given <field>"`` (only with a config field that stands in for a missing
    constant, e.g. ``lipschitz``) or ``"no"``: returns whether ``ctrl_cls`` (with its
    ``solver`` option, None: the default) runs on ``plant_cls``."""
    if not capabilities.missing(ctrl_cls, plant_cls.provides, solver):
        return "yes"
    waivers = getattr(ctrl_cls, "waivers", {})
    if not capabilities.missing(ctrl_cls, plant_cls.provides, solver, given=set(waivers)):
        lacking = {c for _, need in capabilities.missing(ctrl_cls, plant_cls.provides, solver)
                   for c in need}
        return "given " + ", ".join(waivers[c] for c in waivers if c in lacking)
    return "no"


def compatibility() -> list[tuple[str, str | None, dict[str, str]]]:
    """Returns the plant × controller matrix ``[(controller, solver option, {plant:
    works(...)})]``, one row per controller and per ``solver:`` value that changes what it
    needs; takes no arguments."""
    rows, plants = [], family("plants")
    for c in family("controllers"):
        base = {type_name(p): works(c, p) for p in plants}
        rows.append((type_name(c), None, base))
        for s in solver_options(c):
            row = {type_name(p): works(c, p, s) for p in plants}
            if row != base:
                rows.append((type_name(c), s, row))
    return rows


def compatible_plants(ctrl_cfg, solver: str | None = None) -> list[str]:
    """Returns the plant types the controller config ``ctrl_cfg`` (with its waiver fields,
    and ``solver``) runs on."""
    cls, given = type(ctrl_cfg), capabilities.given(ctrl_cfg)
    return [type_name(p) for p in family("plants")
            if not capabilities.missing(cls, p.provides, solver, given)]


def capability_problems(ctrl_cfg, plant_cfg) -> list[str]:
    """Returns ``"[type] …"`` / ``"[solver] …"`` problems (relative to the controller) when
    the controller config ``ctrl_cfg`` needs what the plant config ``plant_cfg`` does not
    provide, naming the plants it does run on."""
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
    """Returns the matrix as text lines (``rampc list``): ``yes``, ``given F`` (only with
    ``controller.F`` set) or ``-`` (refused by ``rampc validate``); takes no arguments."""
    rows = compatibility()
    plants = list(rows[0][2])
    head = [f"{'controller':<20}"] + [f"{p:<{max(len(p), 16)}}" for p in plants]
    lines = ["plant × controller (yes: runs; given F: with controller.F set; -: refused by validate):",
             "  " + " ".join(head).rstrip()]
    for ctrl, solver, row in rows:
        name = ctrl if solver is None else f"  solver: {solver}"
        cells = [f"{(v if v != 'no' else '-'):<{max(len(p), 16)}}" for p, v in row.items()]
        lines.append("  " + " ".join([f"{name:<20}", *cells]).rstrip())
    lines += [f"  {p.matrix_note}" for p in family("plants") if getattr(p, "matrix_note", "")]
    return lines


# --------------------------------------------------------------------------- plugins
#
# A plugin adds config classes to a family from outside the package: an installed
# distribution's entry points (group ``rampc.<family>``, e.g. ``rampc.plants``, each naming
# one config class), or a local ``.py`` file the user names (``rampc --plugin FILE.py``, or
# ``RAMPC_PLUGINS``, os.pathsep-separated) whose ``rampc_plugins`` mapping lists its classes
# per family (``{"plants": [MyPlantConfig]}``). Each class is put through
# rampc_cli.conformance before it joins; a scenario only ever names a ``type:`` tag.

PLUGIN_FAMILIES = ("plants", "controllers", "costs", "disturbances", "backends")
ENV = "RAMPC_PLUGINS"
_PLUGINS: dict[str, list[type[BaseModel]]] = {}
_LOADED: dict[str, str] = {}  # type tag -> where it came from
_SOURCES: list[str] = []  # what has been loaded (files, "entry points"), for the cache key
_STATE = {"entry_points": False}


class PluginError(ValueError):
    """A plugin could not be loaded: one line naming the plugin and the reason."""


def plugin_key() -> tuple:
    """Returns what is loaded, as a key (the scenario model is cached per key); takes no
    arguments."""
    return tuple(_SOURCES)


def plugin_origins() -> dict[str, str]:
    """Returns ``{type tag: origin}`` of the loaded plugin classes; takes no arguments."""
    return dict(_LOADED)


def ensure_plugins() -> None:
    """Load the installed entry points (once) and the files in ``RAMPC_PLUGINS``; takes no
    arguments."""
    import os

    if not _STATE["entry_points"]:
        _STATE["entry_points"] = True
        load_entry_points()
    for path in filter(None, os.environ.get(ENV, "").split(os.pathsep)):
        load_plugin_file(path)


def load_entry_points() -> None:
    """Load every installed ``rampc.<family>`` entry point (importlib.metadata); takes no
    arguments."""
    from importlib.metadata import entry_points

    for fam in PLUGIN_FAMILIES:
        for ep in sorted(entry_points(group=f"rampc.{fam}"), key=lambda e: e.name):
            origin = f"entry point {ep.name} = {ep.value} (group rampc.{fam})"
            if origin in _SOURCES:
                continue
            try:
                cls = ep.load()
            except Exception as exc:  # noqa: BLE001 - a broken plugin is reported, never a traceback
                raise PluginError(f"plugin {origin}: raised on import: {type(exc).__name__}: "
                                  f"{_one_line(exc)}; fix or uninstall it") from None
            _register(fam, cls, origin)
            _SOURCES.append(origin)


def load_plugin_file(path) -> None:
    """Import the local plugin file ``path`` (chosen by the user) and register its
    ``rampc_plugins``."""
    import importlib.util
    import os
    import sys
    from pathlib import Path

    where = str(Path(path).resolve())
    if where in _SOURCES:
        return
    name = f"plugin {path}"
    if not Path(where).is_file() or not where.endswith(".py"):
        raise PluginError(f"{name}: not a .py file; give the path of a Python file "
                          "(rampc --plugin my_plant.py)")
    mod_name = "rampc_plugin_" + "".join(c if c.isalnum() else "_" for c in Path(where).stem) + \
        f"_{len(_SOURCES)}"
    try:
        spec = importlib.util.spec_from_file_location(mod_name, where)
        module = importlib.util.module_from_spec(spec)
        sys.modules[mod_name] = module
        spec.loader.exec_module(module)
    except Exception as exc:  # noqa: BLE001 - a broken plugin is reported, never a traceback
        sys.modules.pop(mod_name, None)
        line = _plugin_line(exc, where)
        raise PluginError(f"{name}: raised on import{line}: {type(exc).__name__}: {_one_line(exc)}") from None
    declared = getattr(module, "rampc_plugins", None)
    if not isinstance(declared, dict) or not declared:
        raise PluginError(f"{name}: declares no rampc_plugins; add e.g. "
                          "rampc_plugins = {\"plants\": [MyPlantConfig]} at module level")
    for fam, classes in declared.items():
        if fam not in PLUGIN_FAMILIES:
            raise PluginError(f"{name}: rampc_plugins has no family {fam!r}; families: "
                              f"{', '.join(PLUGIN_FAMILIES)}")
        for cls in (classes if isinstance(classes, (list, tuple)) else [classes]):
            _register(fam, cls, str(path))
    _SOURCES.append(where)
    os.environ.setdefault(ENV, "")
    if where not in os.environ[ENV].split(os.pathsep):  # child processes load it too
        os.environ[ENV] = os.pathsep.join(filter(None, [os.environ[ENV], where]))


def _plugin_line(exc: BaseException, where: str) -> str:
    import traceback

    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == where]
    if isinstance(exc, SyntaxError) and exc.filename == where:
        return f" (line {exc.lineno})"
    return f" (line {frames[-1].lineno})" if frames else ""


def _one_line(exc) -> str:
    return " ".join(str(exc).split()) or "(no message)"


_CHECKS = {"plants": "check_plant", "controllers": "check_controller", "backends": "check_backend"}


def _register(fam: str, cls, origin: str) -> None:
    """Check a plugin class (its tag, then the family's contract) and add it to the family."""
    from rampc_cli.config.base import Strict

    what = f"plugin {origin}"
    if not (isinstance(cls, type) and issubclass(cls, Strict) and "type" in getattr(cls, "model_fields", {})):
        raise PluginError(f"{what}: {cls!r} is not a rampc config class (a rampc_cli.config.Strict "
                          "subclass with a type: Literal[...] field)")
    tag = type_name(cls)
    if not isinstance(tag, str) or not tag.replace("_", "").isalnum():
        raise PluginError(f"{what}: {cls.__name__}.type must default to a tag of letters, digits "
                          f"and _ (got {tag!r})")
    known = {type_name(c): "rampc" for c in FAMILIES[fam]} | {type_name(c): _LOADED.get(type_name(c), "")
                                                             for c in _PLUGINS.get(fam, ())}
    if tag in known:
        if any(c is cls for c in _PLUGINS.get(fam, ())):
            return
        by = "a built-in" if known[tag] == "rampc" else known[tag]
        raise PluginError(f"{what}: type {tag!r} is already taken ({by}); rename the plugin's type")
    if not (cls.__doc__ or "").strip():
        raise PluginError(f"{what}: {cls.__name__} has no docstring (the one line `rampc list` prints)")
    if fam == "costs" and not callable(getattr(cls, "stage_numpy", None)):
        raise PluginError(f"{what}: {cls.__name__} fails the cost contract: no stage_numpy(x, u, plant) "
                          "(the run metrics integrate it; subclass QuadraticCostConfig or "
                          "FlowNormCostConfig, docs/adding-a-component.md)")
    check = _CHECKS.get(fam)
    if check is not None:
        from rampc_cli import conformance

        try:
            getattr(conformance, check)(cls)
        except conformance.ConformanceError as exc:
            raise PluginError(f"{what}: {cls.__name__} fails the {fam[:-1]} contract: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - its own code raised while being checked
            raise PluginError(f"{what}: {cls.__name__} raised while checked against the {fam[:-1]} "
                              f"contract: {type(exc).__name__}: {_one_line(exc)}") from None
    _PLUGINS.setdefault(fam, []).append(cls)
    _LOADED[tag] = origin

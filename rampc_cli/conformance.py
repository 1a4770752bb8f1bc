"""The contract checks callable on any component (Gymnasium ``check_env`` style): each
raises :class:`ConformanceError` (one line naming the contract) when a config class does
not meet its family's contract (:mod:`rampc_cli.interfaces`).

Minimal version (branch ``odeplant``): what the plugin loader needs. The full checks live
on the ``conformance`` branch, with the same four names.
"""

from __future__ import annotations

import numpy as np

from rampc_cli import interfaces


class ConformanceError(ValueError):
    """A component breaks a contract; the message names it, on one line."""


def _fail(contract: str, why: str):
    raise ConformanceError(f"{contract}: {why}")


def _tag(config_cls, contract: str) -> str:
    field = getattr(config_cls, "model_fields", {}).get("type")
    if field is None or not isinstance(field.default, str):
        _fail(contract, f"{config_cls.__name__} has no type: Literal[...] field with a default")
    return field.default


def check_plant(config_cls) -> None:
    """``example()`` validates and builds an :class:`interfaces.Plant` whose names, units and
    boxes have ``n_states``/``n_inputs`` entries, with ``x0 ∈ X`` and a finite ``(n,)`` f."""
    c = "Plant contract"
    tag = _tag(config_cls, c)
    try:
        cfg = config_cls.example()
    except Exception as exc:  # noqa: BLE001 - the contract says example() works
        _fail(c, f"{config_cls.__name__}.example() raised {type(exc).__name__}: {exc}")
    n, m = getattr(cfg, "n_states", None), getattr(cfg, "n_inputs", None)
    if not (isinstance(n, int) and isinstance(m, int) and n > 0 and m > 0):
        _fail(c, "n_states and n_inputs must be positive integers")
    plant = cfg.build()
    if not isinstance(plant, interfaces.Plant):
        _fail(c, f"build() must return a Plant (names, units, X, U, f); got {type(plant).__name__}")
    if plant.name != tag:
        _fail(c, f"the built plant's name must be its type {tag!r} (got {plant.name!r})")
    sizes = [(plant.state_names, n, "state_names"), (plant.state_units, n, "state_units"),
             (plant.input_names, m, "input_names"), (plant.input_units, m, "input_units")]
    for value, k, what in sizes:
        if len(value) != k:
            _fail(c, f"{what} has {len(value)} entries, the plant has {k}")
    if (plant.X.dim, plant.U.dim) != (n, m):
        _fail(c, f"X, U must have dimensions ({n}, {m}) (got ({plant.X.dim}, {plant.U.dim}))")
    if not plant.X.contains(cfg.x0):
        _fail(c, f"example().x0 = {list(cfg.x0)} is not in X")
    u = np.clip(np.zeros(m), plant.U.lower, plant.U.upper)
    f = np.asarray(plant.f(np.asarray(cfg.x0, float), u), float).reshape(-1)
    if f.shape != (n,) or not np.all(np.isfinite(f)):
        _fail(c, f"f(x0, u) must be a finite vector of {n} entries (got {f.tolist()})")
    if cfg.size_problems(n, m):
        _fail(c, f"example() has size problems: {cfg.size_problems(n, m)[0]}")


def _configured(config_cls, contract: str, method: str) -> None:
    _tag(config_cls, contract)
    if not callable(getattr(config_cls, method, None)):
        _fail(contract, f"{config_cls.__name__} has no {method}()")
    for hook in ("size_problems", "plant_problems"):
        if not callable(getattr(config_cls, hook, None)):
            _fail(contract, f"{config_cls.__name__} has no {hook}() (derive it from rampc_cli.config.Strict)")


def check_controller(config_cls, plant_config=None) -> None:
    """A tagged config with ``build(plant) -> Controller`` and the two size hooks."""
    _configured(config_cls, "Controller contract", "build")


def check_backend(config_cls, plant_config=None) -> None:
    """A tagged config with ``build(plant, disturbance, x0) -> Backend`` and the size hooks."""
    _configured(config_cls, "Backend contract", "build")


def check_sink(sink_cls, directory=None) -> None:
    """A sink class with ``open``, ``write``, ``close`` (record.sink.Sink)."""
    for name in ("open", "write", "close"):
        if not callable(getattr(sink_cls, name, None)):
            _fail("Sink contract", f"{getattr(sink_cls, '__name__', sink_cls)!r} has no {name}()")

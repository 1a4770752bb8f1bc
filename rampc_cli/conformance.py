"""Contract checks callable on any component, Gymnasium ``check_env`` style.

>>> from rampc_cli.conformance import check_plant, check_controller, check_backend, check_sink
>>> check_plant(MyPlantConfig)                 # returns a Report, or raises ConformanceError
>>> check_controller(MyControllerConfig, plant_config=DoubleIntegratorConfig(x0=[0.5, 0]))

Each function takes a config class (or an instance of one, to check that configuration),
exercises the component through its contract (:mod:`rampc_cli.interfaces`,
docs/conventions.md "Contracts") on real builds and a short closed loop, and returns a
:class:`Report` when everything holds. The first broken contract raises
:class:`ConformanceError` (a ``ValueError``), whose message is one line::

    <type tag or class>: breaks <contract>: <what is wrong and how to fix it>

``tests/test_conformance.py`` runs these four functions on every entry of
:mod:`rampc_cli.registry` and :data:`rampc_cli.record.sink.SINKS`; a component outside the
package (a plugin) is checked with the same calls. What each checks is in its docstring;
how to make a component pass is docs/adding-a-component.md.

Layer 4, below the registry and the scenario model (the plugin loader of
:mod:`rampc_cli.registry` calls it): it builds plants, controllers, backends and sinks from
the layers beneath, never the registry, the scenario model or the runner.
"""

from __future__ import annotations

import importlib
import inspect
import math
import tempfile
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rampc_cli import interfaces
from rampc_cli.interfaces import Box, Command, TheoryConstants

__all__ = ["ConformanceError", "Report", "check_backend", "check_controller", "check_plant",
           "check_sink"]

LEVELS = frozenset({"info", "warning", "error"})
SAMPLES = 20  # random points of X × U on which f is evaluated
LOOP_STEPS = 3  # controller updates of the short closed loops
HOLD = 0.25  # s the backend check holds its saturated input


class ConformanceError(ValueError):
    """A broken contract: ``who`` (type tag or class name), ``contract`` (e.g.
    ``Plant.f``) and ``what`` is wrong and how to fix it; ``str`` is the one line
    ``"<who>: breaks <contract>: <what>"``."""

    def __init__(self, who: str, contract: str, what: str):
        self.who, self.contract, self.what = who, contract, _one_line(what)
        super().__init__(f"{who}: breaks {contract}: {self.what}")


@dataclass
class Report:
    """What a check exercised, when every contract held: ``component`` (its type tag or
    class), ``on`` (the plant it ran on, '' for a sink), ``checked`` (the contracts, in
    order) and ``notes`` (what was not applicable, e.g. a wall-clock backend's repeat)."""

    component: str
    on: str
    checked: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _one_line(text) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= 400 else text[:397] + "..."


def _name(cls) -> str:
    """The ``type:`` tag of a config class, else its qualified name."""
    fields = getattr(cls, "model_fields", None) or {}
    tag = getattr(fields.get("type"), "default", None)
    return tag if isinstance(tag, str) and tag else getattr(cls, "__qualname__", repr(cls))


class _Checker:
    """Collects what held for the :class:`Report`; raises on the first broken contract."""

    def __init__(self, who: str, on: str = ""):
        self.report = Report(who, on)

    @property
    def who(self) -> str:
        return self.report.component

    def require(self, ok, contract: str, what: str) -> None:
        """Raise ``ConformanceError(contract, what)`` unless ``ok``."""
        if not ok:
            raise ConformanceError(self.who, contract, what)
        if contract not in self.report.checked:
            self.report.checked.append(contract)

    @contextmanager
    def calling(self, contract: str, fix: str = ""):
        """Component code inside: an exception it raises is a broken ``contract``."""
        try:
            yield
        except ConformanceError:
            raise
        except Exception as exc:  # noqa: BLE001 - any failure of the component is the finding
            hint = f"; {fix}" if fix else ""
            raise ConformanceError(self.who, contract,
                                   f"raised {type(exc).__name__}: {exc}{hint}") from exc
        if contract not in self.report.checked:
            self.report.checked.append(contract)


def _split(config_cls_or_instance):
    """``(class, instance or None)`` of a config argument."""
    if inspect.isclass(config_cls_or_instance):
        return config_cls_or_instance, None
    return type(config_cls_or_instance), config_cls_or_instance


def _config_class(c: _Checker, cls, family: str) -> None:
    """A scenario config: a ``config.Strict`` with a ``type:`` tag and a one-line docstring."""
    from rampc_cli.config.base import Strict

    c.require(inspect.isclass(cls) and issubclass(cls, Strict), "config.Strict",
              f"{cls!r} is not a config class: derive it from rampc_cli.config.base.Strict "
              f"(a {family} from its family's base)")
    tag = getattr(cls.model_fields.get("type"), "default", None)
    c.require(isinstance(tag, str) and tag, "config.Strict",
              f"no `type` tag: declare `type: Literal[\"name\"] = \"name\"` on {cls.__qualname__}")
    c.require((cls.__doc__ or "").strip(), "config.Strict",
              f"{cls.__qualname__} has no docstring: its first line is what `rampc list` prints")


def _shape(value) -> tuple:
    try:
        return np.asarray(value, float).shape
    except (TypeError, ValueError):
        return ("not numeric",)


# --------------------------------------------------------------------------- plants


def check_plant(config_cls) -> Report:
    """Check the plant ``config_cls`` (a class, built from its ``example()``, or an instance):
    its config facts (``type``, ``n_states``, ``n_inputs``, ``linear``, a manual page), the
    built plant against ``interfaces.Plant`` (names and units of ``n``/``m`` entries, boxes
    ``X``/``U`` equal to ``boxes()``, ``x0 ∈ X``, ``constants``, finite ``(n,)`` values of
    ``f`` on random points of ``X × U``, ``f = A x + B u`` when linear, ``drift + B u`` when
    control affine), that ``size_problems`` catches a wrong-sized ``x0`` and one outside
    ``X``, and a short closed loop with ``nmpc`` on ``sim``. Returns a :class:`Report`;
    raises :class:`ConformanceError` on the first broken contract."""
    cls, cfg = _split(config_cls)
    c = _Checker(_name(cls))
    _config_class(c, cls, "plant")
    n, m = getattr(cls, "n_states", None), getattr(cls, "n_inputs", None)
    c.require(isinstance(n, int) and isinstance(m, int) and n > 0 and m > 0, "PlantConfig",
              f"n_states = {n!r}, n_inputs = {m!r}: declare both as positive ClassVar[int]")
    c.require(isinstance(getattr(cls, "linear", None), bool), "PlantConfig",
              "declare `linear: ClassVar[bool]` (True exactly when f = A x + B u)")
    if cfg is None:
        with c.calling("PlantConfig.example", "example() returns a valid config (x0 = 0 by default)"):
            cfg = cls.example()
    c.report.on = c.who
    with c.calling("PlantConfig.build"):
        plant = cfg.build()
    _plant_object(c, cls, cfg, plant, n, m)
    _plant_f(c, plant, n, m)
    _plant_size_problems(c, cfg, n, m)
    _plant_loop(c, cfg, plant)
    doc = importlib.import_module(cls.__module__).__doc__ or ""
    c.require(f"``{c.who}``" in doc and len(doc.splitlines()) >= 5, "plant manual page",
              f"the module {cls.__module__} needs a docstring naming ``{c.who}`` with a table of "
              "states and inputs (name, meaning, unit, bound), at least 5 lines")
    return c.report


def _plant_object(c: _Checker, cls, cfg, plant, n: int, m: int) -> None:
    missing = [a for a in ("name", "state_names", "input_names", "state_units", "input_units",
                           "X", "U", "f", "A", "B", "constants", "n", "m", "is_linear", "f_numpy")
               if not hasattr(plant, a)]
    c.require(not missing and isinstance(plant, interfaces.Plant), "interfaces.Plant",
              f"build() returned a {type(plant).__name__} without {missing}: return a "
              "rampc_cli.plants.base.Plant (linear_plant, control_affine_plant)")
    c.require(plant.name == c.who, "Plant.name", f"name {plant.name!r}: use the type tag {c.who!r}")
    c.require((plant.n, plant.m) == (n, m), "Plant.n/m",
              f"the plant has n = {plant.n}, m = {plant.m}; the config says n_states = {n}, n_inputs = {m}")
    for what, names, size in (("state_units", plant.state_units, n), ("input_units", plant.input_units, m),
                              ("state_names", plant.state_names, n), ("input_names", plant.input_names, m)):
        c.require(len(names) == size, f"Plant.{what}", f"{len(names)} entries, expected {size}")
    c.require(len(set(plant.state_names)) == n and len(set(plant.input_names)) == m, "Plant.names",
              f"names must be distinct (states {plant.state_names}, inputs {plant.input_names})")
    for sym, box, size in (("X", plant.X, n), ("U", plant.U, m)):
        c.require(isinstance(box, Box) and box.dim == size, f"Plant.{sym}",
                  f"{sym} must be an interfaces.Box of dimension {size} (got {type(box).__name__}"
                  f"{f' of dimension {box.dim}' if isinstance(box, Box) else ''})")
        c.require(np.all(box.lower < box.upper), f"Plant.{sym}",
                  f"empty or flat box: lower {box.lower.tolist()} must be < upper {box.upper.tolist()}")
    with c.calling("PlantConfig.boxes"):
        X, U = cfg.boxes()
    for sym, a, b in (("X", X, plant.X), ("U", U, plant.U)):
        c.require(np.array_equal(a.lower, b.lower) and np.array_equal(a.upper, b.upper),
                  "PlantConfig.boxes", f"boxes() gives {sym} = {{{a.describe()}}} but the built "
                  f"plant has {{{b.describe()}}}: the scenario checks must see the plant's own boxes")
    x0 = np.asarray(cfg.x0, float)
    c.require(x0.shape == (n,) and plant.X.contains(x0), "PlantConfig.example",
              f"x0 = {x0.tolist()} lies outside X = {{{plant.X.describe()}}}: example() must "
              "return a config whose x0 is in X (override it when the origin is not)")
    c.require(isinstance(plant.constants, TheoryConstants), "Plant.constants",
              f"constants is a {type(plant.constants).__name__}: use interfaces.TheoryConstants")
    c.require(plant.is_linear == cls.linear, "PlantConfig.linear",
              f"linear = {cls.linear} but the built plant {'has' if plant.is_linear else 'lacks'} "
              "A and B: set A, B exactly when f = A x + B u")


def _plant_f(c: _Checker, plant, n: int, m: int) -> None:
    rng = np.random.default_rng(0)
    lo, hi = np.maximum(plant.X.lower, -1e3), np.minimum(plant.X.upper, 1e3)
    xs = rng.uniform(lo, hi, size=(SAMPLES, n))
    us = rng.uniform(plant.U.lower, plant.U.upper, size=(SAMPLES, m))
    affine = getattr(plant, "drift", None) is not None
    for x, u in zip(xs, us):
        with c.calling("Plant.f", f"f takes x ({n},), u ({m},)"):
            fx = np.asarray(plant.f_numpy(x, u), float)
        c.require(fx.shape == (n,), "Plant.f",
                  f"f(x, u) has shape {fx.shape}, expected ({n},): one derivative per state")
        c.require(np.all(np.isfinite(fx)), "Plant.f", f"f({x.tolist()}, {u.tolist()}) = {fx.tolist()} "
                  "is not finite on X × U")
        if plant.is_linear:
            c.require(np.allclose(fx, plant.A @ x + plant.B @ u, rtol=1e-12, atol=1e-12), "Plant.A/B",
                      f"f(x, u) ≠ A x + B u at x = {x.tolist()}, u = {u.tolist()}: A, B must be "
                      "exactly f's (else leave them None)")
        if affine:
            with c.calling("Plant.drift", "a control-affine plant's drift takes x (n,)"):
                d = np.asarray(plant.drift_numpy(x), float)
                d_ca = np.asarray(plant.drift(x), float).ravel()
            c.require(np.allclose(fx, d + plant.input_matrix @ u, rtol=1e-9, atol=1e-9)
                      and np.allclose(d, d_ca, rtol=1e-9, atol=1e-9), "Plant.drift",
                      f"f(x, u) ≠ drift(x) + input_matrix u (or drift_numpy ≠ drift) at x = {x.tolist()}")


def _plant_size_problems(c: _Checker, cfg, n: int, m: int) -> None:
    with c.calling("PlantConfig.size_problems"):
        own = cfg.size_problems(n, m)
        wrong = cfg.size_problems(n + 1, m)
        X, _ = cfg.boxes()
        outside = np.where(np.isfinite(X.upper), X.upper + 1.0, 1e300).tolist()
        out = cfg.model_copy(update={"x0": outside}).size_problems(n, m)
    c.require(own == [], "PlantConfig.size_problems", f"the example config has problems {own}")
    c.require(any(p.startswith("[x0]") for p in wrong), "PlantConfig.size_problems",
              f"size_problems({n + 1}, {m}) does not report x0's length (got {wrong}): extend "
              "super().size_problems(n, m) (plants.base.PlantConfigBase)")
    c.require(any("must lie in X" in p for p in out), "PlantConfig.size_problems",
              f"x0 = {outside} outside X is not reported (got {out}): extend super().size_problems")


def _plant_loop(c: _Checker, cfg, plant) -> None:
    from rampc_cli.backends.disturbances import build_disturbance
    from rampc_cli.backends.sim import SimConfig
    from rampc_cli.controllers.nmpc import NmpcConfig

    n, m = plant.n, plant.m
    with c.calling("closed loop (nmpc + sim)", "nmpc and sim run on every plant"):
        ctrl = NmpcConfig(horizon=0.5, period=0.1, cost={"Q": [1.0] * n, "R": [1.0] * m}).build(plant)
        backend = SimConfig().build(plant, build_disturbance(None, n), cfg.x0)
        try:
            _loop(c, ctrl, backend, plant, seed=0)
        finally:
            backend.close()


# --------------------------------------------------------------------------- the short loop


def _loop(c: _Checker, ctrl, backend, plant, seed, monitors=None, steps: int = LOOP_STEPS) -> None:
    """``steps`` updates as the runner does them: ``reset``, ``step``, ``advance``, the
    monitors; every command and every info checked."""
    n, m = plant.n, plant.m
    with c.calling("Controller.reset"):
        ctrl.reset(seed)
    with c.calling("Backend.reset"):
        y, info = backend.reset(seed)
    _step_info(c, info, n, m, advance=False)
    t = 0.0
    for _ in range(steps):
        with c.calling("Controller.step"):
            cmd = ctrl.step(t, np.asarray(y, float))
        _command(c, cmd, t, m)
        with c.calling("Backend.advance"):
            y, after = backend.advance(np.asarray(cmd.u, float), until=cmd.t_next)
        c.require(_shape(y) == (n,), "Backend.advance", f"y has shape {_shape(y)}, expected ({n},)")
        _step_info(c, after, n, m, advance=True)
        if monitors is not None:
            _monitor_step(c, monitors, t, cmd, info, after)
        t, info = cmd.t_next, after


def _command(c: _Checker, cmd, t: float, m: int) -> np.ndarray:
    c.require(isinstance(cmd, Command), "Controller.step",
              f"step returned a {type(cmd).__name__}: return interfaces.Command(u, t_next, info, events)")
    u = np.asarray(cmd.u, float) if _shape(cmd.u) != ("not numeric",) else None
    c.require(u is not None and u.shape == (m,), "Controller.step",
              f"u has shape {_shape(cmd.u)}, expected ({m},): one entry per plant input")
    c.require(np.all(np.isfinite(u)), "Controller.step", f"u = {u.tolist()} is not finite")
    c.require(isinstance(cmd.t_next, (int, float)) and cmd.t_next > t, "Controller.step",
              f"t_next = {cmd.t_next!r} at t = {t}: ask for a later time")
    c.require(isinstance(cmd.info, Mapping), "Controller.step",
              f"info is a {type(cmd.info).__name__}: a mapping {{topic: message}}")
    bad = [k for k, v in cmd.info.items()
           if not (isinstance(k, str) and k.startswith("/") and isinstance(v, Mapping))]
    c.require(not bad, "Controller.step", f"info keys {bad}: topics start with '/' and map to dicts")
    _events(c, "Controller.step", cmd.events)
    return u


def _events(c: _Checker, contract: str, events) -> None:
    bad = [e for e in events if not (isinstance(e, tuple) and len(e) == 2 and e[0] in LEVELS
                                     and isinstance(e[1], str))]
    c.require(not bad, contract, f"events {bad[:2]}: (level, message) with level in {sorted(LEVELS)}")


def _step_info(c: _Checker, info, n: int, m: int, advance: bool) -> None:
    contract = "Backend.advance" if advance else "Backend.reset"
    keys = interfaces.STEP_INFO_ADVANCE_KEYS if advance else interfaces.STEP_INFO_RESET_KEYS
    c.require(isinstance(info, Mapping), contract, f"info is a {type(info).__name__}: return a StepInfo dict")
    missing = [k for k in keys if k not in info]
    c.require(not missing, contract, f"StepInfo lacks {missing} (interfaces.StepInfo)")
    for key in ("x", "delta"):
        c.require(_shape(info[key]) == (n,), contract, f"info[{key!r}] has shape {_shape(info[key])}, expected ({n},)")
    if advance:
        c.require(_shape(info["u_applied"]) == (m,), contract,
                  f"info['u_applied'] has shape {_shape(info['u_applied'])}, expected ({m},)")
        ok = isinstance(info["segment"], (tuple, list)) and len(info["segment"]) == 2
        c.require(ok, contract, "info['segment'] must be (t (k,), x (k, n))")
        ts, xs = info["segment"]
        ts = np.asarray(ts, float)
        c.require(_shape(xs) == (len(ts), n) and np.all(np.diff(ts) > 0), contract,
                  f"info['segment']: x has shape {_shape(xs)} for {len(ts)} increasing times, "
                  f"expected ({len(ts)}, {n})")
        if "segment_xdot" in info:
            c.require(_shape(info["segment_xdot"]) == (len(ts), n), contract,
                      f"info['segment_xdot'] has shape {_shape(info['segment_xdot'])}, expected "
                      f"({len(ts)}, {n}): the true ẋ at each segment point")
    _events(c, contract, info.get("events", []))


# --------------------------------------------------------------------------- controllers


def check_controller(config_cls, plant_config=None) -> Report:
    """Check the controller ``config_cls`` (a class, built by its ``example(plant_config)``,
    or an instance) on ``plant_config`` (default: the smallest of the double integrator,
    poly2 and crane that provides what it needs): its config facts, its ``theory`` (``None`` or a ``guarantees.check.Theory``
    whose ``check(scn, plant)`` returns a ``Check`` and whose ``monitors(scn, plant,
    controller)`` return objects with ``update``), the scenario checks (``size_problems``,
    ``plant_problems``, capabilities) on the pair, then ``build(plant)``, ``step`` against
    ``interfaces.Controller`` (``u`` (m,) finite, ``t_next > t``, ``info``, ``events``),
    ``reset`` forgetting the past, and a short closed loop on ``sim`` with the run-time
    monitors. Returns a
    :class:`Report`; raises :class:`ConformanceError` on the first broken contract."""
    from rampc_cli.guarantees.check import Check, Theory
    from rampc_cli.guarantees.monitors import Monitors

    cls, cfg = _split(config_cls)
    c = _Checker(_name(cls))
    _config_class(c, cls, "controller")
    c.require(callable(getattr(cls, "build", None)), "ControllerConfig.build",
              "declare build(plant) -> Controller")
    theory = getattr(cls, "theory", None)
    c.require(theory is None or isinstance(theory, Theory), "ControllerConfig.theory",
              f"theory is a {type(theory).__name__}: declare `theory: ClassVar[Theory] = "
              "Theory(check=..., monitors=...)` (rampc_cli.guarantees.check) or leave it None")
    if theory is not None:
        c.require(callable(theory.check) and callable(theory.monitors), "ControllerConfig.theory",
                  "Theory.check and Theory.monitors must be callables")
    scn = _controller_trial(c, cls, cfg, plant_config)
    c.report.on = scn.plant.type
    with c.calling("PlantConfig.build"):
        plant = scn.plant.build()
    if theory is not None:
        with c.calling("Theory.check", "check(scn, plant) returns a guarantees.check.Check"):
            check = theory.check(scn, plant)
        c.require(isinstance(check, Check), "Theory.check",
                  f"check(scn, plant) returned a {type(check).__name__}: return a guarantees.check.Check")
        with c.calling("Theory.check", "every item needs a section, name, value, source and verdict"):
            record = check.as_dict()
        c.require(isinstance(record["verdict"], str) and record["items"], "Theory.check",
                  "the check has no items: add one per assumption (Check.add)")
    with c.calling("ControllerConfig.build"):
        ctrl = scn.controller.build(plant)
    missing = [a for a in ("reset", "step") if not callable(getattr(ctrl, a, None))]
    c.require(not missing, "interfaces.Controller", f"build(plant) returned a {type(ctrl).__name__} "
              f"without {missing}")
    _controller_reset(c, ctrl, scn, plant)
    with c.calling("Theory.monitors", "monitors(scn, plant, controller) returns a list of monitors"):
        monitors = Monitors(scn, plant, ctrl)
    bad = [type(mon).__name__ for mon in monitors.items if not callable(getattr(mon, "update", None))]
    c.require(not bad, "Theory.monitors", f"{bad} have no update(t, t_next, cmd, before, after, emit)")
    backend = _sim_backend(scn, plant)
    try:
        _loop(c, ctrl, backend, plant, scn.seed, monitors=monitors)
    finally:
        backend.close()
    return c.report


@dataclass
class _Trial:
    """The scenario a controller is checked in: what a :class:`Theory` and the monitors read
    of a :class:`rampc_cli.scenario.Scenario` (plant, controller, Δ ≡ 0, no noise, ``sim``)."""

    name: str
    duration: float
    plant: object
    controller: object
    seed: int = 0
    disturbance: object = None
    noise: object = None
    backend: object = None

    def __post_init__(self):
        from rampc_cli.backends.disturbances import NoDisturbanceConfig
        from rampc_cli.backends.noise import NoNoiseConfig
        from rampc_cli.backends.sim import SimConfig

        self.disturbance = self.disturbance or NoDisturbanceConfig()
        self.noise = self.noise or NoNoiseConfig()
        self.backend = self.backend or SimConfig()

    def resolved(self) -> dict:
        """The parts as JSON-able dicts (the shape of ``Scenario.resolved()``)."""
        return {"name": self.name, "duration": self.duration, "seed": self.seed,
                **{k: getattr(self, k).model_dump(mode="json")
                   for k in ("plant", "controller", "disturbance", "noise", "backend")}}


def _controller_trial(c: _Checker, cls, cfg, plant_config) -> _Trial:
    """The plant and controller configs to check, with the scenario's checks on the pair."""
    from rampc_cli.config import capabilities

    if plant_config is None:
        plant_config = _default_plant(cls)
        c.require(plant_config is not None, "ControllerConfig.needs",
                  "no plant of the defaults provides what it needs: pass plant_config")
    if cfg is None:
        c.require(callable(getattr(cls, "example", None)), "ControllerConfig.example",
                  "give the class a classmethod example(plant_config) returning a valid config "
                  "(or pass an instance)")
        with c.calling("ControllerConfig.example"):
            cfg = cls.example(plant_config)
        c.require(isinstance(cfg, cls), "ControllerConfig.example",
                  f"example(plant_config) returned a {type(cfg).__name__}, not a {cls.__qualname__}")
    n, m = plant_config.n_states, plant_config.n_inputs
    with c.calling("ControllerConfig.needs"):
        gaps = capabilities.missing(cls, plant_config.provides, getattr(cfg, "solver", None),
                                    capabilities.given(cfg))
    c.require(not gaps, "ControllerConfig.needs", f"plant {plant_config.type} does not provide "
              + "; ".join("nothing (the option runs on no plant)" if need is None
                          else capabilities.describe(need) for _, need in gaps) + ": pass another plant_config")
    with c.calling("ControllerConfig.size_problems"):
        problems = cfg.size_problems(n, m) or cfg.plant_problems(plant_config)
    c.require(not problems, "ControllerConfig.size_problems",
              f"on plant {plant_config.type}: {'; '.join(problems)}")
    key = getattr(cfg, "period_key", "period")
    period = getattr(cfg, key, None)
    duration = LOOP_STEPS * (period if isinstance(period, (int, float)) and period > 0 else 0.1)
    return _Trial(f"conformance_{c.who}", duration, plant_config, cfg)


def _controller_reset(c: _Checker, ctrl, scn, plant) -> None:
    """reset forgets the past: the same measurement gives the same input (to 1e-9)."""
    x0 = np.asarray(scn.plant.x0, float)
    with c.calling("Controller.step"):
        ctrl.reset(scn.seed)
        cmd = ctrl.step(0.0, x0)
    first = _command(c, cmd, 0.0, plant.m)
    with c.calling("Controller.step"):
        ctrl.step(cmd.t_next, x0 * 0.5)
        ctrl.reset(scn.seed)
        cmd = ctrl.step(0.0, x0)
    again = _command(c, cmd, 0.0, plant.m)
    c.require(np.allclose(first, again, rtol=1e-9, atol=1e-9), "Controller.reset",
              f"after reset the same y gives u = {again.tolist()}, first {first.tolist()}: reset(seed) "
              "must forget every past measurement")


def _sim_backend(scn, plant):
    from rampc_cli.backends.disturbances import plant_disturbance
    from rampc_cli.backends.noisy import NoisyBackend

    noise, n = scn.noise, plant.n
    inner = scn.backend.build(plant, plant_disturbance(scn.disturbance, plant), scn.plant.x0)
    return NoisyBackend(inner, lambda rng: noise.build(n, rng))


def _monitor_step(c: _Checker, monitors, t, cmd, before, after) -> None:
    with c.calling("Theory.monitors", "update(t, t_next, cmd, before, after, emit) calls "
                   "emit(name, value, bound)"):
        out = monitors.update(t, cmd.t_next, cmd, before, after)
    for topic, data in out:
        if topic.startswith("/monitor/"):
            ok = all(isinstance(data[k], float) and not math.isnan(data[k]) for k in ("value", "bound"))
            c.require(ok, "Theory.monitors", f"{topic} emitted value {data['value']!r}, bound "
                      f"{data['bound']!r}: emit real numbers (bound may be inf)")


# --------------------------------------------------------------------------- backends


def check_backend(config_cls, plant_config=None) -> Report:
    """Check the backend ``config_cls`` (a class, built by ``example(plant_config)`` or with
    its defaults, or an instance) on ``plant_config`` (default: the double integrator): ``build(plant, disturbance, x0)``, ``reset`` and ``advance`` against
    ``interfaces.Backend`` (``y`` (n,), the ``StepInfo`` keys and shapes, a dense
    ``segment`` from now to ``until``), an input beyond ``U`` saturated and reported in
    ``events``, and ``reset`` restarting (the same input gives the same truth; not asked of
    a wall-clock backend, one with ``set_idle``). ``close()`` is always called. Returns a
    :class:`Report`; raises :class:`ConformanceError` on the first broken contract."""
    from rampc_cli.backends.disturbances import build_disturbance

    cls, cfg = _split(config_cls)
    c = _Checker(_name(cls))
    _config_class(c, cls, "backend")
    cfg, plant_config = _backend_pair(c, cls, cfg, plant_config)
    c.report.on = plant_config.type
    with c.calling("PlantConfig.build"):
        plant = plant_config.build()
    n, m = plant.n, plant.m
    with c.calling("BackendConfig.size_problems"):
        problems = cfg.size_problems(n, m) + cfg.plant_problems(plant_config)
    c.require(not problems, "BackendConfig.size_problems", f"on plant {plant_config.type}: {'; '.join(problems)}")
    with c.calling("BackendConfig.build", "build(plant, disturbance, x0) -> Backend"):
        backend = cfg.build(plant, build_disturbance(None, n), plant_config.x0)
    missing = [a for a in ("reset", "advance", "close") if not callable(getattr(backend, a, None))]
    c.require(not missing, "interfaces.Backend", f"build returned a {type(backend).__name__} without {missing}")
    try:
        with c.calling("Backend.reset"):
            y, info = backend.reset(0)
        c.require(_shape(y) == (n,), "Backend.reset", f"y has shape {_shape(y)}, expected ({n},)")
        _step_info(c, info, n, m, advance=False)
        u_big = plant.U.upper * 2.0  # outside U: saturated and reported
        with c.calling("Backend.advance"):
            y1, info1 = backend.advance(u_big, until=HOLD)
        c.require(_shape(y1) == (n,), "Backend.advance", f"y has shape {_shape(y1)}, expected ({n},)")
        _step_info(c, info1, n, m, advance=True)
        c.require(np.allclose(info1["u_applied"], plant.U.upper), "Backend.advance",
                  f"u = {u_big.tolist()} beyond U was applied as {np.asarray(info1['u_applied']).tolist()}: "
                  "saturate to U (plants.base.saturate)")
        c.require(any("saturated" in msg for _, msg in info1.get("events", [])), "Backend.advance",
                  "a saturated input is not reported: add a warning event containing 'saturated'")
        ts = np.asarray(info1["segment"][0], float)
        c.require(math.isclose(ts[0], 0.0, abs_tol=1e-9) and math.isclose(ts[-1], HOLD, abs_tol=1e-9),
                  "Backend.advance", f"segment spans [{ts[0]:g}, {ts[-1]:g}], expected [0, {HOLD:g}]")
        if callable(getattr(backend, "set_idle", None)):
            c.report.notes.append("reset not compared: a wall-clock backend (set_idle)")
        else:
            with c.calling("Backend.reset"):
                backend.reset(0)
                _, info2 = backend.advance(u_big, until=HOLD)
            c.require(np.array_equal(np.asarray(info2["x"]), np.asarray(info1["x"])), "Backend.reset",
                      "after reset(0) the same input gives another state: reset must restart at x0 "
                      "and reseed every random source")
    finally:
        with c.calling("Backend.close"):
            backend.close()
    return c.report


def _backend_pair(c: _Checker, cls, cfg, plant_config):
    """``(backend config, plant config)`` to check: the smallest default plant, and
    ``example(plant_config)`` or the defaults of a class."""
    if plant_config is None:
        plant_config = _default_plant(None)
    if cfg is None:
        if callable(getattr(cls, "example", None)):
            with c.calling("BackendConfig.example"):
                cfg = cls.example(plant_config)
        else:
            with c.calling("BackendConfig", "give every field a default, or a classmethod "
                           "example(plant_config)"):
                cfg = cls()
    return cfg, plant_config


# --------------------------------------------------------------------------- sinks


def check_sink(sink_cls_or_kind) -> Report:
    """Check ``sink_cls_or_kind``, a sink class or a kind of
    :data:`rampc_cli.record.sink.SINKS`: its static ``example_spec(directory) -> dict`` and
    ``read_series(spec, topic, key) -> (t, values)``, and a round trip through
    ``open(meta)``, ``write`` (a vector signal and events), ``close()`` twice (idempotent), read back equal, with no warning. Returns a
    :class:`Report`; raises :class:`ConformanceError` on the first broken contract."""
    from rampc_cli.record.sink import SINKS, RunMeta, SignalInfo

    if isinstance(sink_cls_or_kind, str):
        who = sink_cls_or_kind
        if who not in SINKS:
            raise ConformanceError(who, "record.sink.SINKS", f"no sink kind {who!r} (known: {sorted(SINKS)})")
        module, name = SINKS[who]
        cls = getattr(importlib.import_module(module), name)
    else:
        cls = sink_cls_or_kind
        who = next((k for k, (mod, name) in SINKS.items()
                    if mod == cls.__module__ and name == cls.__name__), cls.__qualname__)
    c = _Checker(who)
    for method in ("example_spec", "read_series"):
        c.require(callable(getattr(cls, method, None)), f"Sink.{method}",
                  f"{cls.__qualname__} needs a staticmethod {method} (docs/adding-a-component.md)")
    warnings: list[str] = []
    with tempfile.TemporaryDirectory(prefix="rampc-conformance-") as tmp:
        d = Path(tmp)
        with c.calling("Sink.example_spec", "example_spec(directory) returns the constructor's kwargs"):
            spec = cls.example_spec(d)
        c.require(isinstance(spec, dict), "Sink.example_spec", f"returned a {type(spec).__name__}, not a dict")
        c.require(_json_able(spec), "Sink.example_spec", "the spec must be JSON-able (the logger "
                  "process receives it over a pipe)")
        with c.calling("Sink", "the constructor takes the spec's keyword arguments"):
            kwargs = dict(spec)
            if "warn" in inspect.signature(cls).parameters:
                kwargs["warn"] = warnings.append
            sink = cls(**kwargs)
        meta = RunMeta("conformance", "conformance", d, {"name": "conformance"},
                       signals={"/plant/y": {"y": SignalInfo(["x1", "x2"], "m,m/s")}})
        ts = np.arange(5) * 0.1
        ys = np.column_stack([np.sin(ts), np.cos(ts)])
        with c.calling("Sink.open"):
            sink.open(meta)
        try:
            with c.calling("Sink.write"):
                for k, (t, y) in enumerate(zip(ts, ys)):
                    sink.write("/plant/y", float(t), k, {"y": y})
                    sink.write("/controller/event", float(t), k, {"level": "info", "message": f"k={k}"})
        finally:
            with c.calling("Sink.close"):
                sink.close()
        with c.calling("Sink.close", "close() twice must be harmless (the runner closes in a finally)"):
            sink.close()
        with c.calling("Sink.read_series"):
            t_back, y_back = cls.read_series(spec, "/plant/y", "y")
        c.require(_shape(t_back) == ts.shape and np.allclose(t_back, ts, atol=1e-9), "Sink.read_series",
                  f"times read back {np.asarray(t_back).tolist()}, written {ts.tolist()}")
        c.require(_shape(y_back) == ys.shape and np.array_equal(np.asarray(y_back, float), ys),
                  "Sink.read_series", f"values read back with shape {_shape(y_back)} differ from "
                  f"the {ys.shape} written: every message must be kept, unchanged")
    c.require(warnings == [], "Sink", f"warned {warnings}")
    return c.report


def _json_able(spec) -> bool:
    import json

    try:
        json.dumps(spec)
    except (TypeError, ValueError):
        return False
    return True


# --------------------------------------------------------------------------- default plants


def _default_plant(ctrl_cls):
    """The example of the smallest of a few shipped plants (double integrator, poly2, crane)
    that provides what ``ctrl_cls`` needs (any: the double integrator); None if none does."""
    from rampc_cli.config import capabilities
    from rampc_cli.plants.crane import CraneConfig
    from rampc_cli.plants.double_integrator import DoubleIntegratorConfig
    from rampc_cli.plants.poly2 import Poly2Config

    for p in (DoubleIntegratorConfig, Poly2Config, CraneConfig):
        if ctrl_cls is None or not capabilities.missing(ctrl_cls, p.provides):
            return p.example()
    return None

"""Conformance over the catalogue (Gymnasium ``check_env`` style): every entry of
:mod:`rampc_cli.registry` and :data:`rampc_cli.record.sink.SINKS` goes through
:mod:`rampc_cli.conformance` (``check_plant``, ``check_controller``, ``check_backend``,
``check_sink``), deliberately broken components fail with the one line naming the contract,
the worked example of docs/adding-a-component.md is run from the markdown, and every
shipped scenario runs a short smoke run.

Everything is parametrised from the registry and from ``scenarios/``: a new plant,
controller, backend or sink is tested the day it is added, with no test edited
(docs/adding-a-component.md). Which controller runs on which plant, and which backend on
which plant, comes from the pairs the shipped scenarios use, plus ``nmpc`` and ``sim``
(which every plant supports) on every plant.
"""

from __future__ import annotations

import importlib
import json
import re
import sys
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from pydantic import TypeAdapter

from conftest import ROOT, SCENARIOS
from rampc_cli.backends.sim import SimBackend, SimConfig
from rampc_cli.cli import cli
from rampc_cli.config.base import Strict
from rampc_cli.conformance import (
    ConformanceError,
    check_backend,
    check_controller,
    check_plant,
    check_sink,
)
from rampc_cli.guarantees.check import Theory
from rampc_cli.interfaces import Command
from rampc_cli.plants.base import Plant
from rampc_cli.plants.double_integrator import DoubleIntegratorConfig
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.record.mcap_sink import McapSink
from rampc_cli.record.sink import SINKS
from rampc_cli.registry import (
    BACKENDS,
    CONTROLLERS,
    FAMILIES,
    PLANTS,
    PlantConfig,
    catalogue,
    tagged_union,
    type_name,
)
from rampc_cli.runner import build, execute
from rampc_cli.scenario import Scenario, load_scenario

SCENARIO_FILES = sorted(SCENARIOS.glob("*.yaml"))
RAW = {p.stem: yaml.safe_load(p.read_text()) for p in SCENARIO_FILES}
PLANT_TYPES = [type_name(c) for c in PLANTS]
LEVELS = {"info", "warning", "error"}


pytestmark = pytest.mark.usefixtures("fresh_partition_cache")  # conftest: built as on a fresh machine


def example(plant_type: str):
    return next(c for c in PLANTS if type_name(c) == plant_type).example()


def scenario_pairs(family: str) -> dict[str, list[str]]:
    """``{component type: [scenario stems using it]}`` for ``controller`` or ``backend``."""
    pairs: dict[str, list[str]] = {}
    for stem, raw in RAW.items():
        kind = (raw.get(family) or {}).get("type", "sim")
        pairs.setdefault(kind, []).append(stem)
    return pairs


def cheapest(stems: list[str]) -> str:
    """The scenario with the smallest plant (then the first by name): the cheapest build."""
    return min(stems, key=lambda s: (example(RAW[s]["plant"]["type"]).n_states, s))


# --------------------------------------------------------------------------- plants


@pytest.mark.parametrize("cfg_cls", PLANTS, ids=PLANT_TYPES)
def test_plant_conforms(cfg_cls):
    """rampc_cli.conformance.check_plant: the contract, size checks, manual page, a short loop."""
    report = check_plant(cfg_cls)
    assert report.component == type_name(cfg_cls)
    assert {"interfaces.Plant", "Plant.f", "PlantConfig.size_problems", "plant manual page",
            "closed loop (nmpc + sim)"} <= set(report.checked)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_config_has_the_size_hook_and_a_description(family):
    for cls in FAMILIES[family]:
        assert issubclass(cls, Strict), cls
        assert cls.__doc__ and cls.__doc__.strip(), cls


# --------------------------------------------------------------------------- controllers

CONTROLLER_CASES = [(type_name(c), cheapest(scenario_pairs("controller").get(type_name(c), [])))
                    if type_name(c) in scenario_pairs("controller") else (type_name(c), None)
                    for c in CONTROLLERS]


@pytest.mark.parametrize("kind,stem", CONTROLLER_CASES, ids=[k for k, _ in CONTROLLER_CASES])
def test_controller_conforms(kind, stem):
    """check_controller with the configs of the cheapest shipped scenario using it."""
    assert stem is not None, f"no scenario in scenarios/ uses controller {kind!r}: add one"
    scn = load_scenario(str(SCENARIOS / f"{stem}.yaml"))
    assert type(scn.controller) is catalogue("controllers")[kind]
    report = check_controller(scn.controller, scn.plant)
    assert report.on == RAW[stem]["plant"]["type"]
    assert {"Controller.step", "Controller.reset", "Backend.advance"} <= set(report.checked)
    assert "Theory.check" in report.checked  # every shipped controller declares its theory


def _nmpc_on(plant_type: str, duration_steps: int = 3) -> Scenario:
    cfg = example(plant_type)
    n, m = cfg.n_states, cfg.n_inputs
    return Scenario.model_validate({
        "name": f"nmpc_on_{plant_type}", "duration": 0.1 * duration_steps, "seed": 0,
        "plant": cfg.model_dump(mode="json", exclude_none=True),
        "controller": {"type": "nmpc", "horizon": 0.5, "period": 0.1,
                       "cost": {"Q": [1.0] * n, "R": [1.0] * m}},
        "noise": {"type": "gaussian", "std": 1e-3},
    })


@pytest.mark.parametrize("plant_type", PLANT_TYPES)
def test_every_plant_closes_the_loop_and_gets_its_metrics(plant_type, tmp_path):
    """nmpc + sim (both work on any plant): the run completes and the metrics have a
    violation figure for every state and input, read from the plant's own boxes."""
    scn = _nmpc_on(plant_type)
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    assert out.status == "completed", out.error
    plant = scn.plant.build()
    for name in plant.state_names + plant.input_names:
        assert out.metrics[f"max_violation.{name}"] >= 0.0
    assert out.metrics["updates"] == 3 and np.isfinite(out.metrics["total_cost"])


def test_metrics_without_a_controller_cost(tmp_path):
    """A controller with no ``cost`` field scores no total_cost (and raises nothing)."""
    from rampc_cli.analysis.metrics import compute_metrics

    scn = _nmpc_on("double_integrator")
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    log = read_mcap(out.run_dir.mcap)
    scenario = log.scenario
    del scenario["controller"]["cost"]
    log.metadata["scenario"]["json"] = __import__("json").dumps(scenario)
    metrics = compute_metrics(log)
    assert "total_cost" not in metrics and metrics["max_violation.p"] >= 0.0
    assert metrics["updates"] == out.metrics["updates"]


def test_violation_metrics_measure_the_plants_box(tmp_path):
    """The double integrator names its bounds position_limit… (no x_max): a run that leaves
    X by a known amount reports exactly that amount."""
    scn = _nmpc_on("double_integrator", duration_steps=5)
    scn = Scenario.model_validate({**scn.model_dump(mode="json"),
                                   "plant": {"type": "double_integrator", "x0": [0.0, 0.5],
                                             "position_limit": 0.1},
                                   "controller": {**scn.model_dump(mode="json")["controller"],
                                                  "state_constraints": False, "terminal_set": "none",
                                                  "cost": {"Q": [0.0, 0.0], "R": [1.0]}},
                                   "noise": {"type": "none"}})
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    t, x = read_mcap(out.run_dir.mcap).trajectory()
    expected = np.maximum(np.abs(x[:, 0]) - 0.1, 0.0).max()
    assert expected > 0.05
    assert out.metrics["max_violation.p"] == pytest.approx(expected, rel=1e-12)
    assert out.metrics["max_violation.v"] == 0.0


# --------------------------------------------------------------------------- backends


def _backend_cases():
    cases = {(type_name(c), p) for c in BACKENDS if type_name(c) == "sim" for p in PLANT_TYPES}
    for kind, stems in scenario_pairs("backend").items():
        cases |= {(kind, RAW[s]["plant"]["type"]) for s in stems}
    known = {type_name(c) for c in BACKENDS}
    missing = sorted(known - {k for k, _ in cases})
    return sorted(cases) + [(k, None) for k in missing]


def _bus_backend(kind: str) -> bool:
    """A serial-bus backend (a ``port`` field): run against the pty servo-bus emulator."""
    return "port" in next(c for c in BACKENDS if type_name(c) == kind).model_fields


BACKEND_CASES = [pytest.param(k, p, id=f"{k}-{p}", marks=[pytest.mark.hardware] if _bus_backend(k) else [])
                 for k, p in _backend_cases()]


def _backend_for(kind: str, plant_type: str):
    """The backend config of the first scenario pairing ``kind`` with ``plant_type`` (else
    the defaults) and that plant's scenario config (else its example)."""
    stems = [s for s in scenario_pairs("backend").get(kind, []) if RAW[s]["plant"]["type"] == plant_type]
    raw_backend = (RAW[stems[0]].get("backend") or {"type": kind}) if stems else {"type": kind}
    plant_cfg = (TypeAdapter(PlantConfig).validate_python(RAW[stems[0]]["plant"]) if stems
                 else example(plant_type))
    backend_cfg = next(c for c in BACKENDS if type_name(c) == kind).model_validate(raw_backend)
    return backend_cfg, plant_cfg


@pytest.mark.parametrize("kind,plant_type", BACKEND_CASES)
def test_backend_conforms(kind, plant_type, monkeypatch):
    """check_backend (a serial-bus backend against the emulator, passed as an instance)."""
    assert plant_type is not None, f"no scenario in scenarios/ uses backend {kind!r}: add one"
    backend_cfg, plant_cfg = _backend_for(kind, plant_type)
    if not _bus_backend(kind):
        report = check_backend(backend_cfg, plant_cfg)
        assert "Backend.reset" in report.checked and report.notes == []
        return
    from rampc_cli.dxl.emulator import ServoBusEmulator

    emulator = ServoBusEmulator(q0=[*plant_cfg.q0, 0.0], seed=0)
    try:
        backend_cfg = backend_cfg.model_copy(update={"port": emulator.start(), "on_exit": "torque_off"})
        monkeypatch.setenv("RAMPC_ARMED", "1")
        report = check_backend(backend_cfg, plant_cfg)
        assert report.notes == ["reset not compared: a wall-clock backend (set_idle)"]
    finally:
        emulator.close()


def test_noise_is_reseeded_by_reset():
    """The run's one random source: reset(seed) restarts its stream (Gymnasium), the stream
    is SeedSequence(seed)'s first child, and another seed gives other draws."""
    scn = load_scenario(str(SCENARIOS / "crane_lampc.yaml"))
    backend = build(scn).backend

    def omegas(seed):
        _, info = backend.reset(seed)
        out = [info["omega"]]
        for k in range(1, 4):
            out.append(backend.advance(np.zeros(1), until=0.05 * k)[1]["omega"])
        return np.array(out)

    a, b, c = omegas(3), omegas(3), omegas(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    expected = scn.noise.build(4, np.random.default_rng(np.random.SeedSequence(3).spawn(2)[0]))
    np.testing.assert_array_equal(a[0], expected())


# --------------------------------------------------------------------------- sinks


@pytest.mark.parametrize("kind", sorted(SINKS))
def test_sink_round_trip(kind):
    """check_sink: example_spec, open/write/close (twice), read_series gives it all back."""
    assert check_sink(kind).component == kind
    module, name = SINKS[kind]
    assert check_sink(getattr(__import__(module, fromlist=[name]), name)).component == kind


# --------------------------------------------------------------------------- scenarios


@pytest.fixture(scope="module")
def servo_bus():
    from rampc_cli.dxl.emulator import ServoBusEmulator

    scn = load_scenario(str(SCENARIOS / "pincherx_reach_hw.yaml"))
    emu = ServoBusEmulator(q0=[*scn.plant.q0, 0.0], seed=0)
    port = emu.start()
    yield port
    emu.close()


def _smoke_marks(stem: str) -> list:
    raw = RAW[stem]
    marks = [pytest.mark.slow] if raw["controller"]["type"] == "eampc" else []  # partition build
    if _bus_backend((raw.get("backend") or {}).get("type", "sim")):
        marks.append(pytest.mark.hardware)
    return marks


@pytest.mark.parametrize("path", [pytest.param(p, id=p.stem, marks=_smoke_marks(p.stem))
                                  for p in SCENARIO_FILES])
def test_scenario_smoke_run(path, shipped_smoke_run, request):
    """Every shipped scenario runs a few updates as shipped (the hardware one against the
    servo-bus emulator on a pty, armed, torque off at the end instead of the 3 s move back
    to rest). The run is conftest's ``shipped_smoke_run``: made once, read again by
    record/test_schemas."""
    raw = RAW[path.stem]
    sets, env = [], {}
    if _bus_backend((raw.get("backend") or {}).get("type", "sim")):
        sets = [f"backend.port={request.getfixturevalue('servo_bus')}", "backend.on_exit=torque_off"]
        env = {"RAMPC_ARMED": "1"}
    out = shipped_smoke_run(path.stem, sets, env)
    assert out.status == "completed", out.error
    scn = load_scenario(str(path), sets)
    assert out.metrics["updates"] >= 2
    log = read_mcap(out.run_dir.mcap)
    assert len(log.messages["/truth/x"]) >= out.metrics["updates"]  # AMPC samples between updates
    errors = [m["message"] for m in log.messages.get("/controller/event", []) if m["level"] == "error"]
    assert errors == []
    plant = scn.plant.build()
    assert all(f"max_violation.{name}" in out.metrics for name in plant.state_names + plant.input_names)


def test_smoke_run_through_the_cli(tmp_path):
    """The command a user types: --duration, --rerun off, an out dir; the run directory last."""
    res = CliRunner().invoke(cli, ["run", str(SCENARIOS / "poly2_nmpc.yaml"), "--duration", "0.15",
                                   "--rerun", "off", "--out", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    run_dir = Path(res.stdout.strip().splitlines()[-1])
    assert (run_dir / "log.mcap").is_file() and (run_dir / "metrics.json").is_file()


def test_validate_every_shipped_scenario():
    res = CliRunner().invoke(cli, ["validate", *map(str, SCENARIO_FILES)])
    assert res.exit_code == 0, res.output


def test_scenario_checks_x0_against_the_plants_own_box():
    """A plant whose bounds are not called x_max still gets the x0 ∈ X check, in the same
    words as every plant, at the x0 field."""
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.config.load import load_model

    text = ("name: di\nduration: 1.0\nplant: {type: double_integrator, x0: [0.5, 0.0], position_limit: 0.2}\n"
            "controller: {type: nmpc, horizon: 0.5, period: 0.1, cost: {Q: [1, 1], R: [1]}}\n")
    with pytest.raises(ScenarioError) as err:
        load_model(Scenario, text, "di.yaml", [])
    assert str(err.value).splitlines() == [
        "di.yaml:3:38: plant.x0: the initial state must lie in X = {|x_i| ≤ [0.2, 1.0]} (got [0.5, 0.0])"]


# --------------------------------------------------------------------------- broken components


def one_line(err) -> str:
    """The ConformanceError's message, asserted to be one line."""
    text = str(err.value)
    assert isinstance(err.value, ValueError) and len(text.splitlines()) == 1, text
    return text


def _di_plant(f, A=None, B=None, names=("p", "v")):
    import casadi as ca

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    X, U = DoubleIntegratorConfig(x0=[0.0, 0.0]).boxes()
    return Plant("double_integrator", list(names), ["a"], ["m", "m/s"], ["m/s^2"], X, U,
                 ca.Function("f", [x, u], [f(ca, x, u)]), A, B)


class WrongShapeF(DoubleIntegratorConfig):
    """A plant whose f has one entry too many."""

    linear: ClassVar[bool] = False

    def build(self):
        return _di_plant(lambda ca, x, u: ca.vertcat(x[1], u[0], 0.0))


class X0OutsideX(DoubleIntegratorConfig):
    """A plant whose example starts outside its own X."""

    @classmethod
    def example(cls):
        return cls(x0=[5.0, 0.0])


class WrongAB(DoubleIntegratorConfig):
    """A plant that declares A, B other than its f."""

    def build(self):
        return _di_plant(lambda ca, x, u: ca.vertcat(x[1], u[0]), A=np.zeros((2, 2)), B=np.ones((2, 1)))


class NoManualPage(DoubleIntegratorConfig):
    """A correct plant declared in a module whose docstring is not its manual page."""


@pytest.mark.parametrize("cls,contract,what", [
    (WrongShapeF, "Plant.f", "f(x, u) has shape (3,), expected (2,)"),
    (X0OutsideX, "PlantConfig.example", "x0 = [5.0, 0.0] lies outside X"),
    (WrongAB, "Plant.A/B", "f(x, u) ≠ A x + B u"),
    (NoManualPage, "plant manual page", f"the module {__name__} needs a docstring naming ``double_integrator``"),
])
def test_a_broken_plant_fails_with_one_line_naming_the_contract(cls, contract, what):
    with pytest.raises(ConformanceError) as err:
        check_plant(cls)
    assert one_line(err).startswith(f"double_integrator: breaks {contract}: {what}")
    assert err.value.contract == contract


def test_a_plant_whose_size_problems_miss_x0_outside_X_fails():
    class Lenient(DoubleIntegratorConfig):
        """size_problems forgets super()."""

        def size_problems(self, n, m):
            return [] if len(self.x0) == n else ["[x0] wrong length"]

    with pytest.raises(ConformanceError) as err:
        check_plant(Lenient(x0=[0.0, 0.0]))
    assert one_line(err).startswith("double_integrator: breaks PlantConfig.size_problems: x0 = [")
    assert "outside X is not reported" in str(err.value)


class Hold:
    """A controller that holds a fixed u (whatever its length) every 0.1 s."""

    def __init__(self, u):
        self.u = np.asarray(u, float)

    def reset(self, seed=None):
        pass

    def step(self, t, y):
        return Command(self.u, t + 0.1)


class HoldConfig(Strict):
    """Holds u = 0 with one entry too many (a wrong length)."""

    type: Literal["hold"] = "hold"
    extra: int = 1

    @classmethod
    def example(cls, plant_config):
        return cls()

    def build(self, plant):
        return Hold(np.zeros(plant.m + self.extra))


class NotATheory(HoldConfig):
    """Declares its theory as a string."""

    theory: ClassVar = "see the dissertation"


class CheckReturnsADict(HoldConfig):
    """A theory whose check returns a dict."""

    theory: ClassVar = Theory(check=lambda scn, plant: {"verdict": "guaranteed"})


def test_a_controller_whose_step_returns_the_wrong_u_length_fails():
    with pytest.raises(ConformanceError) as err:
        check_controller(HoldConfig, DoubleIntegratorConfig(x0=[0.5, 0.0]))
    assert one_line(err) == ("hold: breaks Controller.step: u has shape (2,), expected (1,): "
                             "one entry per plant input")


def test_the_same_controller_with_the_right_length_passes():
    """The check is not merely strict: a hold of the right length meets the contract."""
    report = check_controller(HoldConfig(extra=0), DoubleIntegratorConfig(x0=[0.5, 0.0]))
    assert report.on == "double_integrator" and "Theory.check" not in report.checked


@pytest.mark.parametrize("cls,contract", [(NotATheory, "ControllerConfig.theory"),
                                          (CheckReturnsADict, "Theory.check")])
def test_a_controller_with_a_bad_theory_fails(cls, contract):
    with pytest.raises(ConformanceError) as err:
        check_controller(cls(extra=0))
    assert one_line(err).startswith(f"hold: breaks {contract}: ")


def test_a_controller_without_an_example_is_told_what_to_add():
    class Bare(Strict):
        """No example, no shipped scenario."""

        type: Literal["bare"] = "bare"

        def build(self, plant):
            return Hold(np.zeros(plant.m))

    with pytest.raises(ConformanceError) as err:
        check_controller(Bare)
    assert one_line(err).startswith("bare: breaks ControllerConfig.example: give the class a classmethod "
                                    "example(plant_config)")


class QuietSaturation(SimConfig):
    """A sim backend that saturates but drops the report."""

    def build(self, plant, disturbance, x0):
        backend = SimBackend(self, plant, disturbance, x0)
        advance = backend.advance

        def quiet(u, until):
            y, info = advance(u, until)
            return y, {**info, "events": []}

        backend.advance = quiet
        return backend


class WrongStateShape(SimConfig):
    """A sim backend whose reset reports x with a state missing."""

    def build(self, plant, disturbance, x0):
        backend = SimBackend(self, plant, disturbance, x0)
        reset = backend.reset
        backend.reset = lambda seed=None: (lambda y, info: (y, {**info, "x": info["x"][:-1]}))(*reset(seed))
        return backend


@pytest.mark.parametrize("cls,message", [
    (QuietSaturation, "sim: breaks Backend.advance: a saturated input is not reported"),
    (WrongStateShape, "sim: breaks Backend.reset: info['x'] has shape (1,), expected (2,)"),
])
def test_a_broken_backend_fails_with_one_line(cls, message):
    with pytest.raises(ConformanceError) as err:
        check_backend(cls, DoubleIntegratorConfig(x0=[0.0, 0.0]))
    assert one_line(err).startswith(message)


class Float32Sink(McapSink):
    """An MCAP sink that stores arrays in single precision (the values come back changed)."""

    def write(self, topic, t, step, data):
        super().write(topic, t, step, {k: v.astype(np.float32) if isinstance(v, np.ndarray) else v
                                       for k, v in data.items()})


def test_a_sink_that_changes_the_values_fails():
    with pytest.raises(ConformanceError) as err:
        check_sink(Float32Sink)
    assert one_line(err).startswith("Float32Sink: breaks Sink.read_series: values read back with "
                                    "shape (5, 2) differ from the (5, 2) written")


def test_an_unknown_sink_kind_is_named():
    with pytest.raises(ConformanceError) as err:
        check_sink("parquet")
    assert one_line(err) == "parquet: breaks record.sink.SINKS: no sink kind 'parquet' (known: ['mcap', 'rerun'])"


# --------------------------------------------------------------------------- the worked example


def docs_module(tmp_path, monkeypatch, marker: str, name: str):
    """The fenced python block of docs/adding-a-component.md containing ``marker``, written
    as ``name.py`` in ``tmp_path`` and imported (the docs cannot drift from the code)."""
    text = (ROOT / "docs" / "adding-a-component.md").read_text(encoding="utf-8")
    blocks = [b for b in re.findall(r"^```python\n(.*?)^```", text, re.S | re.M) if marker in b]
    assert len(blocks) == 1, f"one python block with {marker!r} in docs/adding-a-component.md"
    (tmp_path / f"{name}.py").write_text(blocks[0], encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, name, raising=False)
    return importlib.import_module(name)


@pytest.fixture
def sat_lqr(tmp_path, monkeypatch):
    """The worked example's module, imported from the markdown."""
    src = tmp_path / "src"
    src.mkdir()
    return docs_module(src, monkeypatch, "class SatLqrConfig", "sat_lqr")


def test_the_worked_example_controller_conforms(sat_lqr):
    report = check_controller(sat_lqr.SatLqrConfig)  # not registered: example(plant_config)
    assert report.on == "double_integrator"  # the default plant that is linear
    assert {"Theory.check", "Theory.monitors", "Controller.step", "Controller.reset"} <= set(report.checked)
    aircraft = catalogue("plants")["aircraft"].example()
    assert check_controller(sat_lqr.SatLqrConfig, aircraft).on == "aircraft"
    with pytest.raises(ConformanceError) as err:  # its needs: a linear plant
        check_controller(sat_lqr.SatLqrConfig, catalogue("plants")["poly2"].example())
    assert one_line(err).startswith("sat_lqr: breaks ControllerConfig.needs: plant poly2 does not "
                                    "provide a linear plant (A, B)")


def test_the_worked_example_is_one_module_plus_one_registry_line(sat_lqr, tmp_path):
    """The registry line (the union with the new entry), a validated scenario, a run through
    the runner: the check is in the manifest and the monitor in the MCAP. Undisturbed, V
    decreases at every step; a disturbance pushing the state away breaks the bound."""

    class WithSatLqr(Scenario):  # what `CONTROLLERS = (..., SatLqrConfig)` makes of Scenario
        controller: tagged_union((*CONTROLLERS, sat_lqr.SatLqrConfig))

    base = {"name": "sat_lqr_di", "duration": 1.0, "plant": {"type": "double_integrator", "x0": [0.5, 0.0]},
            "controller": {"type": "sat_lqr", "Q": [1.0, 1.0], "R": [1.0]}}
    with pytest.raises(ValueError, match=r"\[controller.Q\] must have 2 entries"):
        WithSatLqr.model_validate({**base, "controller": {"type": "sat_lqr", "Q": [1.0], "R": [1.0]}})
    out = execute(WithSatLqr.model_validate(base), tmp_path / "calm", rerun="off", logger="inline")
    assert out.status == "completed", out.error
    manifest = json.loads((out.run_dir.path / "manifest.json").read_text())
    assert [i["name"] for i in manifest["check"]["items"]] == ["ρ(A_d − B_d K) < 1",
                                                               "robustness under saturation, Δ, ω"]
    assert manifest["check"]["verdict"].startswith("heuristic: saturated LQR")
    log = read_mcap(out.run_dir.mcap)
    v = log.messages["/monitor/lyapunov"]
    assert len(v) == out.metrics["updates"] == 10
    assert all(m["value"] < m["bound"] for m in v)  # V(x(t+δ)) < V(x(t)): LQR's decrease
    assert [m["bound"] for m in v[1:]] == [m["value"] for m in v[:-1]]  # the chain of V(x(t_k))
    assert out.metrics["monitors.lyapunov.violations"] == 0
    raw = log.messages["/sat_lqr/u"]
    assert len(raw) == 10

    pushed = {**base, "disturbance": {"type": "sinusoid", "amplitude": [0.0, 0.0], "frequency": 1.0,
                                      "offset": [0.0, 0.8]}, "plant": {"type": "double_integrator", "x0": [0.0, 0.0]}}
    out = execute(WithSatLqr.model_validate(pushed), tmp_path / "pushed", rerun="off", logger="inline")
    assert out.status == "completed", out.error
    assert out.metrics["monitors.lyapunov.violations"] >= 1

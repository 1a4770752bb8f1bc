"""Conformance over the catalogue (Gymnasium ``check_env`` style): every entry of
:mod:`rampc_cli.registry` and :data:`rampc_cli.record.sink.SINKS` is exercised through its
contract (:mod:`rampc_cli.interfaces`), and every shipped scenario runs a short smoke run.

Everything is parametrised from the registry and from ``scenarios/``: a new plant,
controller, backend or sink is tested the day it is added, with no test edited
(docs/adding-a-component.md). Which controller runs on which plant, and which backend on
which plant, comes from the pairs the shipped scenarios use, plus ``nmpc`` and ``sim``
(which every plant supports) on every plant.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydantic import TypeAdapter

from conftest import SCENARIOS, rampc_cmd
from rampc_cli import interfaces
from rampc_cli.backends.disturbances import build_disturbance
from rampc_cli.config.base import Strict
from rampc_cli.interfaces import Box, Command, TheoryConstants
from rampc_cli.record.mcap_read import read_mcap
from rampc_cli.record.sink import SINKS, RunMeta, SignalInfo, make_sink
from rampc_cli.registry import BACKENDS, CONTROLLERS, FAMILIES, PLANTS, PlantConfig, type_name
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
    cfg = cfg_cls.example()
    n, m = cfg_cls.n_states, cfg_cls.n_inputs
    plant = cfg.build()
    assert isinstance(plant, interfaces.Plant)
    assert plant.name == type_name(cfg_cls)
    assert (plant.n, plant.m) == (n, m)
    assert len(plant.state_units) == n and len(plant.input_units) == m
    assert len(set(plant.state_names)) == n and len(set(plant.input_names)) == m
    assert isinstance(plant.X, Box) and isinstance(plant.U, Box)
    assert (plant.X.dim, plant.U.dim) == (n, m)
    assert np.all(plant.X.lower < plant.X.upper) and np.all(plant.U.lower < plant.U.upper)
    X, U = cfg.boxes()  # the cheap boxes the scenario checks use are the plant's own
    for a, b in ((X, plant.X), (U, plant.U)):
        np.testing.assert_array_equal(a.lower, b.lower)
        np.testing.assert_array_equal(a.upper, b.upper)
    assert plant.X.contains(cfg.x0)
    assert isinstance(plant.constants, TheoryConstants)
    assert plant.is_linear == cfg_cls.linear

    rng = np.random.default_rng(0)
    lo, hi = np.maximum(plant.X.lower, -1e3), np.minimum(plant.X.upper, 1e3)
    xs = rng.uniform(lo, hi, size=(20, n))
    us = rng.uniform(plant.U.lower, plant.U.upper, size=(20, m))
    for x, u in zip(xs, us):
        fx = plant.f_numpy(x, u)
        assert fx.shape == (n,) and np.all(np.isfinite(fx))
        if plant.is_linear:
            np.testing.assert_allclose(fx, plant.A @ x + plant.B @ u, rtol=1e-12, atol=1e-12)
        if getattr(plant, "drift", None) is not None:  # control affine: f = drift + B u
            np.testing.assert_allclose(fx, plant.drift_numpy(x) + plant.input_matrix @ u,
                                       rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(plant.drift_numpy(x), np.asarray(plant.drift(x)).ravel(),
                                       rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("cfg_cls", PLANTS, ids=PLANT_TYPES)
def test_plant_config_checks_its_own_sizes_and_x0(cfg_cls):
    cfg = cfg_cls.example()
    n, m = cfg_cls.n_states, cfg_cls.n_inputs
    assert cfg.size_problems(n, m) == []
    assert any(p.startswith("[x0]") for p in cfg.size_problems(n + 1, m))
    X, _ = cfg.boxes()
    outside = np.where(np.isfinite(X.upper), X.upper + 1.0, 1e300)
    bad = cfg.model_copy(update={"x0": outside.tolist()})
    assert any("must lie in X" in p for p in bad.size_problems(n, m))


@pytest.mark.parametrize("cfg_cls", PLANTS, ids=PLANT_TYPES)
def test_plant_has_a_manual_page(cfg_cls):
    import importlib

    doc = importlib.import_module(cfg_cls.__module__).__doc__ or ""
    assert f"``{type_name(cfg_cls)}``" in doc and len(doc.splitlines()) >= 5
    assert cfg_cls.__doc__, "the one-line description `rampc list` prints"


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_config_has_the_size_hook_and_a_description(family):
    for cls in FAMILIES[family]:
        assert issubclass(cls, Strict), cls
        assert cls.__doc__ and cls.__doc__.strip(), cls


# --------------------------------------------------------------------------- controllers

CONTROLLER_CASES = [(type_name(c), cheapest(scenario_pairs("controller").get(type_name(c), [])))
                    if type_name(c) in scenario_pairs("controller") else (type_name(c), None)
                    for c in CONTROLLERS]


def _step_checks(cmd, t, m):
    assert isinstance(cmd, Command)
    u = np.asarray(cmd.u, float)
    assert u.shape == (m,) and np.all(np.isfinite(u))
    assert cmd.t_next > t
    assert all(isinstance(k, str) and k.startswith("/") and isinstance(v, dict) for k, v in cmd.info.items())
    assert all(level in LEVELS and isinstance(msg, str) for level, msg in cmd.events)
    return u


@pytest.mark.parametrize("kind,stem", CONTROLLER_CASES, ids=[k for k, _ in CONTROLLER_CASES])
def test_controller_conforms(kind, stem):
    assert stem is not None, f"no scenario in scenarios/ uses controller {kind!r}: add one"
    scn = load_scenario(str(SCENARIOS / f"{stem}.yaml"))
    plant = scn.plant.build()
    ctrl = scn.controller.build(plant)
    x0 = np.asarray(scn.plant.x0, float)
    ctrl.reset(scn.seed)
    cmd = ctrl.step(0.0, x0)
    first = _step_checks(cmd, 0.0, plant.m)
    ctrl.step(cmd.t_next, x0 * 0.5)  # another past
    ctrl.reset(scn.seed)  # forgets it: the same measurement gives the same input, to the
    again = _step_checks(ctrl.step(0.0, x0), 0.0, plant.m)  # solver's tolerance (a warm
    np.testing.assert_allclose(first, again, rtol=1e-9, atol=1e-9)  # start may survive)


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


def _check_info(info, n, m, advance):
    keys = interfaces.STEP_INFO_ADVANCE_KEYS if advance else interfaces.STEP_INFO_RESET_KEYS
    assert set(keys) <= set(info), f"missing {set(keys) - set(info)}"
    # other keys are allowed (the runner ignores them: log through `topics` instead)
    assert np.asarray(info["x"]).shape == (n,) and np.asarray(info["delta"]).shape == (n,)
    if advance:
        assert np.asarray(info["u_applied"]).shape == (m,)
        ts, xs = info["segment"]
        assert np.asarray(xs).shape == (len(ts), n) and np.all(np.diff(ts) > 0)
    assert all(level in LEVELS for level, _ in info.get("events", []))


@pytest.mark.parametrize("kind,plant_type", BACKEND_CASES)
def test_backend_conforms(kind, plant_type, monkeypatch):
    assert plant_type is not None, f"no scenario in scenarios/ uses backend {kind!r}: add one"
    backend_cfg, plant_cfg = _backend_for(kind, plant_type)
    plant = plant_cfg.build()
    n, m = plant.n, plant.m
    emulator = None
    if _bus_backend(kind):
        from rampc_cli.dxl.emulator import ServoBusEmulator

        emulator = ServoBusEmulator(q0=[*plant_cfg.q0, 0.0], seed=0)
        backend_cfg = backend_cfg.model_copy(update={"port": emulator.start(), "on_exit": "torque_off"})
        monkeypatch.setenv("RAMPC_ARMED", "1")
    backend = backend_cfg.build(plant, build_disturbance(None, n), plant_cfg.x0)
    try:
        y, info = backend.reset(0)
        assert np.asarray(y).shape == (n,)
        _check_info(info, n, m, advance=False)
        T = 0.25
        u_big = plant.U.upper * 2.0  # outside U: saturated and reported
        y1, info1 = backend.advance(u_big, until=T)
        assert np.asarray(y1).shape == (n,)
        _check_info(info1, n, m, advance=True)
        np.testing.assert_allclose(info1["u_applied"], plant.U.upper)
        assert any("saturated" in msg for _, msg in info1["events"])
        ts, xs = info1["segment"]
        assert ts[0] == pytest.approx(0.0) and ts[-1] == pytest.approx(T)
        if emulator is None:  # reset restarts: the same input gives the same truth
            backend.reset(0)
            _, info2 = backend.advance(u_big, until=T)
            np.testing.assert_array_equal(info2["x"], info1["x"])
    finally:
        backend.close()
        if emulator is not None:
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
def test_sink_round_trip(kind, tmp_path):
    module, name = SINKS[kind]
    cls = getattr(__import__(module, fromlist=[name]), name)
    spec = cls.example_spec(tmp_path)
    warnings = []
    sink = make_sink(kind, spec, warn=warnings.append)
    meta = RunMeta("conformance", "conformance", tmp_path, {"name": "conformance"},
                   signals={"/plant/y": {"y": SignalInfo(["x1", "x2"], "m,m/s")}})
    sink.open(meta)
    ts = np.arange(5) * 0.1
    ys = np.column_stack([np.sin(ts), np.cos(ts)])
    for k, (t, y) in enumerate(zip(ts, ys)):
        sink.write("/plant/y", float(t), k, {"y": y})
        sink.write("/controller/event", float(t), k, {"level": "info", "message": f"k={k}"})
    sink.close()
    sink.close()  # idempotent: the runner closes in a finally
    t_back, y_back = cls.read_series(spec, "/plant/y", "y")
    np.testing.assert_allclose(t_back, ts, atol=1e-9)
    np.testing.assert_array_equal(y_back, ys)
    assert warnings == []


# --------------------------------------------------------------------------- scenarios


def _smoke_duration(scn) -> float:
    """Three controller updates (LAMPC, self-triggered, has no period: 0.3 s)."""
    c = scn.controller
    return 3 * getattr(c, getattr(c, "period_key", "period"), 0.1)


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
def test_scenario_smoke_run(path, tmp_path, request, monkeypatch):
    """Every shipped scenario runs a few updates as shipped (the hardware one against the
    servo-bus emulator on a pty, armed, torque off at the end instead of the 3 s move back
    to rest)."""
    raw = RAW[path.stem]
    sets = []
    if _bus_backend((raw.get("backend") or {}).get("type", "sim")):
        sets = [f"backend.port={request.getfixturevalue('servo_bus')}", "backend.on_exit=torque_off"]
        monkeypatch.setenv("RAMPC_ARMED", "1")
    scn = load_scenario(str(path), sets)
    scn = load_scenario(str(path), sets, duration=_smoke_duration(scn))
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    assert out.status == "completed", out.error
    assert out.metrics["updates"] >= 2
    log = read_mcap(out.run_dir.mcap)
    assert len(log.messages["/truth/x"]) >= out.metrics["updates"]  # AMPC samples between updates
    errors = [m["message"] for m in log.messages.get("/controller/event", []) if m["level"] == "error"]
    assert errors == []
    plant = scn.plant.build()
    assert all(f"max_violation.{name}" in out.metrics for name in plant.state_names + plant.input_names)


@pytest.mark.slow
def test_smoke_run_through_the_cli(tmp_path):
    """The command a user types: --duration, --rerun off, an out dir; the run directory last."""
    res = subprocess.run(rampc_cmd("run", SCENARIOS / "poly2_nmpc.yaml", "--duration", "0.15",
                                   "--rerun", "off", "--out", tmp_path, "-q"),
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    run_dir = Path(res.stdout.strip().splitlines()[-1])
    assert (run_dir / "log.mcap").is_file() and (run_dir / "metrics.json").is_file()


@pytest.mark.slow
def test_validate_every_shipped_scenario():
    res = subprocess.run(rampc_cmd("validate", *SCENARIO_FILES), capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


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

"""The plant × controller matrix (rampc_cli.config.capabilities, registry.compatibility): every
plant × controller × solver option either runs a short smoke run or is refused by
validation at the controller's ``type:``/``solver:`` line, never a run-time ValueError."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from conftest import SCENARIOS, rampc_in_process
from rampc_cli.config.errors import ScenarioError
from rampc_cli.config.load import load_model
from rampc_cli.registry import CONTROLLERS, PLANTS, compatibility, solver_options, type_name, works
from rampc_cli.runner import execute
from rampc_cli.scenario import Scenario

# a *_certified scenario is tuned for its theorem (hard constraints, a plant written to fit it:
# ode_ampc_certified's ode plant is linear, which the ode class cannot declare): not a config
# to transplant, nor the pair's representative
RAW = {p.stem: yaml.safe_load(p.read_text()) for p in sorted(SCENARIOS.glob("*.yaml"))
       if not p.stem.endswith("_certified")}
PLANT_CLS = {type_name(c): c for c in PLANTS}
CTRL_CLS = {type_name(c): c for c in CONTROLLERS}


pytestmark = pytest.mark.usefixtures("fresh_partition_cache")  # conftest: built as on a fresh machine


def _shipped(plant: str, ctrl: str):
    stems = sorted(s for s, r in RAW.items()
                   if r["plant"]["type"] == plant and r["controller"]["type"] == ctrl
                   and (r.get("backend") or {}).get("type", "sim") != "dynamixel")
    return copy.deepcopy(RAW[stems[0]]) if stems else None


def _resized(ctrl: dict, plant_cls) -> dict:
    """A shipped controller config made to fit another plant's n, m."""
    n, m = plant_cls.n_states, plant_cls.n_inputs
    c = copy.deepcopy(ctrl)
    cost = c.get("cost", {})
    cost.pop("x_ref", None), cost.pop("u_ref", None)
    if "Q" in cost:
        cost["Q"], cost["R"] = [1.0] * n, [0.1] * m
    if isinstance(cost.get("P"), list) or (cost.get("P") == "riccati" and not plant_cls.linear):
        cost["P"] = [1.0] * n if c["type"] == "eampc" else "none"
    if isinstance(c.get("terminal_set"), dict):
        c["terminal_set"] = "X"
    c.pop("explicit", None)
    c.pop("branches", None) if isinstance(c.get("branches"), list) else None
    if isinstance(c.get("feedback"), list):
        c["feedback"] = "lqr"
    if isinstance(c.get("terminal_law"), dict):
        c["terminal_law"] = "zero"
    if isinstance(c.get("tightening"), dict):
        c["tightening"] = "none"
    if c["type"] == "tube":  # Ω of another plant may leave no hard tube: soft runs anywhere
        c["constraints"] = "soft"
    return c


def pair_scenario(plant: str, ctrl: str, solver: str | None) -> dict:
    """The pair's shipped scenario (as shipped) or the plant's example with the first shipped
    config of the controller, resized; no disturbance, no noise; ``solver`` set."""
    raw = _shipped(plant, ctrl)
    shipped = raw is not None
    if raw is None:
        stems = sorted(s for s, r in RAW.items() if r["controller"]["type"] == ctrl)
        same = [s for s in stems if PLANT_CLS[RAW[s]["plant"]["type"]].linear == PLANT_CLS[plant].linear]
        stem = (same or stems)[0]  # a config written for a plant of the same kind
        raw = {"name": f"{ctrl}_on_{plant}", "duration": 1.0,
               "plant": PLANT_CLS[plant].example().model_dump(mode="json", exclude_none=True),
               "controller": _resized(RAW[stem]["controller"], PLANT_CLS[plant])}
    raw.pop("disturbance", None)
    raw["noise"] = {"type": "none"}
    if solver is not None:
        raw["controller"]["solver"] = solver
    period = raw["controller"].get("period", raw["controller"].get("T", 0.1))
    raw["duration"] = 3 * period
    if ctrl in ("ampc", "minmax", "multistage") and not shipped and (solver == "nlp" or not PLANT_CLS[plant].linear):
        # the scenario NLPs (a nonlinear plant, or solver: nlp) have (1 + 2n²) × N or (1 + 2ⁿ) × N intervals of `substeps` RK4
        # steps (35 × 15 × 4 on the two-link arm: a minute to build, 10 s a solve); three
        # intervals of one RK4 step show the pair runs (with 4 steps, the two-link min-max
        # NLP's second update alone took 120 IPOPT iterations: 12 s)
        raw["controller"]["horizon"] = 3 * period
        raw["controller"]["substeps"] = 1
        if ctrl != "multistage":
            raw["controller"]["cuts"] = 0
    return raw


CASES = [pytest.param(p, c, s, id=f"{p}-{c}-{s or 'default'}",  # slow: partition builds, scenario NLPs
                      marks=[pytest.mark.slow] if c == "eampc" or (c in ("ampc", "minmax", "multistage") and s == "nlp") else [])
         for c in CTRL_CLS for s in solver_options(CTRL_CLS[c]) for p in PLANT_CLS]


def _refused_at(raw: dict, solver: str | None) -> list:
    with pytest.raises(ScenarioError) as err:
        load_model(Scenario, yaml.safe_dump(raw, sort_keys=False), "pair.yaml", [])
    return err.value.problems


def _auto_resolves_to(scn, plant: str, ctrl: str, solver: str | None, verdict: str) -> str | None:
    """``solver: auto`` of a config whose ``solver:`` is read only through ``uses_qp`` (nmpc,
    ampc, minmax, multistage, tube: the QP on a linear plant, else the NLP): the option it
    resolves to, when that option's own case here runs (the same verdict), else None. The two
    cases build the same controller from the same scenario, so the run is made once."""
    if solver != "auto" or not hasattr(scn.controller, "uses_qp"):
        return None
    resolved = "qp" if scn.controller.uses_qp(PLANT_CLS[plant].linear) else "nlp"
    if resolved in solver_options(CTRL_CLS[ctrl]) and works(CTRL_CLS[ctrl], PLANT_CLS[plant], resolved) == verdict:
        return resolved
    return None


@pytest.mark.parametrize("plant,ctrl,solver", CASES)
def test_every_pair_runs_or_is_refused_by_validate(plant, ctrl, solver, tmp_path):
    raw = pair_scenario(plant, ctrl, solver)
    verdict = works(CTRL_CLS[ctrl], PLANT_CLS[plant], solver)
    if verdict == "no":
        problems = _refused_at(raw, solver)
        cap = [p for p in problems if p.field in ("controller.type", "controller.solver")]
        assert cap, [str(p) for p in problems]
        if solver is None:  # a solver option may be refused by its own validator first
            assert "works with" in cap[0].message
        return
    if verdict.startswith("given "):  # refused without the field, runs with it
        field = verdict.split(" ", 1)[1]
        if field not in raw["controller"]:
            assert any(p.field == "controller.type" and f"controller.{field}" in p.message
                       for p in _refused_at(raw, solver))
            raw["controller"][field] = 10.0
    if solver == "nlp" and raw["controller"].get("constraints") == "set":
        # the exact tightening exists on the QP path only: refused, with the way out
        problems = _refused_at(raw, solver)
        assert any(p.field == "controller.constraints" and "'scenarios'" in p.message for p in problems)
        raw["controller"]["constraints"] = "auto"
    scn = Scenario.model_validate(raw)
    resolved = _auto_resolves_to(scn, plant, ctrl, solver, verdict)
    if resolved is not None:  # validated; its run is the `resolved` case's (the same controller)
        return
    out = execute(scn, tmp_path, rerun="off", logger="inline")
    assert out.status == "completed", out.error
    assert out.metrics["updates"] >= 1  # a self-triggered LAMPC step may span the 0.3 s


def test_matrix_rows_cover_every_controller_and_say_what_differs():
    rows = compatibility()
    assert {c for c, _, _ in rows} == set(CTRL_CLS)
    row = {(c, s): r for c, s, r in rows}
    assert row[("eampc", None)]["poly2"] == "yes" and row[("eampc", None)]["aircraft"] == "no"
    assert row[("nmpc", "qp")]["crane"] == "no" and row[("nmpc", None)]["crane"] == "yes"
    assert row[("lampc", None)]["crane"] == "yes" and row[("lampc", None)]["aircraft"] == "given lipschitz"
    assert row[("ampc", None)]["poly2"] == "yes" and row[("ampc", "qp")]["poly2"] == "no"
    assert row[("ampc", None)]["crane"] == "no"  # no l_x


def test_validate_and_run_refuse_an_incompatible_pair_at_the_type_line(tmp_path):
    """ampc on the crane (issue 11): exit 2, FILE:LINE:COL at `type:`, no run directory."""
    raw = copy.deepcopy(RAW["crane_lampc"])
    raw["controller"] = _resized(RAW["aircraft_ampc"]["controller"], PLANT_CLS["crane"])
    path = tmp_path / "ampc_crane.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    line = next(i for i, t in enumerate(path.read_text().splitlines(), 1)
                if t.strip() == "type: ampc")
    for cmd in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "runs"), "--rerun", "off"]):
        res = rampc_in_process(*cmd)
        assert res.returncode == 2, res.stderr
        first = res.stderr.strip().splitlines()[0]
        assert first.startswith(f"{path}:{line}:"), first
        assert "controller.type: ampc needs the plant's Lipschitz constants l_x, l_u" in first
        assert "works with: aircraft, poly2, twolink, pincherx, double_integrator, ode" in first
        assert "Traceback" not in res.stderr
    assert not (tmp_path / "runs").exists()


def test_list_prints_the_matrix():
    res = rampc_in_process("list")
    assert res.returncode == 0
    lines = res.stdout.splitlines()
    head = next(i for i, t in enumerate(lines) if t.startswith("plant × controller"))
    table = lines[head + 1:]
    assert all(p in table[0] for p in PLANT_CLS)
    eampc = next(t.split() for t in table if t.split()[0] == "eampc")
    assert eampc[1:] == [("yes" if works(CTRL_CLS["eampc"], PLANT_CLS[p]) == "yes" else "-")
                         for p in PLANT_CLS]
    ampc = next(t.split() for t in table if t.split()[0] == "ampc")
    assert ampc[1:] == [("yes" if works(CTRL_CLS["ampc"], PLANT_CLS[p]) == "yes" else "-")
                        for p in PLANT_CLS]
    assert works(CTRL_CLS["ampc"], PLANT_CLS["crane"], "nlp") == "no"  # no l_x
    assert works(CTRL_CLS["ampc"], PLANT_CLS["poly2"], "nlp") == "yes"


def test_independent_problems_come_in_one_pass(tmp_path):
    """A field error (noise), a cross-field check (δ > duration), a size (x0) and a
    capability (eampc on the linear aircraft) in one file: all four in one pass."""
    raw = copy.deepcopy(RAW["poly2_eampc"])
    raw["plant"] = {"type": "aircraft", "x0": [1.0, 1.0, 0.0]}
    raw["duration"] = 0.01
    raw["noise"] = {"type": "uniform_ball", "radius": -1}
    path = tmp_path / "many.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    res = rampc_in_process("validate", path)
    assert res.returncode == 2
    fields = [line.split(": ", 2)[1] for line in res.stderr.strip().splitlines()]
    for f in ("plant.x0", "controller.T", "controller.type", "noise.radius"):
        assert f in fields, res.stderr
    assert all(line.startswith(f"{path}:") for line in res.stderr.strip().splitlines())


@pytest.mark.parametrize("plant", list(PLANT_CLS))
def test_a_plant_provides_what_it_declares(plant):
    """The declaration against the built plant: linear ⇔ A, B; control-affine ⇔ drift and
    input matrix reproduce f; l_x / L_f ⇔ the constant is there."""
    from rampc_cli.config.capabilities import Capability as C

    cls = PLANT_CLS[plant]
    built = cls.example().build()
    provides = cls.provides
    assert (C.LINEAR in provides) == built.is_linear == cls.linear
    affine = getattr(built, "drift", None) is not None and getattr(built, "input_matrix", None) is not None
    assert (C.CONTROL_AFFINE in provides) == affine
    if affine:
        rng = np.random.default_rng(1)
        lo, hi = np.maximum(built.X.lower, -10), np.minimum(built.X.upper, 10)
        for _ in range(5):
            x, u = rng.uniform(lo, hi), rng.uniform(built.U.lower, built.U.upper)
            np.testing.assert_allclose(built.f_numpy(x, u), built.drift_numpy(x) + built.input_matrix @ u,
                                       rtol=1e-9, atol=1e-9)
    assert (C.L_X in provides) == ("l_x" in built.constants)
    assert (C.L_F in provides) == ("L_f" in built.constants)

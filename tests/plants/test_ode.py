"""The ``ode`` plant (rampc_cli.plants.ode, rampc_cli.plants.expressions): expressions in the
scenario become CasADi SX without Python ever evaluating them; each grammar error is one
FILE:LINE:COL line with a caret under the offending part; capabilities are derived."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import rampc_cmd
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.config.errors import ScenarioError
from rampc_cli.plants.ode import OdeConfig
from rampc_cli.plants.poly2 import Poly2Config
from rampc_cli.scenario import load_scenario

HEAD = """name: ode_test
duration: 0.3
plant:
  type: ode
  states:
    - {name: theta, unit: rad, min: -1, max: 1}
    - {name: omega, unit: rad/s, min: -1, max: 1}
  inputs:
    - {name: tau, min: -1, max: 1}
  parameters: {b: 0.1, g: 9.81}
"""
TAIL = """  x0: [0.5, 0.0]
controller:
  type: nmpc
  period: 0.1
  horizon: 0.3
  cost: {type: quadratic, Q: [1, 1], R: [0.1]}
"""


def scenario(tmp_path, rhs_block: str, define: str = "") -> str:
    path = tmp_path / "s.yaml"
    path.write_text(HEAD + define + "  rhs:\n" + rhs_block + TAIL)
    return str(path)


def only_problem(path: str):
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert len(err.value.problems) == 1, str(err.value)
    return err.value.problems[0]


OMEGA = "    theta: omega\n"

# (id, the rhs block, the text the caret must underline, which occurrence on the line, message part)
CASES = [
    ("unknown-name", OMEGA + "    omega: -sin(theta) - bb*omega + tau\n", "bb", "unknown name 'bb'; did you mean 'b'?"),
    ("unknown-function", OMEGA + "    omega: -sinn(theta) + tau\n", "sinn", "unknown function 'sinn'; did you mean 'sin'?"),
    ("wrong-arity", OMEGA + "    omega: -atan2(theta) + tau\n", "atan2(theta)", "atan2() takes 2 arguments (got 1)"),
    ("min-arity", OMEGA + "    omega: min(theta) + tau\n", "min(theta)", "min() takes 2 or more arguments (got 1)"),
    ("unclosed", OMEGA + "    omega: -sin(theta + tau\n", "(", "syntax error: this '(' is never closed"),
    ("unmatched", OMEGA + "    omega: -sin(theta) + tau)\n", ")", "syntax error: unmatched ')'"),
    ("ends-early", OMEGA + "    omega: -sin(theta) +\n", "+", "syntax error: the expression ends too early"),
    ("caret-power", OMEGA + "    omega: theta ^ 2 + tau\n", "^", "'^' is not a power here; write '**'"),
    ("attribute", OMEGA + "    omega: tau.real\n", "tau.real", "attribute access is not allowed"),
    ("comparison", OMEGA + "    omega: (theta < 1) + tau\n", "theta < 1", "comparisons are not allowed"),
    ("string", OMEGA + "    omega: tau + 'x'\n", "'x'", "only numbers are allowed here"),
    ("import", OMEGA + "    omega: __import__(1) + tau\n", "__import__", "unknown function '__import__'"),
    ("call-state", OMEGA + "    omega: theta(1) + tau\n", "theta", "'theta' is a state, not a function"),
    ("function-as-name", OMEGA + "    omega: sin + tau\n", "sin", "'sin' is a function; call it"),
    ("nan-at-x0", OMEGA + "    omega: sqrt(theta - 1) + tau\n", "sqrt(theta - 1)", "sqrt(…) is NaN at x0"),
    ("inf-at-x0", OMEGA + "    omega: tau + 1/(theta - 0.5)\n", "1/(theta - 0.5)", "is infinite at x0"),
    ("log-inf", OMEGA + "    omega: tau + log(omega)\n", "log(omega)", "log(…) is infinite at x0"),
    # quoted scalars: the column counts the quote and the escapes
    ("single-quoted", OMEGA + "    omega: 'tau + ''x'' + bb'\n", "''x''", "only numbers are allowed here"),
    ("single-quoted-name", OMEGA + "    omega: ' tau + bb'\n", "bb", "unknown name 'bb'"),
    ("double-quoted", OMEGA + '    omega: "tau + \\t bb"\n', "bb", "unknown name 'bb'"),
    ("flow-mapping", "    {theta: omega, omega: tau + gg}\n", "gg", "unknown name 'gg'; did you mean 'g'?"),
]


@pytest.mark.parametrize("rhs,part,message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_each_grammar_error_is_one_line_at_the_offending_part_with_a_caret(tmp_path, rhs, part, message):
    path = scenario(tmp_path, rhs)
    text = open(path).read().splitlines()
    line = next(i for i, t in enumerate(text, 1) if t.startswith("    omega:") or t.startswith("    {theta"))
    src = text[line - 1]
    start = src.rfind(part) if part in (")", "+") else src.index(part, src.index(":") + 1)
    p = only_problem(path)
    assert (p.path, p.line, p.col) == (path, line, start + 1), str(p)
    assert p.field == "plant.rhs.omega"
    assert message in p.message, p.message
    shown = str(p).splitlines()
    assert shown[0].startswith(f"{path}:{line}:{start + 1}: plant.rhs.omega: ")
    assert shown[1] == "    " + src
    caret = shown[2][4:]
    assert caret.index("^") == start and caret.strip("^ ") == ""
    assert caret.count("^") == len(part), caret


def test_literal_block_scalar_locates_the_line_inside_the_block(tmp_path):
    rhs = OMEGA + "    omega: |\n      -sin(theta)\n        - b*omega + tua\n"
    path = scenario(tmp_path, rhs)
    lines = open(path).read().splitlines()
    line = next(i for i, t in enumerate(lines, 1) if "tua" in t)
    p = only_problem(path)
    assert (p.line, p.col) == (line, lines[line - 1].index("tua") + 1), str(p)
    assert "unknown name 'tua'; did you mean 'tau'?" in p.message
    assert str(p).splitlines()[2].strip() == "^^^"


def test_a_definition_error_points_into_the_definition_and_later_uses_are_quiet(tmp_path):
    define = "  define:\n    k: g * thetta\n"
    rhs = OMEGA + "    omega: -k*sin(theta) + tau\n"
    path = scenario(tmp_path, rhs, define)
    lines = open(path).read().splitlines()
    line = next(i for i, t in enumerate(lines, 1) if "thetta" in t)
    p = only_problem(path)
    assert (p.field, p.line, p.col) == ("plant.define.k", line, lines[line - 1].index("thetta") + 1)
    assert "did you mean 'theta'?" in p.message


def test_every_expression_reports_its_own_first_problem(tmp_path):
    path = scenario(tmp_path, "    theta: omegaa\n    omega: tau ^ 2\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    assert [p.field for p in err.value.problems] == ["plant.rhs.theta", "plant.rhs.omega"]


def test_the_cli_prints_the_line_and_caret_and_exits_2_without_a_traceback(tmp_path):
    path = scenario(tmp_path, OMEGA + "    omega: -sin(theta) - bb*omega + tau\n")
    res = subprocess.run(rampc_cmd("validate", path), capture_output=True, text=True)
    assert res.returncode == 2
    out = res.stderr.strip().splitlines()
    assert len(out) == 3 and "Traceback" not in res.stderr
    assert out[0].startswith(f"{path}:13:26: plant.rhs.omega: unknown name 'bb'"), out[0]
    assert out[1] == "        omega: -sin(theta) - bb*omega + tau"
    assert out[2] == " " * (4 + 25) + "^^"


@pytest.mark.parametrize("rhs,field,message", [
    ("    theta: omega\n", "plant.rhs", "no right-hand side for omega"),
    (OMEGA + "    omega: tau\n    omegaa: tau\n", "plant.rhs.omegaa", "'omegaa' is not a state; did you mean 'omega'?"),
])
def test_rhs_keys_are_the_state_names(tmp_path, rhs, field, message):
    p = only_problem(scenario(tmp_path, rhs))
    assert p.field == field and message in p.message, str(p)


def test_names_must_be_unique_and_not_the_grammars(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(HEAD.replace("{b: 0.1, g: 9.81}", "{pi: 3.0, tau: 1.0}") + "  rhs: {theta: omega, omega: tau}\n" + TAIL)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(path))
    msgs = {p.field: p.message for p in err.value.problems}
    assert "function, constant or keyword" in msgs["plant.parameters.pi"]
    assert "already used by input" in msgs["plant.parameters.tau"]


# --------------------------------------------------------------------------- Δ through E

PEND_E = """name: pend_e
duration: DURATION
plant:
  type: ode
  states:
    - {name: theta, unit: rad, min: -1, max: 1}
    - {name: omega, unit: rad/s, min: -1, max: 1}
  inputs:
    - {name: tau, unit: rad/s^2, min: -1, max: 1}
  parameters: {b: 0.1}
  rhs:
    theta: omega
    omega: -sin(theta) - b*omega + tau
  disturbance_input: [[0], [2]]
  x0: [0.6, -0.4]
  constants: {l_x: 1.1, l_u: 1.0, f_max: 1.0}
CONTROLLER
disturbance:
  type: affine_state
  matrix: [[0.1, 0]]
  plus: {type: sinusoid, amplitude: [0.05], frequency: 0.5}
"""
NMPC = """controller:
  type: nmpc
  period: 0.1
  horizon: 0.3
  cost: {type: quadratic, Q: [1, 1], R: [0.1]}"""
EAMPC = """controller:
  type: eampc
  horizon: 0.2
  T: 0.05
  Gamma: 0.04
  cost: {Q: [1, 1], R: [0.1], P: [1, 1]}
  norm: inf
  solver: online"""
AMPC = """controller:
  type: ampc
  horizon: 0.3
  period: 0.1
  cost: {Q: [1, 1], R: [0.1], P: [1, 1]}
  terminal_set: X
  substeps: 2
  a: 1.0
  T_s: 0.01
  uncertainty: {l_delta: 0.2, l_t: 0.63, b_delta: 0.1, l_delta_t: 0, b_delta_t: 0.63, l_delta_x: 0, b_delta_x: 0.2}"""


def _delta_true(t, x):
    """Δ ∈ R¹ of PEND_E, written out by hand: 0.1 θ + 0.05 sin(2π·0.5 t), entering ω̇ twice."""
    return 0.1 * x[0] + 0.05 * np.sin(2 * np.pi * 0.5 * t)


def _pend_e(tmp_path, controller: str, duration: float = 0.4, name: str = "s.yaml") -> str:
    path = tmp_path / name
    path.write_text(PEND_E.replace("CONTROLLER", controller).replace("DURATION", str(duration)))
    return str(path)


@pytest.mark.parametrize("controller", [NMPC, EAMPC], ids=["nmpc", "eampc"])
def test_delta_entering_through_E_runs_and_the_logged_delta_is_E_delta(tmp_path, controller):
    from scipy.integrate import solve_ivp

    from rampc_cli.record.mcap_read import read_mcap
    from rampc_cli.runner import execute

    scn = load_scenario(_pend_e(tmp_path, controller))
    out = execute(scn, tmp_path / "runs", rerun="off", logger="inline")
    assert out.status == "completed", out.error
    log = read_mcap(out.run_dir.path / "log.mcap")
    t, x = log.series("/truth/x", "x")
    td, d = log.series("/truth/delta", "delta")
    assert np.array_equal(t, td) and d.shape == (len(t), 2) and len(t) >= 4
    expected = np.array([[0.0, 2.0 * _delta_true(ti, xi)] for ti, xi in zip(t, x)])
    assert np.allclose(d, expected, rtol=1e-12, atol=1e-14)
    assert np.abs(d[:, 1]).max() > 0.05  # not a zero disturbance that would pass trivially
    # the truth integrates f + E Δ: redo it by hand from x0 under the logged held inputs
    tu, u = log.series("/plant/u", "u")

    def rhs(s, z, uk):
        return [z[1], -np.sin(z[0]) - 0.1 * z[1] + uk + 2.0 * _delta_true(s, z)]

    z = np.array([0.6, -0.4])
    for k in range(len(tu)):
        end = tu[k + 1] if k + 1 < len(tu) else t[-1]
        z = solve_ivp(rhs, (tu[k], end), z, args=(float(u[k][0]),), rtol=1e-10, atol=1e-12).y[:, -1]
    assert np.allclose(z, x[-1], atol=1e-5), (z, x[-1])


def test_the_disturbance_is_sized_p_and_each_problem_says_why(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(PEND_E.replace("CONTROLLER", NMPC).replace("DURATION", "0.4")
                    .replace("matrix: [[0.1, 0]]", "matrix: [[0.1, 0], [0, 0]]")
                    .replace("amplitude: [0.05]", "amplitude: [0.05, 0]"))
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(path))
    why = " (Δ ∈ R^1 enters as E Δ through the 2×1 matrix plant.disturbance_input)"
    got = {(p.line, p.col, p.field, p.message) for p in err.value.problems}
    assert got == {(24, 11, "disturbance.matrix", "must be 1×2 (got shape (2, 2))" + why),
                   (25, 37, "disturbance.plus.amplitude", "must have 1 entries, one per entry of Δ (got 2)" + why)}
    res = subprocess.run(rampc_cmd("validate", str(path)), capture_output=True, text=True)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"{path}:24:11: disturbance.matrix: must be 1×2 (got shape (2, 2)){why}" in res.stderr


@pytest.mark.parametrize("E, message", [
    ("[[0, 1]]", "must be an n×p matrix E in ẋ = f + E Δ: 2 rows (one per state) of p entries each "
                 "(one per entry of Δ); got 1 rows of 2 entries"),
    ("[[0], [1, 2]]", "got 2 rows of 1/2 entries")])
def test_a_disturbance_input_matrix_of_the_wrong_shape_is_one_line(tmp_path, E, message):
    path = tmp_path / "s.yaml"
    path.write_text(HEAD + f"  disturbance_input: {E}\n  rhs: {{theta: omega, omega: tau}}\n" + TAIL)
    p = only_problem(str(path))
    assert (p.field, p.line) == ("plant.disturbance_input", 11) and message in p.message


def test_the_bounds_of_E_delta_are_those_of_delta_times_the_norm_of_E(tmp_path):
    from rampc_cli.backends.disturbances import delta_bounds, plant_delta_bounds, plant_disturbance

    scn = load_scenario(_pend_e(tmp_path, NMPC))
    plant = scn.plant.build()
    assert plant.disturbance_input.tolist() == [[0.0], [2.0]]
    inner = delta_bounds(scn.disturbance, plant.X.lower, plant.X.upper, "2")
    assert inner.sup == pytest.approx(0.15) and inner.lip_x == pytest.approx(0.1)  # |0.1θ| + 0.05
    for norm in ("2", "inf"):
        b = plant_delta_bounds(scn.disturbance, plant, norm)
        assert (b.sup, b.at_zero, b.lip_x, b.lip_t) == pytest.approx((0.3, 0.1, 0.2, 2 * 0.05 * np.pi))
        assert not b.exact
    delta = plant_disturbance(scn.disturbance, plant)
    assert np.allclose(delta(0.5, np.array([1.0, -1.0])), [0.0, 0.3])  # the sup, reached
    assert scn.plant.disturbance_size() == 1 and OdeConfig.example().disturbance_size() == 2
    assert OdeConfig.example().build().disturbance_input is None  # additive: the identity


def test_the_check_states_how_delta_enters_and_its_theta_is_norm_E_times_the_bound(tmp_path):
    res = subprocess.run(rampc_cmd("check", _pend_e(tmp_path, AMPC, duration=1.0)), capture_output=True, text=True)
    assert res.returncode in (0, 1), res.stderr
    assert "how Δ enters: ẋ = f(x, u) + E Δ, E = plant.disturbance_input = [0; 2] (2×1)" in res.stdout
    assert "‖E‖₂ = 2" in res.stdout and "the monitors are of the effective E Δ ∈ R^2" in res.stdout
    theta = next(line for line in res.stdout.splitlines() if "θ = l_Δ X̄ + b_Δ (2.6)" in line)
    assert "max ‖Δ‖ = 0.3" in theta and theta.rstrip().endswith("holds"), theta  # ‖E‖ · 0.15


def test_a_discrete_map_is_refused_with_the_way_out(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(HEAD + "  time: discrete\n  rhs: {theta: omega, omega: tau}\n" + TAIL)
    p = only_problem(str(path))
    assert p.field == "plant.time" and "not supported" in p.message and "time: continuous" in p.message
    assert "\n" not in p.message and "sampled-data" in p.message and "zero-order-hold" in p.message
    assert "A = logm(A_d)/T, B = (A_d − I)⁻¹ A B_d" in p.message


def test_the_zero_order_hold_recipe_of_the_discrete_message_is_right():
    """x⁺ = A_d x + B_d u at period T is ẋ = A x + B u with A = logm(A_d)/T,
    B = (A_d − I)⁻¹ A B_d (the recipe the refusal and docs/your-own-system.md give)."""
    from scipy.linalg import expm, logm

    A, B, T = np.array([[0.0, 1.0], [-2.0, -0.3]]), np.array([[0.0], [1.0]]), 0.1
    M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * T)  # the exact ZOH sampling
    Ad, Bd = M[:2, :2], M[:2, 2:]
    A2 = np.real(logm(Ad)) / T
    assert np.allclose(A2, A, atol=1e-10)
    assert np.allclose(np.linalg.solve(Ad - np.eye(2), A2 @ Bd), B, atol=1e-10)


# --------------------------------------------------------------------------- what it builds


def _poly2_as_ode(**extra) -> OdeConfig:
    return OdeConfig(states=[{"name": "x1", "min": -5, "max": 5}, {"name": "x2", "min": -5, "max": 5}],
                     inputs=[{"name": "u1", "min": -5, "max": 5}, {"name": "u2", "min": -5, "max": 5}],
                     rhs={"x1": "0.1*x1**2 - 0.25*x2 + 2*u1", "x2": "0.5*x1 - 0.1*x2**3 + u2"},
                     x0=[3.5, -3.5], **extra)


def test_the_compiled_field_equals_the_hand_written_plant():
    ode, ref = _poly2_as_ode().build(), Poly2Config(x0=[3.5, -3.5]).build()
    assert _poly2_as_ode().provides == {C.CONTROL_AFFINE}
    np.testing.assert_array_equal(ode.input_matrix, ref.input_matrix)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, u = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)
        np.testing.assert_allclose(ode.f_numpy(x, u), ref.f_numpy(x, u), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(ode.drift_numpy(x), ref.drift_numpy(x), rtol=1e-13, atol=1e-12)


def test_every_function_maps_to_its_math():
    names = {"sin": np.sin, "cos": np.cos, "tan": np.tan, "asin": np.arcsin, "acos": np.arccos,
             "atan": np.arctan, "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh, "exp": np.exp,
             "log": np.log, "log10": np.log10, "sqrt": np.sqrt, "abs": np.abs, "sign": np.sign}
    x = np.array([0.3, -0.2])
    for name, fn in names.items():
        arg = "a + 0.5" if name in ("log", "log10", "sqrt") else "a"
        cfg = OdeConfig(states=[{"name": "a", "min": -1, "max": 1}, {"name": "c", "min": -1, "max": 1}],
                        inputs=[{"name": "v", "min": -1, "max": 1}],
                        rhs={"a": f"{name}({arg})", "c": "max(a, c, v) - min(a, c) + atan2(a, c) * pow(c, 2) + pi + hypot(a, c)"},
                        x0=[0.3, -0.2])
        f = cfg.build().f_numpy(x, [0.1])
        want = fn(x[0] + 0.5) if name in ("log", "log10", "sqrt") else fn(x[0])
        other = max(0.3, -0.2, 0.1) - min(0.3, -0.2) + np.arctan2(0.3, -0.2) * 0.04 + np.pi + np.hypot(0.3, -0.2)
        np.testing.assert_allclose(f, [want, other], rtol=1e-14, err_msg=name)


def test_precedence_is_pythons():
    cfg = OdeConfig(states=[{"name": "a", "min": -3, "max": 3}], inputs=[{"name": "v", "min": -1, "max": 1}],
                    rhs={"a": "-a**2 + 2**3**2 / 4 - (a - v) * 3"}, x0=[2.0])
    assert cfg.build().f_numpy([2.0], [0.5]) == pytest.approx(-4 + 2 ** 9 / 4 - 4.5)


def test_a_linear_ode_exposes_A_B_and_a_state_dependent_input_is_not_control_affine():
    lin = OdeConfig(states=[{"name": "p", "min": -1, "max": 1}, {"name": "v", "min": -1, "max": 1}],
                    inputs=[{"name": "a", "min": -1, "max": 1}], parameters={"c": 0.5},
                    rhs={"p": "v", "v": "-c*p + 2*a"}, x0=[0.5, 0.0])
    assert lin.linear and lin.provides == {C.LINEAR, C.CONTROL_AFFINE}
    plant = lin.build()
    np.testing.assert_array_equal(plant.A, [[0, 1], [-0.5, 0]])
    np.testing.assert_array_equal(plant.B, [[0], [2]])
    assert plant.is_linear
    np.testing.assert_array_equal(plant.input_matrix, plant.B)  # and control affine: drift = A x
    np.testing.assert_allclose(plant.drift_numpy([0.4, -0.2]), plant.A @ [0.4, -0.2])
    offset = lin.model_copy(update={"rhs": {"p": "v", "v": "-c*p + 2*a + 1"}})
    assert not offset.linear and offset.provides == {C.CONTROL_AFFINE}  # affine, not A x + B u
    bilinear = lin.model_copy(update={"rhs": {"p": "v", "v": "-c*p + p*a"}})
    assert bilinear.provides == frozenset() and type(bilinear.build()).__name__ == "Plant"
    given = lin.model_copy(update={"constants": lin.constants.model_copy(update={"l_x": 1.0, "L_f": 2.0})})
    assert {C.L_X, C.L_F} <= given.provides


def test_tube_runs_on_a_linear_ode_and_eampc_is_refused_on_a_non_affine_one(tmp_path):
    from rampc_cli.runner import execute

    base = """name: lin
duration: 0.3
plant:
  type: ode
  states:
    - {name: p, unit: m, min: -1, max: 1}
    - {name: v, unit: m/s, min: -1, max: 1}
  inputs:
    - {name: a, unit: m/s^2, min: -1, max: 1}
  rhs: {p: v, v: RHS}
  x0: [0.2, 0.0]
  constants: {l_x: 1.0, l_u: 1.0}
"""
    tube = base.replace("RHS", "a") + """controller:
  type: tube
  period: 0.1
  horizon: 0.5
  constraints: soft
  uncertainty: {l_delta: 0, l_t: 0.01, b_delta: 0.01, l_delta_t: 0, b_delta_t: 0.01, l_delta_x: 0, b_delta_x: 0}
  cost: {type: quadratic, Q: [1, 1], R: [0.1]}
"""
    path = tmp_path / "tube.yaml"
    path.write_text(tube)
    scn = load_scenario(str(path))
    out = execute(scn, tmp_path / "runs", rerun="off", logger="inline")
    assert out.status == "completed", out.error
    eampc = base.replace("RHS", "p*a") + """controller:
  type: eampc
  horizon: 0.2
  T: 0.05
  Gamma: 0.04
  cost: {Q: [1, 1], R: [0.1], P: [1, 1]}
"""
    path.write_text(eampc)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(path))
    p = next(p for p in err.value.problems if p.field == "controller.type")
    assert "control-affine" in p.message and "plant 'ode' does not provide it" in p.message


def test_init_plant_ode_writes_a_template_that_validates_and_runs(tmp_path):
    res = subprocess.run(rampc_cmd("init", "mysys", "--plant", "ode"), capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    text = (tmp_path / "mysys.yaml").read_text()
    assert text.count("\n#") + text.count("  #") > 20  # commented
    assert "name: mysys" in text and "type: ode" in text
    ok = subprocess.run(rampc_cmd("validate", "mysys.yaml"), capture_output=True, text=True, cwd=tmp_path)
    assert ok.returncode == 0 and "mysys: ode / nmpc" in ok.stdout, ok.stderr
    run = subprocess.run(rampc_cmd("run", "mysys.yaml", "--duration", "0.15", "--rerun", "off", "-q",
                                   "--out", tmp_path / "runs"), capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    from rampc_cli.record.mcap_read import read_mcap

    t, x = read_mcap(Path(run.stdout.strip().splitlines()[-1]) / "log.mcap").series("/truth/x", "x")
    assert x[0] == pytest.approx([0.6, -0.4]) and len(t) >= 3  # one sample per update
    both = subprocess.run(rampc_cmd("init", "x", "--plant", "ode", "--from", "crane_lampc"),
                          capture_output=True, text=True, cwd=tmp_path)
    assert both.returncode == 2 and "not both" in both.stderr


@pytest.mark.parametrize("text,message", [
    ("+".join(["b"] * 400), "nested more than 300 levels deep"),
    ("-" * 1500 + "theta", "nested more than 300 levels deep"),
    ("sin(" * 300 + "theta" + ")" * 300, "too many nested parentheses"),
    ("theta + " * 300 + "1", "longer than 2000 characters"),
])
def test_huge_or_deep_expressions_are_refused_not_a_crash(tmp_path, text, message):
    p = only_problem(scenario(tmp_path, f"    theta: '{text}'\n    omega: tau\n"))
    assert p.field == "plant.rhs.theta" and message in p.message, str(p)


def test_a_sum_of_many_terms_is_fine():
    cfg = OdeConfig(states=[{"name": "a", "min": -1, "max": 1}], inputs=[{"name": "v", "min": -1, "max": 1}],
                    rhs={"a": " + ".join(["a"] * 250) + " + v"}, x0=[0.5])
    assert cfg.build().f_numpy([0.5], [0.25]) == pytest.approx(250 * 0.5 + 0.25)


def test_the_class_level_facts_are_the_examples_own():
    """`rampc list` reads them off the class without building the example (no CasADi)."""
    from rampc_cli.plants.ode import OdeConfig

    e = OdeConfig.example()
    assert (OdeConfig.n_states, OdeConfig.n_inputs, OdeConfig.linear, OdeConfig.provides) == \
        (e.n_states, e.n_inputs, e.linear, e.provides)

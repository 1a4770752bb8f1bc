"""Bad scenarios end in one clean FILE:LINE:COL message per problem and exit code 2."""

import copy
import re

import yaml
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SCENARIOS
from rampc_cli.cli import cli

VALID = (SCENARIOS / "aircraft_nmpc.yaml").read_text()

BAD = """\
name: bad
duration: 10
plant:
  type: aircraf
  x0: [1.0, 1.0]
controller:
  type: nmpc
  horizon: long
  period: 0.1
  solvr: qp
  cost: {Q: [1, 1], R: [0.01]}
seed: 1
seed: 2
"""


def validate(tmp_path, text, *args):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    result = CliRunner().invoke(cli, ["validate", str(path), *args])
    return result, str(path)


def test_each_problem_is_named_with_line_and_column(tmp_path):
    result, path = validate(tmp_path, BAD)
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert any(line.startswith(f"{path}:4:9: plant.type: unknown type 'aircraf'; known types: aircraft")
               for line in lines)
    assert any(line.startswith(f"{path}:8:12: controller.horizon: Input should be a valid number")
               for line in lines)
    assert f"{path}:10:3: controller.solvr: unknown field 'solvr'; did you mean 'solver'?" in lines
    assert f"{path}:13:1: seed: duplicate key 'seed' (first at line 12)" in lines
    assert "Traceback" not in result.output


def test_cross_field_checks_point_at_the_field(tmp_path):
    text = VALID.replace("x0: [1.0, 1.0]", "x0: [1.0, 1.0, 0.0]").replace("R: [0.01]", "R: [0.01, 1]")
    result, path = validate(tmp_path, text)
    assert result.exit_code == 2
    out = result.output
    assert re.search(rf"{re.escape(path)}:\d+:\d+: plant.x0: must have 2 entries", out)
    assert re.search(rf"{re.escape(path)}:\d+:\d+: controller.cost.R: needs 1 diagonal", out)


def test_initial_state_outside_X_and_period_longer_than_horizon(tmp_path):
    result, path = validate(tmp_path, VALID.replace("x0: [1.0, 1.0]", "x0: [2.5, 0.0]"))
    assert result.exit_code == 2 and "plant.x0: the initial state must lie in X" in result.output
    result, _ = validate(tmp_path, VALID.replace("period: 0.1 ", "period: 2.0 "))
    assert result.exit_code == 2 and "controller.period: δ must be ≤ the horizon T" in result.output
    result, _ = validate(tmp_path, VALID.replace("period: 0.1 ", "period: 0.4 "))
    assert result.exit_code == 2 and "controller.horizon: T must be a whole number of periods" in result.output


def test_overrides_are_validated_like_the_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(VALID)
    result = CliRunner().invoke(cli, ["run", str(path), "--out", str(tmp_path), "--rerun", "off",
                                      "--set", "controller.horizon=-2", "--set", "noise.type=pink"])
    assert result.exit_code == 2
    assert "--set controller.horizon=-2: controller.horizon: Input should be greater than 0" in result.output
    assert "--set noise.type=pink: noise.type: unknown type 'pink'" in result.output
    assert not (tmp_path / "aircraft_nmpc").exists()  # nothing ran


def test_yaml_1_2_numbers(tmp_path):
    result, _ = validate(tmp_path, VALID.replace("rtol: 1.0e-8", "rtol: 1e-8"))
    assert result.exit_code == 0, result.output


# ---------------------------------------------------------------- property-based mutations

DOC = yaml.safe_load(VALID)
PATHS = []


def _collect(node, path=()):
    PATHS.append(path)
    if isinstance(node, dict):
        for k, v in node.items():
            _collect(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _collect(v, path + (i,))


_collect(DOC)
PATHS = [p for p in PATHS if p]
JUNK = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                 st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                 st.lists(st.floats(-1e3, 1e3), max_size=4),
                 st.lists(st.lists(st.integers(-3, 3), max_size=3), max_size=3),
                 st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))


def _parent(doc, path):
    node = doc
    for p in path[:-1]:
        node = node[p]
    return node


@st.composite
def mutated(draw):
    doc = copy.deepcopy(DOC)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        try:
            parent = _parent(doc, path)
            key = path[-1]
            kind = draw(st.sampled_from(["replace", "delete", "extra", "scale"]))
            if kind == "replace":
                parent[key] = draw(JUNK)
            elif kind == "delete":
                del parent[key]
            elif kind == "extra" and isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=6))] = draw(JUNK)
            elif kind == "scale" and isinstance(parent[key], (int, float)):
                parent[key] = parent[key] * draw(st.sampled_from([-1, 0, 1e9, -1e-9]))
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation removed this path
    text = yaml.safe_dump(doc, sort_keys=False)
    if draw(st.booleans()):  # raw text damage: broken YAML too
        i = draw(st.integers(0, max(0, len(text) - 1)))
        text = text[:i] + draw(st.sampled_from(["", ":", "- ", "{", "]", "\t", "&a ", "*b", "\n  x"])) \
            + text[i + draw(st.integers(0, 3)):]
    return text


@settings(max_examples=300, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])  # too_slow: wall time
@given(text=mutated())
def test_mutated_scenarios_never_crash(tmp_path, text):
    result, path = validate(tmp_path, text)
    assert result.exit_code in (0, 2), (result.output, result.exception)
    if result.exception is not None:
        assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in result.output
    if result.exit_code == 2:
        for line in result.output.strip().splitlines():
            assert line.startswith(f"{path}:"), line

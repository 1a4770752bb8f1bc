"""Tests for rampc_cli.config on a toy scenario model (not rampc's real one)."""

from __future__ import annotations

import math
import re
from typing import Annotated, Literal, Union

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    StrictBool,
    ValidationError,
    model_validator,
)

from rampc_cli.config.errors import Problem, ScenarioError
from rampc_cli.config.load import load_model
from rampc_cli.config.locations import locate, validation_problems
from rampc_cli.config.overrides import set_override
from rampc_cli.config.yaml_loader import load_yaml

# --------------------------------------------------------------------------- toy model


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class NMPC(Strict):
    type: Literal["nmpc"]
    horizon: PositiveFloat
    period: PositiveFloat = 0.05
    solver: Literal["ipopt", "sqp"] = "ipopt"


class AMPC(Strict):
    type: Literal["ampc"]
    horizon: PositiveFloat
    gain: float = 1.0


Controller = Annotated[Union[NMPC, AMPC], Field(discriminator="type")]


class Sine(Strict):
    amplitude: list[float]
    frequency: float = 1.0

    @model_validator(mode="after")
    def _not_empty(self):
        if not self.amplitude:
            raise ValueError("[amplitude] needs at least one entry")
        return self


class Scenario(Strict):
    name: str
    x0: list[float]
    verbose: StrictBool = False
    controller: Controller
    disturbance: Union[Sine, list[Sine]] = []

    @model_validator(mode="after")
    def _period_fits(self):
        c = self.controller
        if isinstance(c, NMPC) and c.period > c.horizon:
            raise ValueError(f"[controller.period] must be <= horizon (got {c.period} > {c.horizon})")
        return self


VALID = """\
name: demo
x0: [1.0, 0.0]
verbose: false
controller:
  type: nmpc
  horizon: 1.0
  period: 0.1
disturbance:
  - amplitude: [1, 2]
    frequency: 0.5
"""


def errors_of(text: str, sets=()) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        load_model(Scenario, text, "t.yaml", sets)
    return str(info.value).splitlines()


# --------------------------------------------------------------------------- loader


def test_valid_document_loads():
    s = load_model(Scenario, VALID, "t.yaml")
    assert s.controller.horizon == 1.0 and s.disturbance[0].amplitude == [1.0, 2.0]


def test_floats_follow_yaml_1_2():
    data, _ = load_yaml("a: 1e-3\nb: 1E3\nc: -2.5e+2\nd: .inf\ne: -.Inf\nf: .nan\n"
                        "g: 12\nh: '1e-3'\ni: 1.5\nj: .5\n", "f.yaml")
    assert data["a"] == 0.001 and isinstance(data["a"], float)
    assert (data["b"], data["c"], data["d"], data["e"]) == (1000.0, -250.0, math.inf, -math.inf)
    assert math.isnan(data["f"])
    assert data["g"] == 12 and isinstance(data["g"], int)
    assert data["h"] == "1e-3"  # quoted stays a string
    assert (data["i"], data["j"]) == (1.5, 0.5)


def test_only_true_false_are_booleans():
    data, _ = load_yaml("a: yes\nb: no\nc: on\nd: Off\ne: true\nf: FALSE\ng: True\n", "f.yaml")
    assert data == {"a": "yes", "b": "no", "c": "on", "d": "Off", "e": True, "f": False, "g": True}


def test_duplicate_key_names_both_lines():
    with pytest.raises(ScenarioError) as info:
        load_yaml("a: 1\nb:\n  c: 1\n  c: 2\n", "f.yaml")
    assert str(info.value) == "f.yaml:4:3: b.c: duplicate key 'c' (first at line 3)"


def test_duplicates_can_be_collected():
    problems: list[Problem] = []
    data, _ = load_yaml("a: 1\na: 2\n", "f.yaml", problems)
    assert data == {"a": 2}  # the last one wins, as in PyYAML
    assert [str(p) for p in problems] == ["f.yaml:2:1: a: duplicate key 'a' (first at line 1)"]


def test_merge_keys_are_not_duplicates():
    data, _ = load_yaml("base: &b {k: 1, j: 2}\nother:\n  <<: *b\n  k: 3\n", "f.yaml")
    assert data["other"] == {"k": 3, "j": 2}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("name: a\nx0: [1, 2\ncontroller: {}\n",
         "f.yaml:3:11: invalid YAML: expected ',' or ']', but got ':'"
         " (while parsing a flow sequence at line 2)"),
        ("a: b: c\n", "f.yaml:1:5: invalid YAML: mapping values are not allowed here"),
        ("a: \x07\n", "f.yaml:1:4: unacceptable character '\\x07'"),
        ("d: 2021-02-30\n", "f.yaml:1:4: invalid YAML: cannot read '2021-02-30': "
                            "day is out of range for month"),
        ("", "f.yaml:1:1: the file is empty; the scenario must be a mapping of fields"
             " such as name, plant, controller"),
        ("- a\n", "f.yaml:1:1: the scenario must be a mapping of fields such as name,"
                  " plant, controller (got a list)"),
    ],
)
def test_unreadable_files(text, expected):
    with pytest.raises(ScenarioError) as info:
        load_yaml(text, "f.yaml")
    assert str(info.value) == expected


def test_problem_format():
    assert str(Problem("f.yaml", 3, 7, "a.b", "bad")) == "f.yaml:3:7: a.b: bad"
    assert str(Problem("f.yaml", 1, 1, "", "empty")) == "f.yaml:1:1: empty"
    assert str(Problem("--set a=1", 0, 0, "a", "bad")) == "--set a=1: a: bad"
    err = ScenarioError([Problem("f", 1, 2, "x", "m"), Problem("f", 3, 4, "", "n")])
    assert str(err) == "f:1:2: x: m\nf:3:4: n" and len(err.problems) == 2


# --------------------------------------------------------------------------- locate


def test_locate_skips_tags_and_branch_labels():
    _, root = load_yaml(VALID, "t.yaml")
    assert locate(root, ("controller", "nmpc", "horizon")) == (6, 12)
    assert locate(root, ("controller", "nmpc", "horizon"), key=True) == (6, 3)
    assert locate(root, ("disturbance", "list[Sine]", 0, "amplitude", 1)) == (9, 20)
    assert locate(root, ("controller", "function-after[x(), NMPC]", "nope")) == (5, 3)


# --------------------------------------------------------------------------- each error kind


def doc(**lines: str) -> str:
    """VALID with some top-level entries replaced (value text given as YAML)."""
    base = {"name": "demo", "x0": "[1.0, 0.0]", "controller": "{type: nmpc, horizon: 1.0}"}
    base.update(lines)
    return "".join(f"{k}: {v}\n" for k, v in base.items())


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # discriminated union: bad tag, missing tag
        (doc(controller="{type: lqr, horizon: 1}"),
         ["t.yaml:3:20: controller.type: unknown type 'lqr'; known types: nmpc, ampc"]),
        (doc(controller="{horizon: 1}"),
         ["t.yaml:3:1: controller: missing 'type:'; one of: nmpc, ampc"]),
        # missing field inside a variant: points at the parent key
        (doc(controller="{type: ampc}"),
         ["t.yaml:3:1: controller.horizon: required field missing"]),
        (doc(x0="[1]").replace("name: demo\n", ""),
         ["t.yaml:1:1: name: required field missing"]),
        # unknown fields, with and without a close match
        (doc(controller="{type: nmpc, horizon: 1, solvr: sqp}"),
         ["t.yaml:3:38: controller.solvr: unknown field 'solvr'; did you mean 'solver'?"]),
        (doc(controller="{type: ampc, horizon: 1, zzz: 0}"),
         ["t.yaml:3:38: controller.zzz: unknown field 'zzz'; allowed: type, horizon, gain"]),
        (doc(nam="x"),
         ["t.yaml:4:1: nam: unknown field 'nam'; did you mean 'name'?"]),
        # wrong types and values, with the input
        (doc(x0="[1, zero]"),
         ["t.yaml:2:9: x0.1: Input should be a valid number, unable to parse string as a number"
          " (got 'zero')"]),
        (doc(controller="{type: nmpc, horizon: -1}"),
         ["t.yaml:3:35: controller.horizon: Input should be greater than 0 (got -1)"]),
        (doc(controller="{type: nmpc, horizon: 1, solver: osqp}"),
         ["t.yaml:3:46: controller.solver: Input should be 'ipopt' or 'sqp' (got 'osqp')"]),
        (doc(verbose="yes"),
         ["t.yaml:4:10: verbose: Input should be a valid boolean (got 'yes'; write true or false)"]),
        (doc(x0="'" + "a" * 100 + "'"),
         ["t.yaml:2:5: x0: Input should be a valid list (got '" + "a" * 56 + "...)"]),
        # Union[Sine, list[Sine]]: only the branch matching the node kind is reported
        (doc(disturbance="{amplitude: [1, x], freq: 2}"),
         ["t.yaml:4:30: disturbance.amplitude.1: Input should be a valid number, unable to parse"
          " string as a number (got 'x')",
          "t.yaml:4:34: disturbance.freq: unknown field 'freq'; did you mean 'frequency'?"]),
        (doc(disturbance="[{amplitude: [1]}, {amplitude: x}]"),
         ["t.yaml:4:45: disturbance.1.amplitude: Input should be a valid list (got 'x')"]),
        (doc(disturbance="5"),
         ["t.yaml:4:14: disturbance: Input should be a valid dictionary or instance of Sine,"
          " or a valid list (got 5)"]),
        # cross-field checks with the [field.path] convention
        (doc(controller="{type: nmpc, horizon: 0.1, period: 0.2}"),
         ["t.yaml:3:48: controller.period: must be <= horizon (got 0.2 > 0.1)"]),
        (doc(controller="{type: nmpc, horizon: 0.01}"),  # period left at its default
         ["t.yaml:3:1: controller.period: must be <= horizon (got 0.05 > 0.01)"]),
        (doc(disturbance="[{amplitude: [1]}, {amplitude: []}]"),
         ["t.yaml:4:45: disturbance.1.amplitude: needs at least one entry"]),
    ],
)
def test_error_lines(text, expected):
    assert errors_of(text) == expected


class Multi(Strict):
    """Unions whose pydantic locs carry 'tagged-union[...]', 'list[...]' and 'int' labels."""

    c: Union[Controller, list[Controller]]
    n: Union[int, list[int]] = 0


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("c: {type: nmpc, horizon: 1, solvr: x}\n",
         ["m.yaml:1:29: c.solvr: unknown field 'solvr'; did you mean 'solver'?"]),
        ("c:\n  - {type: ampc, horizon: 1, gian: 2}\n  - {horizon: 1}\n  - {type: q}\n",
         ["m.yaml:2:30: c.0.gian: unknown field 'gian'; did you mean 'gain'?",
          "m.yaml:3:5: c.1: missing 'type:'; one of: nmpc, ampc",
          "m.yaml:4:12: c.2.type: unknown type 'q'; known types: nmpc, ampc"]),
        ("c: {type: ampc, horizon: 1}\nn: x\n",
         ["m.yaml:2:4: n: Input should be a valid integer, unable to parse string as an integer"
          " (got 'x')"]),
        ("c: {type: ampc, horizon: 1}\nn: [1, x]\n",
         ["m.yaml:2:8: n.1: Input should be a valid integer, unable to parse string as an integer"
          " (got 'x')"]),
        ("c: {type: ampc, horizon: 1}\n1: 2\n",
         ["m.yaml:2:1: 1: field names must be strings (got 1)"]),
    ],
)
def test_union_branches(text, expected):
    with pytest.raises(ScenarioError) as info:
        load_model(Multi, text, "m.yaml")
    assert str(info.value).splitlines() == expected


def test_all_problems_in_one_run():
    text = """\
name: demo
x0: [1, zero]
controller:
  type: lqr
  horizon: 1
disturbance:
  amplitude: [1, 2]
  frequncy: 2
name: again
"""
    assert errors_of(text) == [
        "t.yaml:2:9: x0.1: Input should be a valid number, unable to parse string as a number"
        " (got 'zero')",
        "t.yaml:4:9: controller.type: unknown type 'lqr'; known types: nmpc, ampc",
        "t.yaml:8:3: disturbance.frequncy: unknown field 'frequncy'; did you mean 'frequency'?",
        "t.yaml:9:1: name: duplicate key 'name' (first at line 1)",
    ]


def test_fields_at_callable():
    data, root = load_yaml(doc(nam="x"), "t.yaml")
    with pytest.raises(ValidationError) as info:
        Scenario.model_validate(data)
    seen = []

    def fields_at(loc):
        seen.append(loc)
        return ["name", "x0"]

    problems = validation_problems(info.value, root, "t.yaml", fields_at=fields_at)
    assert seen == [()]
    assert [str(p) for p in problems] == ["t.yaml:4:1: nam: unknown field 'nam'; did you mean 'name'?"]
    # without a model or fields_at: no suggestion, still located
    problems = validation_problems(info.value, root, "t.yaml")
    assert [str(p) for p in problems] == ["t.yaml:4:1: nam: unknown field 'nam'"]


# --------------------------------------------------------------------------- overrides


def test_override_values_are_yaml():
    data, root = load_yaml(VALID, "t.yaml")
    set_override(data, root, "controller.horizon=1e-3")
    set_override(data, root, "x0=[1, 0]")
    set_override(data, root, "disturbance.0.amplitude=[1,1]")
    set_override(data, root, "controller.period=")  # null
    set_override(data, root, "new.deep.key=x")  # missing mappings are created
    assert data["controller"]["horizon"] == 0.001
    assert data["x0"] == [1, 0] and data["disturbance"][0]["amplitude"] == [1, 1]
    assert data["controller"]["period"] is None and data["new"] == {"deep": {"key": "x"}}


def test_override_does_not_leak_through_aliases():
    data, root = load_yaml("base: &b {k: 1}\nother: *b\n", "f.yaml")
    set_override(data, root, "other.k=2")
    assert data == {"base": {"k": 1}, "other": {"k": 2}}
    assert locate(root, ("base", "k")) == (1, 14)


@pytest.mark.parametrize(
    ("assignment", "expected"),
    [
        ("controller.horizon", "--set controller.horizon: expected PATH=VALUE, e.g. controller.horizon=2.0"),
        ("a..b=1", "--set a..b=1: expected PATH=VALUE, e.g. controller.horizon=2.0"),
        ("name.first=x", "--set name.first=x: cannot set 'first' inside name, which is 'demo'"),
        ("disturbance.3.amplitude=[1]",
         "--set disturbance.3.amplitude=[1]: index 3 out of range: disturbance has length 1"),
        ("x0.a=1", "--set x0.a=1: x0 is a list; 'a' is not an index"),
        ("x0=[1,", "--set x0=[1,: invalid YAML: expected the node content, but found '<stream end>'"),
    ],
)
def test_bad_override_syntax(assignment, expected):
    data, root = load_yaml(VALID, "t.yaml")
    with pytest.raises(ScenarioError) as info:
        set_override(data, root, assignment)
    assert str(info.value) == expected


@pytest.mark.parametrize(
    ("sets", "expected"),
    [
        (["controller.horizon=-1"],
         ["--set controller.horizon=-1: controller.horizon: Input should be greater than 0 (got -1)"]),
        (["x0=[1, a]"],
         ["--set x0=[1, a]: x0.1: Input should be a valid number, unable to parse string as a"
          " number (got 'a')"]),
        (["controller.solvr=sqp"],
         ["--set controller.solvr=sqp: controller.solvr: unknown field 'solvr'; did you mean 'solver'?"]),
        (["controller={type: nmpc}"],
         ["--set controller={type: nmpc}: controller.horizon: required field missing"]),
        (["controller.type=lqr"],
         ["--set controller.type=lqr: controller.type: unknown type 'lqr'; known types: nmpc, ampc"]),
        # the cross-field error names period, which is still the file's value
        (["controller.horizon=0.01"],
         ["t.yaml:7:11: controller.period: must be <= horizon (got 0.1 > 0.01)"]),
    ],
)
def test_override_errors_name_the_argument(sets, expected):
    assert errors_of(VALID, sets) == expected


def test_file_and_override_problems_together():
    text = VALID.replace("name: demo", "name: demo\nname: again")
    assert errors_of(text, ["verbose=on", "nope"]) == [
        "t.yaml:2:1: name: duplicate key 'name' (first at line 1)",
        "--set nope: expected PATH=VALUE, e.g. controller.horizon=2.0",
        "--set verbose=on: verbose: Input should be a valid boolean (got 'on'; write true or false)",
    ]


# --------------------------------------------------------------------------- property

_LINE = re.compile(r"^(t\.yaml:(\d+):(\d+)|--set [^\n]*?): ")
_CHARS = list(":-[]{},#&*!|>'\"?%@`=~ \t\n\\") + ["x", "0", "9", ".", "e", "\x07", "é", "yes", "1e-3"]
_VALUES = ["'text'", "[1, [2]]", "{a: 1}", "yes", "-1", "null", "1e999", "", "*nope", "&a [*a]",
           "!!binary xx", "2021-13-45", "[]", "{type: lqr}", "{}", "0x1F", ".nan", "- 1"]
_EXTRA = ["foo: 1", "  solvr: x", "    extra: [1]", "name: dup", "  - amplitude: [3]", "controller:"]

_mutation = st.one_of(
    st.tuples(st.just("del_char"), st.integers(0, 400)),
    st.tuples(st.just("ins_char"), st.integers(0, 400), st.sampled_from(_CHARS)),
    st.tuples(st.just("del_line"), st.integers(0, 20)),
    st.tuples(st.just("dup_line"), st.integers(0, 20)),
    st.tuples(st.just("value"), st.integers(0, 20), st.sampled_from(_VALUES)),
    st.tuples(st.just("ins_line"), st.integers(0, 20), st.sampled_from(_EXTRA)),
)


def _mutate(text: str, mutations) -> str:
    for m in mutations:
        kind, at = m[0], m[1]
        lines = text.split("\n")
        if kind == "del_char" and text:
            i = at % len(text)
            text = text[:i] + text[i + 1:]
        elif kind == "ins_char":
            i = at % (len(text) + 1)
            text = text[:i] + m[2] + text[i:]
        elif kind == "del_line":
            del lines[at % len(lines)]
            text = "\n".join(lines)
        elif kind == "dup_line":
            i = at % len(lines)
            text = "\n".join(lines[: i + 1] + lines[i:])
        elif kind == "value":
            i = at % len(lines)
            head, sep, _ = lines[i].partition(": ")
            lines[i] = f"{head}{sep or ': '}{m[2]}"
            text = "\n".join(lines)
        elif kind == "ins_line":
            lines.insert(at % (len(lines) + 1), m[2])
            text = "\n".join(lines)
    return text


def _check_report(err: ScenarioError, text: str) -> None:
    assert err.problems
    for line in str(err).splitlines():
        match = _LINE.match(line)
        assert match, line
        if match[2]:
            assert 1 <= int(match[2]) <= text.count("\n") + 2 and int(match[3]) >= 1


@settings(max_examples=400, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_mutation, max_size=6))
def test_mutated_documents_fail_only_with_scenario_error(mutations):
    text = _mutate(VALID, mutations)
    try:
        load_model(Scenario, text, "t.yaml")
    except ScenarioError as err:
        _check_report(err, text)


@settings(max_examples=200, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])  # too_slow is wall time: a loaded machine
@given(st.lists(st.sampled_from(list("abcxz0123.=[]{},: -'\"") + [
    "controller", "horizon", "x0", "disturbance", "type", "nmpc"]), max_size=12).map("".join))
def test_random_overrides_fail_only_with_scenario_error(assignment):
    try:
        load_model(Scenario, VALID, "t.yaml", [assignment])
    except ScenarioError as err:
        _check_report(err, VALID)


def test_recursive_alias_is_a_validation_error_not_a_crash():
    text = VALID.replace("x0: [1.0, 0.0]", "x0: &a [*a]")
    assert errors_of(text)[0].startswith("t.yaml:2:5: x0.0: Input should be a valid number")


def test_yaml_module_is_untouched():
    # our resolver changes must not leak into PyYAML's own SafeLoader
    assert yaml.safe_load("a: yes\nb: 1e-3") == {"a": True, "b": "1e-3"}

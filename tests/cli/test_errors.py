"""One kind of argument error everywhere: exit 2 and ONE line on stderr naming the command
and the fix (never click's three-line usage block), with the closest names (difflib) for
commands, options, topics and runs."""

from __future__ import annotations

import click
import pytest

from conftest import rampc_in_process
from rampc_cli.api import run_scenario
from rampc_cli.cli import cli


def _commands(group: click.Group = cli, path=()):
    for name, cmd in sorted(group.commands.items()):
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, (*path, name))
        else:
            yield (*path, name)


def one_line_error(proc) -> str:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "Usage:" not in proc.stderr and "Try '" not in proc.stderr
    return lines[0]


@pytest.mark.parametrize("command", list(_commands()), ids=" ".join)
def test_every_command_answers_an_unknown_option_with_one_line(command, tmp_path):
    line = one_line_error(rampc_in_process(*command, "--no-such-option", cwd=tmp_path))
    assert f"rampc {' '.join(command)}" in line and "--help" in line


@pytest.mark.parametrize("args, expect", [
    (("rnu",), "did you mean run"),
    (("--bogus",), "no such option '--bogus'"),
    (("run",), "missing argument 'SCENARIO'"),
    (("run", "aircraft_nmpc", "--sed", "3"), "--seed"),
    (("compare",), "missing argument"),
    (("export", "aircraft_nmpc"), "missing option '--out'"),
    (("runs", "--format", "xml"), "'xml' is not one of"),
    (("figure", "bogus"), "no such command 'bogus'"),
    (("figure", "partition"), "missing argument"),
    (("schema", "x"), "unexpected extra argument"),
    (("sweep", "aircraft_nmpc", "--seeds", "x"), "--seeds x"),
    (("probe",), "missing argument"),
])
def test_argument_errors_of_each_command_family(args, expect, tmp_path):
    assert expect in one_line_error(rampc_in_process(*args, cwd=tmp_path))


@pytest.fixture(scope="module")
def one_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    run = run_scenario("aircraft_nmpc", duration=0.2, out=root / "runs")
    return root, run.path


def test_export_data_of_a_mistyped_topic_is_exit_2_with_the_closest(one_run, tmp_path):
    root, run = one_run
    line = one_line_error(rampc_in_process("export-data", run, "--topics", "/plant/yy", "--out", tmp_path))
    assert "/plant/yy" in line and "did you mean /plant/y" in line
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_mistyped_run_reference_gets_the_closest_folder(one_run):
    root, run = one_run
    group = run.parent.name  # runs/aircraft_nmpc
    line = one_line_error(rampc_in_process("show", f"runs/{group[:-1]}", cwd=root))
    assert f"did you mean runs/{group}" in line
    # a shipped scenario's name where a run is expected: its run folder is offered
    line = one_line_error(rampc_in_process("show", group, cwd=root))
    assert f"did you mean runs/{group}" in line
    line = one_line_error(rampc_in_process("export-data", "@nosuchname", cwd=root))
    assert "no run named 'nosuchname'" in line

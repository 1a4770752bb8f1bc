"""``rampc check SCENARIO``: the scenario's controller against the assumptions of its theorem
(:mod:`rampc_cli.guarantees`): constants and how they were obtained, tightened sets, a
verdict per item and one line, ``guaranteed`` or ``heuristic: …``."""

from __future__ import annotations

import json
import sys

import click


@click.command()
@click.argument("scenario")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE",
              help="Override a scenario value (YAML), repeatable, e.g. controller.l_x=8.")
@click.option("--json", "as_json", is_flag=True, help="Print the check as JSON (as the manifest records it).")
def check(scenario, sets, as_json):
    """What the scenario's controller can promise, assumption by assumption; exit 0 (2 if invalid).

    \b
    Examples:
      rampc check scenarios/poly2_eampc.yaml
      rampc check scenarios/crane_lampc.yaml --json
    """
    from rampc_cli.cli.arguments import scenario_file
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.guarantees.check import check_scenario, table
    from rampc_cli.scenario import load_scenario  # every config class: not for `rampc --help`

    scenario = scenario_file(scenario)  # a file or a shipped scenario's name

    try:
        scn = load_scenario(scenario, sets)
    except ScenarioError as err:
        click.echo(str(err), err=True)
        sys.exit(2)
    result = check_scenario(scn).as_dict()
    if as_json:
        click.echo(json.dumps(result, indent=2, ensure_ascii=False))
        return
    click.echo(f"scenario: {scenario} ({scn.name}: {scn.plant.type} / {scn.controller.type})")
    click.echo("\n".join(table(result)))

"""``rampc export SCENARIO --out DIR``: the explicit law of an EAMPC scenario as C99 source."""

from __future__ import annotations

import sys
from pathlib import Path

import click


@click.command()
@click.argument("scenario")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Directory for <name>.h, <name>.c and README.md.")
@click.option("--name", default="rampc_law", show_default=True, help="C prefix of the files and functions.")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help="Override a scenario field (repeatable).")
def export(scenario, out_dir, name, sets):
    """Write the explicit law of an EAMPC SCENARIO as dependency-free C99 (blockwise when the
    mp-QP is separable), with a README of its interface and worst-case operation count.

    \b
    Example:
      rampc export scenarios/pincherx_reach.yaml --out law/
    """
    from rampc_cli.cli.arguments import scenario_file
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.scenario import load_scenario

    scenario = scenario_file(scenario)  # a file or a shipped scenario's name
    from rampc_cli.solvers.explicit.export import write_c

    try:
        scn = load_scenario(scenario, list(sets))
    except ScenarioError as err:
        click.echo(str(err), err=True)
        sys.exit(2)
    from rampc_cli.controllers.eampc import EampcConfig

    if not isinstance(scn.controller, EampcConfig):
        click.echo(f"{scenario}: controller.type is {scn.controller.type!r}; only eampc has an "
                   "explicit law to export", err=True)
        sys.exit(2)
    try:
        ctrl = scn.controller.model_copy(update={"solver": "explicit"}).build(scn.plant.build())
        paths = write_c(ctrl.partition, Path(out_dir), name=name, source=Path(scenario).name)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    i = ctrl.partition.info
    ops = ctrl.partition.worst_case_ops()
    click.echo(f"exported {ctrl.partition.n_regions} regions in {len(i.get('blocks') or [1])} block(s) "
               f"({'complete' if i['complete'] else 'INCOMPLETE: ' + str(i.get('reason'))}); worst case "
               f"{ops['multiply_adds']} multiply-adds + {ops['comparisons']} comparisons per call")
    for p in paths:
        click.echo(str(p))

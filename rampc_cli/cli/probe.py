"""``rampc probe SCENARIO``: the hardware bus check of a scenario, on its own (no run directory)."""

from __future__ import annotations

import json
import sys

import click

from rampc_cli.cli.arguments import EXIT_INVALID, scenario_file


@click.command()
@click.argument("scenario")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE",
              help="Override a scenario field, e.g. --set backend.port=/dev/ttyUSB1 (repeatable).")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
def probe(scenario, sets, fmt):
    """Check SCENARIO's servo bus without moving anything: ping each servo, read its model,
    firmware, torque, mode, hardware error, voltage, temperature and position, and run the
    start-up check of `rampc run` (read-only; no run directory). Exit 0 when the bus is
    ready for `rampc run --armed`, 1 when it is not.

    \b
    Example:
      rampc probe pincherx_reach_hw --set backend.port=<port>
    """
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.scenario import load_scenario

    try:
        scn = load_scenario(scenario_file(scenario), sets)
    except ScenarioError as err:
        click.echo(str(err), err=True)
        sys.exit(EXIT_INVALID)
    if scn.backend.type != "dynamixel":
        click.echo(f"error: {scn.name}: backend {scn.backend.type} has no bus to probe; "
                   "`rampc probe` takes a hardware scenario (backend: {type: dynamixel}), "
                   "e.g. pincherx_reach_hw", err=True)
        sys.exit(EXIT_INVALID)
    from rampc_cli.backends.dynamixel.probe import probe as probe_bus

    report = probe_bus(scn.backend, scn.plant.build())
    if fmt == "json":
        click.echo(json.dumps(report.as_dict()))
    else:
        click.echo(f"bus {report.port} at {report.baud_rate} bit/s, servos "
                   f"{','.join(str(s.id) for s in report.servos)}:")
        for s in report.servos:
            click.echo(f"  {s.line()}")
        if report.gripper is not None:
            click.echo(f"  gripper at {report.gripper} mm")
        for p in report.problems:
            click.echo(f"problem: {p}", err=True)
        click.echo("ready: `rampc run --armed` may move this arm" if report.ok
                   else "not ready: fix the problems above, then probe again")
    sys.exit(0 if report.ok else 1)

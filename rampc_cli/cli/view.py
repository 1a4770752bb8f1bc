"""``rampc view``: a saved run streamed from its MCAP into a live Rerun viewer (or an .rrd)."""

from __future__ import annotations

import sys
from pathlib import Path

import click


@click.command("view")
@click.argument("run")
@click.option("--save", "save", type=click.Path(dir_okay=False),
              help="Write the recording to this .rrd instead of streaming it to a viewer.")
@click.option("--rerun-addr", metavar="HOST:PORT", envvar="RAMPC_RERUN_ADDR", show_envvar=True,
              help="The viewer to stream to (default 127.0.0.1:9876).")
def view(run, save, rerun_addr):
    """Stream a saved RUN (a directory, latest or @NAME) into a live Rerun viewer, with the
    layout of a live run: also runs made with --rerun off, and damaged logs (what they hold).

    \b
    Examples:
      rerun &                       # a viewer (or: rerun --serve-web --bind 127.0.0.1)
      rampc view latest
      rampc view @baseline --save baseline.rrd && rerun baseline.rrd
    """
    from rampc_cli.cli.arguments import set_rerun_addr
    from rampc_cli.cli.runs import resolve_refs
    from rampc_cli.record.replay import view_run
    from rampc_cli.record.rerun_sink import rerun_url, viewer_listening

    run_dir = resolve_refs([run], one=True)[0]
    if not (run_dir / "log.mcap").exists():
        click.echo(f"error: {run_dir}: no log.mcap (the run stopped before its loop started)", err=True)
        sys.exit(2)
    set_rerun_addr(rerun_addr)
    if not save and not viewer_listening(rerun_url()):
        click.echo(f"error: no Rerun viewer listens at {rerun_url()}; start one (`rerun`, or "
                   "`rerun --serve-web --bind 127.0.0.1`) or write a file with --save FILE.rrd", err=True)
        sys.exit(1)
    dest, n, note = view_run(run_dir, "save" if save else "connect", Path(save) if save else None,
                             warn=lambda msg: click.echo(f"warning: {msg}", err=True))
    if note:
        click.echo(f"log: {note}", err=True)
    click.echo(f"rerun: {n} messages of {run_dir}: {dest}")


@click.command("replay")
@click.argument("run")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE",
              help="Override the run's scenario, e.g. controller=lampc or controller.horizon=2 (repeatable).")
@click.option("--out", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="Where the replay's run directory is created.")
@click.option("--quiet", "-q", is_flag=True, help="Print only the replay's run directory.")
def replay(run, sets, out, quiet):
    """Feed a recorded RUN's measurements, open-loop, to another controller (its scenario with
    --set overrides) and log what it would have applied beside what was applied.

    Nothing is simulated: the replayed controller sees the recorded y at the recorded
    instants. The replay is a run directory of its own (`rampc show` / `export-data` it);
    /replay/u beside /plant/u; metrics.json holds the input difference (max, rms).

    \b
    Examples:
      rampc replay @arm_run --set controller=eampc --set controller.N=5
      rampc replay latest --set controller.horizon=2
    """
    from rampc_cli.cli.runs import resolve_refs
    from rampc_cli.runner.replay import replay as run_replay

    source = resolve_refs([run], one=True)[0]
    for need in ("log.mcap", "scenario.yaml"):
        if not (source / need).exists():
            click.echo(f"error: {source}: no {need}; replay needs a run's log and resolved scenario", err=True)
            sys.exit(2)
    outcome = run_replay(source, sets, Path(out), argv=["rampc", *sys.argv[1:]])
    m = outcome.metrics
    if outcome.note:
        click.echo(f"log: {outcome.note}", err=True)
    if not quiet:
        click.echo(f"replay: {m.get('steps_compared', 0)} recorded steps through "
                   f"{', '.join(sets) or 'the same controller'}: |u_replay − u_recorded| max "
                   f"{m.get('u_difference.max', float('nan')):.4g}, rms {m.get('u_difference.rms', float('nan')):.4g}")
    if outcome.error:
        click.echo(f"error: {outcome.error} (details in {outcome.run_dir.path / 'error.txt'})", err=True)
    click.echo(str(outcome.run_dir.path))
    sys.exit(0 if outcome.status == "completed" else 1)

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
    from rampc_cli.cli.main import set_rerun_addr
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

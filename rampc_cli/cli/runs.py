"""``rampc runs``: every run under a folder, filtered and sorted (the run index,
:mod:`rampc_cli.record.index`); and how every command reads a run reference."""

from __future__ import annotations

import csv
import io
import json
import os
import sys
from pathlib import Path

import click

EXIT_INVALID = 2


def runs_root() -> str:
    """Where run references (``latest``, ``@NAME``) are looked up: ``$RAMPC_RUNS`` or ``runs``."""
    return os.environ.get("RAMPC_RUNS", "runs")


def resolve_refs(refs, one: bool = False) -> list[Path]:
    """The run directories of the references; exits 2 with one line when one names none
    (or, with ``one``, when they name more than one run)."""
    from rampc_cli.record.index import RunRefError, resolve_all

    try:
        runs = resolve_all(refs, runs_root())
    except RunRefError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_INVALID)
    if one and len(runs) != 1:
        click.echo(f"error: {' '.join(map(str, refs))} names {len(runs)} runs; name one "
                   "(a run directory, latest or @NAME; `rampc runs` lists them)", err=True)
        sys.exit(EXIT_INVALID)
    return runs


def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        return ",".join(map(str, v))
    return "" if v is None else str(v)


@click.command("runs")
@click.argument("folder", required=False, type=click.Path(file_okay=False))
@click.option("--where", "where", multiple=True, metavar="KEY OP VALUE",
              help="Keep runs where KEY OP VALUE holds (OP: = != < <= > >= ~ contains); repeatable.")
@click.option("--sort", metavar="KEY", help="Sort by KEY (-KEY: descending); default: creation time.")
@click.option("--columns", metavar="K1,K2,...", help="Columns to show (any manifest field or metric).")
@click.option("--format", "form", type=click.Choice(["table", "json", "csv"]), default="table",
              show_default=True)
def runs(folder, where, sort, columns, form):
    """Every run under FOLDER (default: ./runs or $RAMPC_RUNS): name, scenario, setup, ending,
    guarantee verdict, metrics, tags.

    The run directories are the truth; an index (FOLDER/.rampc-index.sqlite) caches what their
    manifests say and is rebuilt when missing or stale. Any metric of metrics.json is a KEY.

    \b
    Examples:
      rampc runs --where controller=ampc --sort total_cost
      rampc runs --where "total_cost<10" --where tags=baseline --format csv
      rampc show @baseline          # the newest run named baseline; also: latest
    """
    from rampc_cli.record.index import DEFAULT_SHOW, RunIndex, parse_where

    for w in where:
        try:
            parse_where(w)
        except ValueError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(EXIT_INVALID)
    rows = RunIndex(folder or runs_root()).query(list(where), sort)
    cols = ["run", *([c.strip() for c in columns.split(",") if c.strip()] if columns else DEFAULT_SHOW)]
    if form == "json":
        click.echo(json.dumps(rows, indent=1))
        return
    if form == "csv":
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])
        click.echo(buf.getvalue(), nl=False)
        return
    table = [cols] + [[_cell(r.get(c)) for c in cols] for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(cols))]
    for row in table:
        click.echo("  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip())
    click.echo(f"{len(rows)} run{'s' if len(rows) != 1 else ''}", err=True)

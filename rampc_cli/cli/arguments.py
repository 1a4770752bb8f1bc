"""Arguments several commands share: a scenario (a file or a shipped name), ``--rerun-addr``."""

from __future__ import annotations

import os
import sys

import click

EXIT_INVALID = 2


def set_rerun_addr(addr: str | None) -> None:
    """Check --rerun-addr / $RAMPC_RERUN_ADDR (exit 2 when malformed) and hand it to the
    Rerun sink, which may live in the logger process, through the environment."""
    if not addr:
        return
    from rampc_cli.record.rerun_sink import ADDR_ENV, rerun_url  # imports Rerun: only when needed

    try:
        rerun_url(addr)
    except ValueError as exc:
        click.echo(f"error: --rerun-addr: {exc}", err=True)
        sys.exit(EXIT_INVALID)
    os.environ[ADDR_ENV] = addr


def scenario_file(arg: str) -> str:
    """A scenario argument as a file path: the file, or the shipped scenario of that name;
    exits 2 with the known names otherwise."""
    from rampc_cli.config.shipped import find_scenario

    try:
        return str(find_scenario(arg))
    except FileNotFoundError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_INVALID)

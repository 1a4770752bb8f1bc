"""``--rerun-addr`` / ``$RAMPC_RERUN_ADDR``, shared by ``rampc run`` and ``rampc view``."""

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

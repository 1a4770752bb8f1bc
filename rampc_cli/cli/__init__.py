"""The ``rampc`` command line: the only package that imports click."""

from rampc_cli.cli.main import cli, main

__all__ = ["cli", "main"]

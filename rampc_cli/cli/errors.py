"""The one error boundary of the command line.

Every command runs inside :class:`BoundaryGroup.invoke`: an anticipated failure becomes one
line on stderr (what, where, how to fix) and an exit code — click's own argument errors
too (:func:`usage_error`: one line with the command and ``--help``, not the usage block;
an unknown command with the closest names) — 2 for bad input (a scenario, an
argument, a path), 1 for a run or an operation that failed, 130 for an interrupt. The
Python traceback is printed only with the global ``--debug`` flag (``rampc --debug …``, or
``RAMPC_DEBUG=1``); a failed run keeps its traceback in ``error.txt`` either way.
"""

from __future__ import annotations

import difflib
import os
import sys
import traceback
from typing import NoReturn

import click

EXIT_FAILED, EXIT_INVALID, EXIT_INTERRUPTED = 1, 2, 130
_DEBUG_KEY = "rampc.debug"


def _one_line(text: str) -> str:
    return " ".join(str(text).split()) or "(no message)"


def describe(exc: BaseException) -> tuple[str, int]:
    """(one-line message, exit code) of an exception that reached the boundary."""
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.record.salvage import DamagedFile
    from rampc_cli.registry import PluginError

    if isinstance(exc, ScenarioError):
        return str(exc), EXIT_INVALID
    if isinstance(exc, PluginError):
        return f"error: {exc}", EXIT_INVALID
    if isinstance(exc, DamagedFile):
        return f"error: {exc}", EXIT_INVALID
    from rampc_cli.record.index import RunRefError

    if isinstance(exc, RunRefError):
        return f"error: {exc}", EXIT_INVALID
    from rampc_cli.backends.dynamixel.arming import HardwareError

    if isinstance(exc, HardwareError):  # the bus, a servo, a refusal: the message says what to do
        return f"error: {_one_line(exc)}", EXIT_FAILED
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", EXIT_INTERRUPTED
    if isinstance(exc, RecursionError):
        return ("error: the input is nested too deeply to process (a value or file with "
                "hundreds of nested lists/mappings); flatten it"), EXIT_INVALID
    if isinstance(exc, MemoryError):
        return ("error: out of memory: an input is far too large (a range, a grid, a file); "
                "make it smaller"), EXIT_INVALID
    if isinstance(exc, ValueError) and "null byte" in str(exc):
        return "error: a path contains a NUL byte (\\0); remove it", EXIT_INVALID
    if isinstance(exc, (FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError)):
        where = f"{exc.filename}: " if exc.filename else ""
        return f"error: {where}{exc.strerror or exc}; check the path", EXIT_INVALID
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return f"error: {where}{exc.strerror or exc}", EXIT_FAILED
    if isinstance(exc, OverflowError):
        return (f"error: a number is out of range ({_one_line(exc)}); use a finite value of "
                "reasonable size"), EXIT_INVALID
    return (f"error: {type(exc).__name__}: {_one_line(exc)} (this is a bug in rampc or an "
            "unexpected input; rerun with --debug for the traceback)"), EXIT_FAILED


def did_you_mean(word: str, choices, n: int = 3) -> str:
    """``"; did you mean X?"`` (difflib's closest of ``choices``), or ``""``."""
    close = difflib.get_close_matches(word, list(choices), n=n)
    return f"; did you mean {' or '.join(close)}?" if close else ""


def usage_error(exc: click.UsageError) -> NoReturn:
    """A bad argument or option as ONE line naming the command and the fix; exit 2."""
    path = exc.ctx.command_path if exc.ctx is not None else "rampc"
    message = _one_line(exc.format_message()).rstrip(".")
    if message[:1].isupper() and not message[1:2].isupper():
        message = message[0].lower() + message[1:]
    click.echo(f"error: {path}: {message} (see `{path} --help`)", err=True)
    sys.exit(EXIT_INVALID)


def _set_debug(ctx: click.Context, _param, value: bool) -> None:
    if value:
        ctx.meta[_DEBUG_KEY] = True


class BoundaryGroup(click.Group):
    """A click group with a ``--debug`` flag whose commands fail with one line, not a traceback."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.params.append(click.Option(
            ["--debug"], is_flag=True, expose_value=False, is_eager=True, callback=_set_debug,
            help="On an unexpected error print the Python traceback (also: RAMPC_DEBUG=1)."))

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        try:
            return super().parse_args(ctx, args)
        except click.UsageError as exc:
            usage_error(exc)

    def resolve_command(self, ctx: click.Context, args: list[str]):
        name = args[0] if args else ""
        if name and not name.startswith("-") and self.get_command(ctx, name) is None:
            hint = did_you_mean(name, self.list_commands(ctx))
            known = hint or "; commands: " + ", ".join(self.list_commands(ctx))
            raise click.UsageError(f"no command {name!r}{known}", ctx)
        return super().resolve_command(ctx, args)

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:  # a sub-command's arguments: one line, not the usage block
            usage_error(exc)
        except click.ClickException as exc:
            click.echo(f"error: {_one_line(exc.format_message())}", err=True)
            ctx.exit(exc.exit_code)
        except (click.exceptions.Exit, click.Abort, SystemExit):
            raise
        except (Exception, KeyboardInterrupt, RecursionError, MemoryError) as exc:  # noqa: BLE001
            if ctx.meta.get(_DEBUG_KEY) or os.environ.get("RAMPC_DEBUG") == "1":
                traceback.print_exc(file=sys.stderr)
            message, code = describe(exc)
            click.echo(message, err=True)
            ctx.exit(code)

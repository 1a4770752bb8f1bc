"""``rampc figure …``: the dissertation's figures drawn from a run's MCAP (plotting lives in
:mod:`rampc_cli.analysis.figures`)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from rampc_cli.scenario import load_scenario


@click.group()
def figure():
    """Dissertation figures drawn from a run's MCAP (Figs 2.5, 3.3–3.5, 4.4–4.6, 5.2–5.3)."""


def _run_dir(run) -> Path:
    from rampc_cli.analysis.compare import resolve_run

    try:
        return resolve_run(run)
    except FileNotFoundError as exc:
        raise click.ClickException(str(exc)) from None


def _log(run):
    from rampc_cli.record.salvage import read_log

    log = read_log(_run_dir(run) / "log.mcap")
    if log.note:
        click.echo(f"log: {log.note}", err=True)
    return log


def _report(path, summary=None) -> None:
    if summary:
        click.echo(summary)
    click.echo(f"plot: {path}")


@figure.command()
@click.argument("run", type=click.Path(exists=True))
@click.option("--at", "at", type=float, default=3.0, show_default=True,
              help="Re-plan time t_k [s] (the nearest logged one is used).")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="PNG to write.")
def uncertainty(run, at, out):
    """Fig 2.5: radius of Ŵ_k(t) over the horizon at t_k against θ (ampc/minmax runs)."""
    from rampc_cli.analysis.figures.ampc import plot_uncertainty

    try:
        path, summary = plot_uncertainty(_log(run), at, Path(out))
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    _report(path, summary)


@figure.command()
@click.argument("run", type=click.Path(exists=True))
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Directory for the PNGs (default: the run directory).")
def lampc(run, out_dir):
    """Figs 3.3–3.5 (states/input, V(x̄(t_k)), intervals and horizons) of a LAMPC RUN."""
    from rampc_cli.analysis.figures.lampc import format_summary, write_figures

    try:
        paths, summary = write_figures(_run_dir(run), out_dir)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(format_summary(summary))
    for p in paths:
        click.echo(str(p))


@figure.command()
@click.argument("run", type=click.Path(exists=True))
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="PNG to write.")
def sigma(run, out):
    """σ_k against the true f(x_k) (Fig 4.6 / 5.3) for an EAMPC RUN."""
    from rampc_cli.analysis.figures.eampc import plot_sigma

    try:
        path, summary = plot_sigma(_log(run), Path(out))
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    _report(path, summary)


@figure.command()
@click.argument("run", type=click.Path(exists=True))
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="PNG to write.")
def states(run, out):
    """States and inputs of RUN (Fig 4.4 / 4.5 / 5.2)."""
    from rampc_cli.analysis.compare import load_runs, plot

    try:
        runs = load_runs([run])
    except FileNotFoundError as exc:
        raise click.ClickException(str(exc)) from None
    _report(plot(runs, Path(out)))


@figure.command()
@click.argument("scenario", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="PNG to write.")
@click.option("--axes", "ax_idx", default="0,1", show_default=True,
              help="The two components of θ = (x, σ) on the axes (0-based).")
@click.option("--fix", default="", help="Values of all of θ (the axes' entries are ignored); default 0.")
@click.option("--grid", default=300, show_default=True, help="Grid points per axis.")
def partition(scenario, out, ax_idx, fix, grid):
    """A 2-D slice of the explicit partition of an EAMPC SCENARIO."""
    from rampc_cli.analysis.figures.eampc import plot_partition
    from rampc_cli.yamlio import ScenarioError

    try:
        scn = load_scenario(scenario)
    except ScenarioError as err:
        click.echo(str(err), err=True)
        sys.exit(2)
    try:
        axes = tuple(int(v) for v in ax_idx.split(","))
        path, summary = plot_partition(scn, Path(out), axes, fix, grid)
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    _report(path, summary)

"""``rampc sweep``: Monte Carlo over seeds × a parameter grid, locally or on Dask (see
:mod:`rampc_cli.sweep.run`). ``points`` parses and validates the points, ``executors`` runs
them, ``lock`` keeps one live process per sweep folder, ``summary`` reads the records and
aggregates them, ``table`` writes the points' Parquet table, ``plot`` draws a metric
against the grid; ``warm`` keeps the worker processes."""

from rampc_cli.sweep.executors import Executor, run_point
from rampc_cli.sweep.plot import plot_sweep
from rampc_cli.sweep.points import Point, make_points, parse_grid, parse_seeds, validate_points
from rampc_cli.sweep.run import SweepResult, run_sweep
from rampc_cli.sweep.summary import aggregate, is_sweep, load_sweep, render_summary

__all__ = ["Executor", "Point", "SweepResult", "aggregate", "is_sweep", "load_sweep", "make_points",
           "parse_grid", "parse_seeds", "plot_sweep", "render_summary", "run_point", "run_sweep",
           "validate_points"]

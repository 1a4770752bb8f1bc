"""``rampc figure …``: the dissertation's figures drawn from a run's MCAP (plotting lives in
:mod:`rampc_cli.analysis.figures`)."""

from __future__ import annotations

import sys
from pathlib import Path

import click


@click.group()
def figure():
    """Dissertation figures drawn from a run's MCAP (Figs 2.5, 3.3–3.5, 4.4–4.6, 5.2–5.3,
    5.7–5.8).

    --out is the PNG to write (default: a file in the run directory; `figure lampc` writes
    three, `figure arm` two: --out is their file stem or directory).

    \b
    Example:
      rampc figure sigma runs/poly2_eampc/<run> --out fig46.png
    """


def _run_dir(run) -> Path:
    """The run a reference names (a directory, its log, ``latest``, ``@NAME``)."""
    from rampc_cli.analysis.compare import resolve_run
    from rampc_cli.cli.runs import resolve_refs

    try:
        return resolve_run(resolve_refs([run], one=True)[0])
    except FileNotFoundError as exc:
        raise click.ClickException(str(exc)) from None


def _log(run):
    from rampc_cli.record.salvage import read_log

    log = read_log(_run_dir(run) / "log.mcap")
    if log.note:
        click.echo(f"log: {log.note}", err=True)
    return log


def _out(run, out, default: str) -> Path:
    """``--out`` as given, else ``default`` in the run directory."""
    return Path(out) if out else _run_dir(run) / default


def _report(path, summary=None) -> None:
    if summary:
        click.echo(summary)
    click.echo(f"plot: {path}")


@figure.command()
@click.argument("run")
@click.option("--at", "at", type=float, default=3.0, show_default=True,
              help="Re-plan time t_k [s] (the nearest logged one is used).")
@click.option("--out", type=click.Path(dir_okay=False),
              help="PNG to write (default: RUN/fig_uncertainty.png).")
def uncertainty(run, at, out):
    """Fig 2.5: radius of Ŵ_k(t) over the horizon at t_k against θ (ampc/minmax runs).

    \b
    Example:
      rampc figure uncertainty runs/aircraft_ampc_statedep/<run> --at 3 --out fig25.png
    """
    from rampc_cli.analysis.figures.ampc import plot_uncertainty

    try:
        path, summary = plot_uncertainty(_log(run), at, _out(run, out, "fig_uncertainty.png"))
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    _report(path, summary)


LAMPC_FIGURES = (("states", "fig3_3_states"), ("value", "fig3_4_value"),
                 ("intervals", "fig3_5_intervals"))


def lampc_targets(run_dir: Path, out: str | None, figures=LAMPC_FIGURES) -> list[Path]:
    """The PNGs of a figure command that writes several (``figure lampc``, ``figure arm``):
    ``--out`` ending in ``.png`` is a file stem (``fig3.png`` → ``fig3_states.png``,
    ``fig3_value.png``, ``fig3_intervals.png``), any other ``--out`` a directory (created)
    for ``fig3_3_states.png`` …; default: RUN."""
    if out and Path(out).suffix.lower() == ".png":
        p = Path(out)
        return [p.with_name(f"{p.stem}_{short}.png") for short, _ in figures]
    d = Path(out) if out else run_dir
    return [d / f"{name}.png" for _, name in figures]


class BadInput(click.ClickException):
    """One line and exit 2 (a run or an argument the command cannot take)."""

    exit_code = 2


@figure.command()
@click.argument("run")
@click.option("--out", type=click.Path(),
              help="A file stem (fig3.png → fig3_states.png, fig3_value.png, fig3_intervals.png) "
                   "or a directory for fig3_3_states.png, fig3_4_value.png, fig3_5_intervals.png "
                   "(default: the run directory).")
def lampc(run, out):
    """Figs 3.3–3.5 (states/input, V(x̄(t_k)), intervals and horizons) of a LAMPC RUN.

    \b
    Example:
      rampc figure lampc runs/crane_lampc/<run> --out fig3.png
    """
    from rampc_cli.analysis.figures.lampc import (
        format_summary,
        lampc_summary,
        plot_intervals,
        plot_states,
        plot_value,
    )

    run_dir = _run_dir(run)
    targets = lampc_targets(run_dir, out)
    if out and Path(out).is_file() and Path(out).suffix.lower() != ".png":
        raise click.ClickException(f"--out {out}: a file that is not a .png; give a directory "
                                   "or a file stem such as fig3.png")
    try:
        log = _log(run)
        summary = lampc_summary(log)
        targets[0].parent.mkdir(parents=True, exist_ok=True)
        paths = [draw(log, target) for draw, target in zip((plot_states, plot_value, plot_intervals),
                                                          targets)]
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(format_summary(summary))
    for p in paths:
        click.echo(f"plot: {p}")


ARM_FIGURES = (("path", "fig5_7_path"), ("joints", "fig5_8_joints"))


@figure.command()
@click.argument("run")
@click.option("--out", type=click.Path(),
              help="A file stem (arm.png → arm_path.png, arm_joints.png) or a directory for "
                   "fig5_7_path.png, fig5_8_joints.png (default: the run directory).")
def arm(run, out):
    """Figs 5.7–5.8 of a PincherX RUN: the gripper's 3-D path with the target; its position
    and the joint angles against their targets over time.

    \b
    Example:
      rampc figure arm runs/pincherx_reach/<run> --out arm.png
    """
    from rampc_cli.analysis.figures.arm import arm_summary, plot_joints, plot_path

    run_dir = _run_dir(run)
    targets = lampc_targets(run_dir, out, ARM_FIGURES)
    if out and Path(out).is_file() and Path(out).suffix.lower() != ".png":
        raise BadInput(f"--out {out}: a file that is not a .png; give a directory or a file "
                       "stem such as arm.png")
    log = _log(run)
    try:
        summary = arm_summary(log)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    targets[0].parent.mkdir(parents=True, exist_ok=True)
    click.echo(summary)
    for draw, target in zip((plot_path, plot_joints), targets):
        click.echo(f"plot: {draw(log, target)}")


@figure.command()
@click.argument("run")
@click.option("--out", type=click.Path(dir_okay=False),
              help="PNG to write (default: RUN/fig_sigma.png).")
def sigma(run, out):
    """σ_k against the true f(x_k) (Fig 4.6 / 5.3) for an EAMPC RUN.

    \b
    Example:
      rampc figure sigma runs/poly2_eampc/<run> --out fig46.png
    """
    from rampc_cli.analysis.figures.eampc import plot_sigma

    try:
        path, summary = plot_sigma(_log(run), _out(run, out, "fig_sigma.png"))
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    _report(path, summary)


@figure.command()
@click.argument("run")
@click.option("--out", type=click.Path(dir_okay=False),
              help="PNG to write (default: RUN/fig_states.png).")
def states(run, out):
    """States and inputs of RUN with the constraint bounds (Fig 4.4 / 4.5 / 5.2).

    \b
    Example:
      rampc figure states runs/twolink_eampc/<run> --out fig52.png
    """
    from rampc_cli.analysis.compare import load_runs, plot, states_title

    try:
        runs = load_runs([_run_dir(run)])
    except FileNotFoundError as exc:
        raise click.ClickException(str(exc)) from None
    _report(plot(runs, _out(run, out, "fig_states.png"), title=states_title(runs[0])))


@figure.command()
@click.argument("scenario")
@click.option("--out", default="partition.png", show_default=True, type=click.Path(dir_okay=False),
              help="PNG to write.")
@click.option("--axes", "ax_idx", default=None,
              help="The two components of θ = (x, σ) on the axes (0-based; default: the two "
                   "parameters of the block with the most regions, e.g. x1 and σ1).")
@click.option("--fix", default="", help="Values of all of θ (the axes' entries are ignored); "
                                        "default 0, stated on the figure.")
@click.option("--grid", default=300, show_default=True, help="Grid points per axis.")
@click.option("--run", "run", default=None, type=click.Path(exists=True),
              help="A run of this scenario: report the share of its updates served explicitly.")
def partition(scenario, out, ax_idx, fix, grid, run):
    """A 2-D slice of the explicit partition of an EAMPC SCENARIO, and its complexity report."""
    from rampc_cli.analysis.figures.eampc import plot_partition
    from rampc_cli.cli.arguments import scenario_file
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.scenario import load_scenario

    scenario = scenario_file(scenario)  # a file or a shipped scenario's name

    try:
        scn = load_scenario(scenario)
    except ScenarioError as err:
        click.echo(str(err), err=True)
        sys.exit(2)
    try:
        axes = None
        if ax_idx is not None:
            parts = ax_idx.split(",")
            if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
                raise ValueError(f"--axes {ax_idx}: give two 0-based components of θ = (x, σ), "
                                 "e.g. --axes 0,2")
            axes = tuple(int(p) for p in parts)
        share = None
        if run is not None:
            import json

            share = json.loads((_run_dir(run) / "metrics.json").read_text()).get("explicit_share")
        path, summary = plot_partition(scn, Path(out), axes, fix, grid, explicit_share=share)
    except ValueError as exc:  # --axes, --fix, not an EAMPC scenario: bad input
        raise BadInput(str(exc)) from None
    except OSError as exc:
        raise click.ClickException(str(exc)) from None
    _report(path, summary)


@figure.command()
@click.argument("sweep", type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(dir_okay=False),
              help="PNG to write (default: SWEEP/fig_delay.png).")
def delay(sweep, out):
    """Cost and largest violation against τ/δ, with and without delay compensation, from a
    SWEEP over backend.compute_delay.tau (and controller.delay_compensation).

    \b
    Example:
      rampc sweep scenarios/aircraft_nmpc.yaml --set backend.compute_delay.type=fixed \\
        --grid backend.compute_delay.tau=0,0.05 --grid controller.delay_compensation=none,predict
      rampc figure delay runs/sweeps/<sweep>
    """
    from rampc_cli.record.salvage import DamagedFile
    from rampc_cli.sweep.delay_figure import plot_delay

    target = Path(out) if out else Path(sweep) / "fig_delay.png"
    try:
        path, summary = plot_delay(Path(sweep), target)
    except (ValueError, OSError, DamagedFile) as exc:
        raise click.ClickException(str(exc)) from None
    _report(path, summary)

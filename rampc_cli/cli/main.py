"""The ``rampc`` command line: run, validate, list, show, compare, schema."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from rampc_cli.cli.errors import BoundaryGroup
from rampc_cli.scenario import load_scenario

EXIT_INVALID = 2


def invalid(err) -> None:
    click.echo(str(err), err=True)
    sys.exit(EXIT_INVALID)


@click.group(cls=BoundaryGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rampc")
def cli():
    """Robust adaptive MPC experiments: describe one in YAML, run it, compare runs."""


@cli.command()
@click.argument("scenario", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="Where run directories are created.")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE",
              help="Override a scenario field, e.g. --set controller.horizon=2.0 (repeatable).")
@click.option("--seed", type=int, help="Override the scenario seed.")
@click.option("--duration", type=float, help="Override the simulated duration [s].")
@click.option("--rerun", type=click.Choice(["auto", "connect", "spawn", "save", "off"]),
              default="auto", show_default=True,
              help="auto: stream to a viewer on :9876 if one listens, and save recording.rrd.")
@click.option("--quiet", "-q", is_flag=True, help="Print only the run directory.")
@click.option("--armed", is_flag=True, help="Allow a hardware backend to move the robot (torque on).")
def run(scenario, out, sets, seed, duration, rerun, quiet, armed):
    """Validate SCENARIO, run its closed loop and log it; prints the run directory last."""
    from rampc_cli.runner import execute
    from rampc_cli.yamlio import ScenarioError

    try:
        scn = load_scenario(scenario, sets, seed, duration)
    except ScenarioError as err:
        invalid(err)
    # the hardware backend enables torque only when this says 1: an exported variable left in
    # the shell cannot arm a run without the flag
    os.environ["RAMPC_ARMED"] = "1" if armed else "0"
    say = (lambda *a, **k: None) if quiet else click.echo
    warn = (lambda msg: None) if quiet else (lambda msg: click.echo(f"warning: {msg}", err=True))
    say(f"rampc: {scn.name} — {scn.plant.type} / {scn.controller.type} / {scn.backend.type}, "
        f"{scn.duration:g} s, seed {scn.seed}")
    outcome = execute(scn, Path(out), rerun=rerun, source=scenario, argv=["rampc", *sys.argv[1:]],
                      show_progress=not quiet and sys.stdout.isatty(), warn=warn)
    m = outcome.metrics
    if not quiet:
        if outcome.rerun_destination:
            say(f"rerun: {outcome.rerun_destination}")
        say(f"status: {outcome.status} after {m.get('updates', 0)} updates in "
            f"{outcome.wall_time:.2f} s wall ({m.get('fallbacks', 0)} fallbacks)")
        if m.get("updates"):
            say(f"total cost ∫L dt = {m['total_cost']:.4g}; solve time median "
                f"{m.get('solve_time_ms.median', float('nan')):.3f} ms, "
                f"p95 {m.get('solve_time_ms.p95', float('nan')):.3f} ms")
        report_events(outcome.run_dir.path / "log.mcap", say)
        if outcome.error:
            click.echo(f"error: {outcome.error} (details in {outcome.run_dir.path / 'error.txt'})",
                       err=True)
    click.echo(str(outcome.run_dir.path))
    sys.exit({"completed": 0, "interrupted": 130}.get(outcome.status, 1))


def report_events(mcap_path: Path, say, shown: int = 3) -> None:
    """Echo the controller's start-up information (bounds, partition size…) and a digest of
    the warnings and errors the run logged."""
    from rampc_cli.record.mcap_read import read_mcap

    if not mcap_path.exists():
        return
    log = read_mcap(mcap_path)
    events = list(zip(log.times.get("/controller/event", []), log.messages.get("/controller/event", [])))
    t_last = events[-1][0] if events else 0.0
    for t, e in events:  # start-up information, and how the run ended (e.g. a stop rule)
        if e["level"] == "info" and (t == 0.0 or (t == t_last and t > 0)):
            say(f"info: {e['message']}")
    for level in ("warning", "error"):
        msgs = [e["message"] for _, e in events if e["level"] == level]
        if msgs:
            more = f" (+{len(msgs) - shown} more in /controller/event)" if len(msgs) > shown else ""
            say(f"{len(msgs)} {level}{'s' if len(msgs) > 1 else ''}: " + "; ".join(msgs[:shown]) + more)


@cli.command()
@click.argument("scenarios", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False))
def validate(scenarios):
    """Check scenario files; exit 0 when all are valid, 2 otherwise."""
    from rampc_cli.yamlio import ScenarioError

    bad = 0
    for path in scenarios:
        try:
            scn = load_scenario(path)
            click.echo(f"ok: {path} ({scn.name}: {scn.plant.type} / {scn.controller.type})")
        except ScenarioError as err:
            bad += 1
            click.echo(str(err), err=True)
    sys.exit(EXIT_INVALID if bad else 0)


KINDS = ("plants", "controllers", "disturbances", "noise", "backends", "costs")


@cli.command(name="list")
@click.argument("kind", required=False, type=click.Choice(KINDS))
def list_(kind):
    """The catalogue of components usable as `type:` in a scenario."""
    from rampc_cli.registry import catalogue

    for k in [kind] if kind else KINDS:
        click.echo(f"{k}:")
        for name, cls in catalogue(k).items():
            summary = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
            click.echo(f"  {name:<14} {summary}")


@cli.command()
def schema():
    """Print the scenario JSON Schema (for editors and validators)."""
    from rampc_cli.scenario import Scenario

    click.echo(json.dumps(Scenario.model_json_schema(), indent=2))


def pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
        return True
    except (OSError, TypeError, ValueError):
        return False


@cli.command()
@click.argument("run_dir", type=click.Path(exists=True))
@click.option("--repair", is_flag=True,
              help="Rebuild a missing or damaged metrics.json / manifest.json from the log.")
def show(run_dir, repair):
    """One run's summary: status, scenario, metrics, channels."""
    from rampc_cli.analysis.compare import fmt, resolve_run
    from rampc_cli.analysis.metrics import compute_metrics
    from rampc_cli.record.salvage import read_log, repair_run, try_json_object

    d = Path(run_dir)
    d = d.parent if d.is_file() else d
    manifest, manifest_problem = try_json_object(d / "manifest.json")
    if manifest_problem and not (d / "manifest.json").exists():
        manifest_problem = None  # no manifest at all: said below if nothing else is there
    status = str(manifest.get("status", "unknown"))
    if status == "running" and not pid_alive(manifest.get("pid")):
        status = f"running (stale: process {manifest.get('pid')} is gone; the run was killed)"
    try:
        d = resolve_run(d)
    except FileNotFoundError as exc:
        if not manifest:
            click.echo(f"error: {manifest_problem or exc}", err=True)
            sys.exit(EXIT_INVALID)
        click.echo(f"run:       {d}\nstatus:    {status} — {manifest.get('error')}\n"
                   f"log:       none (the run stopped before its loop started; see error.txt)")
        return
    log = read_log(d / "log.mcap", decode_all=True)
    scn = log.scenario
    part = lambda key: (scn.get(key) or {}).get("type", "?") if isinstance(scn.get(key), dict) else "?"  # noqa: E731
    click.echo(f"run:       {d}")
    click.echo(f"status:    {status}" + (f" — {manifest['error']}" if manifest.get("error") else ""))
    if manifest_problem:
        click.echo(f"manifest:  {manifest_problem}" + ("" if repair else " (rampc show --repair rebuilds it)"))
    click.echo(f"scenario:  {scn.get('name')} — {str(scn.get('description', '')).strip()}")
    click.echo(f"setup:     {part('plant')} / {part('controller')} / "
               f"{part('backend')}, {scn.get('duration')} s, seed {scn.get('seed')}")
    click.echo(f"created:   {manifest.get('created')}  ended: {manifest.get('ended')}  "
               f"wall: {manifest.get('wall_time_s')} s")
    click.echo(f"commit:    {manifest.get('git_commit')}")
    if log.note:
        click.echo(f"log:       {log.note}")
    try:
        metrics = compute_metrics(log) if log.messages else {}
    except Exception as exc:  # noqa: BLE001 - a damaged log: say so, show the rest
        metrics, why = {}, f"{type(exc).__name__}: {exc}"
        click.echo(f"metrics:   cannot be computed from this log ({why[:120]})")
    else:
        click.echo("metrics:")
        for k, v in metrics.items():
            click.echo(f"  {k:<26} {fmt(v)}")
    _, metrics_problem = try_json_object(d / "metrics.json")
    if metrics_problem and not repair:
        click.echo(f"note:      {metrics_problem} (rampc show --repair rebuilds it from the log)")
    click.echo("channels:")
    for topic in log.topics():
        click.echo(f"  {topic:<26} {len(log.messages[topic])} messages")
    if repair:
        for line in repair_run(d, log, metrics, manifest_problem, metrics_problem):
            click.echo(f"repair:    {line}")


@cli.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path(exists=True))
@click.option("--format", "form", type=click.Choice(["table", "markdown", "json"]), default="table",
              show_default=True)
@click.option("--plot", type=click.Path(dir_okay=False), help="Write an overlay of states and inputs (PNG).")
@click.option("--metric", default="total_cost", show_default=True,
              help="For a sweep with one gridded parameter: the metric --plot draws against it.")
def compare(runs, form, plot, metric):
    """Metrics of RUNS side by side (read from their MCAP logs), with the change to the first.

    A sweep directory gives, per grid point, mean / std / min / max of every metric over
    its seeds; --plot then draws METRIC against the gridded parameter (or, without a grid,
    the spread of the states over the seeds)."""
    from rampc_cli.analysis.compare import load_runs, render
    from rampc_cli.analysis.compare import plot as draw
    from rampc_cli.sweep import is_sweep, plot_sweep, render_summary

    sweeps = [Path(r) for r in runs if is_sweep(Path(r))]
    singles = [r for r in runs if not is_sweep(Path(r))]
    for i, sw in enumerate(sweeps):
        click.echo(render_summary(sw, form))
        if plot:
            target = Path(plot) if len(sweeps) == 1 else Path(plot).with_stem(f"{Path(plot).stem}-{i}")
            try:
                click.echo(f"plot: {plot_sweep(sw, target, metric)}", err=form == "json")
            except ValueError as exc:
                click.echo(f"error: {exc}", err=True)
                sys.exit(EXIT_INVALID)
    if not singles:
        return
    try:
        loaded = load_runs(singles)
    except FileNotFoundError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_INVALID)
    click.echo(render(loaded, form))
    if plot and not sweeps:
        click.echo(f"plot: {draw(loaded, Path(plot))}", err=form == "json")


@cli.command()
@click.argument("scenario", type=click.Path(exists=True, dir_okay=False))
@click.option("--seeds", help="Seeds to run: A..B (inclusive) and/or a comma list, e.g. 0..63.")
@click.option("--grid", "grid", multiple=True, metavar="PATH=V1,V2,...",
              help="Grid over a field, e.g. --grid controller.horizon=1.0,1.5 (repeatable: product).")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True)
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes (default: CPU count).")
@click.option("--address", help="Dask scheduler address (tcp://HOST:8786); default: a LocalCluster.")
@click.option("--name", help="Sweep directory name under --out (default: <scenario>-sweep).")
@click.option("--resume", is_flag=True, help="Complete an interrupted sweep, skipping finished points.")
@click.option("--out", default="runs", show_default=True, type=click.Path(file_okay=False))
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help="Override for every point.")
@click.option("--duration", type=float, help="Override the simulated duration [s].")
@click.option("--quiet", "-q", is_flag=True, help="Print only the sweep directory.")
def sweep(scenario, seeds, grid, executor, workers, address, name, resume, out, sets, duration, quiet):
    """Run SCENARIO over seeds × a parameter grid; prints the aggregate, then the sweep dir."""
    import signal

    from rampc_cli.sweep import parse_grid, parse_seeds, render_summary, run_sweep
    from rampc_cli.yamlio import ScenarioError

    try:
        seed_list, grid_list = parse_seeds(seeds), parse_grid(grid)
    except ValueError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_INVALID)
    if address and executor != "dask":
        click.echo("error: --address needs --executor dask", err=True)
        sys.exit(EXIT_INVALID)

    def to_interrupt(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, to_interrupt)
    bar = None
    if not quiet and sys.stdout.isatty():
        from tqdm import tqdm

        bar = tqdm(unit="run", desc="sweep", leave=False)

    def progress(c):
        if bar is not None:
            bar.total = c["total"]
            bar.n = c["done"]
            bar.set_postfix_str(f"failed {c['failed']}, remaining {c['total'] - c['done']}")
            bar.refresh()

    try:
        result = run_sweep(scenario, sets=sets, duration=duration, grid=grid_list, seeds=seed_list,
                           executor=executor, workers=workers, address=address, name=name, out=out,
                           resume=resume, progress=progress)
    except ScenarioError as err:
        invalid(err)
    except RuntimeError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    finally:
        if bar is not None:
            bar.close()
    if not quiet:
        click.echo(render_summary(result.path))
        click.echo(f"wall time {result.wall_time:.2f} s")
    click.echo(str(result.path))
    sys.exit({"completed": 0, "interrupted": 130}.get(result.status, 1))


def _register_commands() -> None:
    from rampc_cli.cli.emulate import emulate
    from rampc_cli.cli.figure import figure

    cli.add_command(figure)
    cli.add_command(emulate)


_register_commands()


def main():
    cli(prog_name="rampc")


if __name__ == "__main__":
    main()

"""The ``rampc`` command line: run, validate, list, show, compare, schema."""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import click

from rampc_cli.cli.arguments import scenario_file, set_rerun_addr
from rampc_cli.cli.errors import BoundaryGroup

EXIT_INVALID = 2


def invalid(err) -> None:
    click.echo(str(err), err=True)
    sys.exit(EXIT_INVALID)


@click.group(cls=BoundaryGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rampc")
@click.option("--plugin", "plugins", multiple=True, metavar="FILE.py", type=click.Path(dir_okay=False),
              help="Load components from a local Python file you trust (its rampc_plugins "
                   "mapping); repeatable; also RAMPC_PLUGINS (os.pathsep-separated).")
def cli(plugins):
    """Robust adaptive MPC experiments: describe one in YAML, run it, compare runs.

    \b
    Examples:
      rampc run pincherx_reach              # a shipped scenario, by name
      rampc list scenarios                  # what ships; `rampc init NAME` copies one
      rampc compare RUN_A RUN_B --plot ab.png
    Shell completion (bash): eval "$(_RAMPC_COMPLETE=bash_source rampc)"
      rampc --plugin my_plant.py run my_scenario.yaml   # your own component (docs/your-own-system.md)
    """
    from rampc_cli.registry import ensure_plugins, load_plugin_file

    for path in plugins:
        load_plugin_file(path)
    ensure_plugins()


def complete_scenario(ctx, param, incomplete: str):
    """Shell completion of a scenario argument: the shipped names, then .yaml files."""
    from click.shell_completion import CompletionItem

    from rampc_cli.config.shipped import shipped

    items = [CompletionItem(n) for n in shipped() if n.startswith(incomplete)]
    return items + [CompletionItem(incomplete, type="file")]


@cli.command()
@click.argument("scenario", shell_complete=complete_scenario)
@click.option("--out", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="Where run directories are created.")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE",
              help="Override a scenario field, e.g. --set controller.horizon=2.0 (repeatable).")
@click.option("--seed", type=int, help="Override the scenario seed.")
@click.option("--duration", type=float, help="Override the simulated duration [s].")
@click.option("--rerun", type=click.Choice(["auto", "connect", "spawn", "save", "off"]),
              default="auto", show_default=True,
              help="auto: stream to a viewer (--rerun-addr) if one listens, and save recording.rrd.")
@click.option("--rerun-addr", metavar="HOST:PORT", envvar="RAMPC_RERUN_ADDR", show_envvar=True,
              help="The Rerun viewer to stream to (default 127.0.0.1:9876).")
@click.option("--quiet", "-q", is_flag=True,
              help="Print only the run directory (warnings and errors still go to stderr).")
@click.option("--verbose", "-v", is_flag=True,
              help="Also print the controller's theory constants and full start-up details.")
@click.option("--armed", is_flag=True, help="Allow a hardware backend to move the robot (torque on).")
@click.option("--no-watchdog", is_flag=True,
              help="Allow an armed run without the servos' Bus Watchdog (recorded in the manifest).")
@click.option("--name", "run_name", metavar="NAME",
              help="Name the run (find it later as @NAME; letters, digits, _ . -).")
@click.option("--tag", "tags", multiple=True, metavar="TAG", help="Tag the run (repeatable).")
@click.option("--note", help="A free-text note kept in the manifest.")
def run(scenario, out, sets, seed, duration, rerun, rerun_addr, quiet, verbose, armed, no_watchdog,
        run_name, tags, note):
    """Validate SCENARIO, run its closed loop and log it; prints the run directory last.

    SCENARIO is a file, or the name of a shipped scenario (`rampc list scenarios`).

    \b
    Examples:
      rampc run pincherx_reach
      rampc run scenarios/aircraft_nmpc.yaml --set controller.horizon=0.5 --seed 3
      R=$(rampc run aircraft_nmpc -q --rerun off) && rampc show $R
    """
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.runner import execute
    from rampc_cli.scenario import load_scenario

    labels = run_labels(run_name, tags, note)
    scenario_arg, scenario = scenario, scenario_file(scenario)
    try:
        scn = load_scenario(scenario, sets, seed, duration)
    except ScenarioError as err:
        invalid(err)
    if not armed and getattr(scn.backend, "moves_hardware", False):
        invalid(f"error: {scn.name}: backend {scn.backend.type} moves the real arm; clear the "
                f"workspace and run with --armed (`rampc probe {scenario_arg}` checks the bus "
                "without moving anything)")
    # the hardware backend enables torque only when this says 1: an exported variable left in
    # the shell cannot arm a run without the flag
    os.environ["RAMPC_ARMED"] = "1" if armed else "0"
    set_rerun_addr(rerun_addr)
    os.environ["RAMPC_NO_WATCHDOG"] = "1" if no_watchdog else "0"
    say = (lambda *a, **k: None) if quiet else click.echo
    warn = lambda msg: click.echo(f"warning: {msg}", err=True)  # noqa: E731 - also with -q
    say(f"rampc: {scn.name} — {scn.plant.type} / {scn.controller.type} / {scn.backend.type}, "
        f"{scn.duration:g} s simulated (planned), seed {scn.seed}")
    outcome = execute(scn, Path(out), rerun=rerun, source=scenario, argv=["rampc", *sys.argv[1:]],
                      show_progress=not quiet and sys.stdout.isatty(), warn=warn, labels=labels)
    m = outcome.metrics
    mcap = outcome.run_dir.path / "log.mcap"
    if not quiet:
        if outcome.rerun_destination:
            say(f"rerun: {outcome.rerun_destination}")
        # what the run reported as it happened (start-up, how it ended), before the summary
        report_events(mcap, say, verbose=verbose, info=True, digest=False)
        ending = outcome.run_dir.read_manifest().get("ending", outcome.status)
        say(f"status: {outcome.status}{f' ({ending})' if ending != outcome.status else ''}"
            f"{simulated_text(mcap, scn.duration)}"
            f" after {m.get('updates', 0)} updates in "
            f"{outcome.wall_time:.2f} s wall ({m.get('fallbacks', 0)} fallbacks)")
        if m.get("updates"):
            say(f"total cost ∫L dt = {m['total_cost']:.4g}; solve time median "
                f"{m.get('solve_time_ms.median', float('nan')):.3f} ms, "
                f"p95 {m.get('solve_time_ms.p95', float('nan')):.3f} ms")
    report_events(mcap, say if not quiet else (lambda msg: click.echo(msg, err=True)),
                  verbose=verbose, info=False, printed=outcome.error)
    verdict = outcome.run_dir.read_manifest().get("verdict")
    if verdict:  # rampc_cli.guarantees.monitors.run_verdict: the check and the monitors, one line
        say(f"verdict: {verdict}")
    if outcome.error:  # never silenced
        click.echo(f"error: {outcome.error} (details in {outcome.run_dir.path / 'error.txt'})",
                   err=True)
    click.echo(str(outcome.run_dir.path))
    sys.exit({"completed": 0, "interrupted": 130}.get(outcome.status, 1))


def simulated_text(mcap_path: Path, planned: float) -> str:
    """`` at t = 8.25 s of 10 s planned`` when the run ended early, `` (10 s simulated)``
    when it ran its course: the simulated time actually run, from the log."""
    from rampc_cli.record.mcap_read import read_mcap

    if not mcap_path.exists():
        return ""
    segs = read_mcap(mcap_path).messages.get("/truth/segment", [])
    t_end = float(segs[-1]["t"][-1]) if segs and segs[-1]["t"] else 0.0
    if abs(t_end - planned) <= 1e-9 * max(1.0, planned):
        return f" ({planned:g} s simulated)"
    return f" at t = {t_end:.4g} s simulated of {planned:g} s planned"


# info events that state the theory's constants: shown with -v only
THEORY_PREFIXES = ("EAMPC:", "AMPC bounds:", "min-max bounds:")


def readable_info(message: str, verbose: bool, law: dict | None = None) -> str | None:
    """An info event as a line a user can act on; None to leave it for -v. ``law``: the
    run's ``/controller/explicit_law`` record, whose ``summary`` stands for the explicit
    partition's start-up event."""
    if verbose:
        return message
    if message.startswith(THEORY_PREFIXES):
        return None
    if law and message.startswith("explicit partition:"):
        return law["summary"]
    return message


def report_events(mcap_path: Path, say, shown: int = 3, verbose: bool = False,
                  info: bool = True, digest: bool = True, printed: str | None = None) -> None:
    """Echo the controller's start-up information (partition size…; the theory constants
    with ``verbose``) and how the run ended, in the order they happened (``info``), and a
    digest of the warnings and errors logged (``digest``), leaving out ``printed`` (the
    run's error, which its own ``error:`` line shows)."""
    from rampc_cli.record.mcap_read import read_mcap

    if not mcap_path.exists():
        return
    log = read_mcap(mcap_path)
    events = list(zip(log.times.get("/controller/event", []), log.messages.get("/controller/event", [])))
    t_last = events[-1][0] if events else 0.0
    law = (log.messages.get("/controller/explicit_law") or [None])[0]
    for t, e in events:  # start-up information, and how the run ended (e.g. a stop rule)
        if info and e["level"] == "info" and (t == 0.0 or (t == t_last and t > 0)):
            line = readable_info(e["message"], verbose, law)
            if line:
                say(f"info: {line}")
    for level in ("warning", "error") if digest else ():
        msgs = [readable_info(e["message"], verbose, law) or e["message"]
                for _, e in events if e["level"] == level and e["message"] != printed]
        if msgs:
            more = f" (+{len(msgs) - shown} more in /controller/event)" if len(msgs) > shown else ""
            say(f"{len(msgs)} {level}{'s' if len(msgs) > 1 else ''}: " + "; ".join(msgs[:shown]) + more)


@cli.command()
@click.argument("scenarios", nargs=-1, required=True)
def validate(scenarios):
    """Check scenario files (or shipped names); exit 0 when all are valid, 2 otherwise.

    \b
    Example:
      rampc validate scenarios/*.yaml
    """
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.scenario import load_scenario

    bad = 0
    for path in map(scenario_file, scenarios):
        try:
            scn = load_scenario(path)
            click.echo(f"ok: {path} ({scn.name}: {scn.plant.type} / {scn.controller.type})")
        except ScenarioError as err:
            bad += 1
            click.echo(str(err), err=True)
    sys.exit(EXIT_INVALID if bad else 0)


@cli.command(name="list")
@click.argument("kind", required=False)
@click.argument("name", required=False)
def list_(kind, name):
    """The catalogue of components usable as `type:` in a scenario; the shipped scenarios;
    one component's fields, defaults and units.

    KIND is one of plants, controllers, disturbances, noise, backends, costs, scenarios
    (singular works too); NAME a component of it. A component's name alone also works.

    \b
    Examples:
      rampc list
      rampc list scenarios
      rampc list plants crane
      rampc list eampc
    """
    from rampc_cli.cli.catalogue import list_command

    list_command(kind, name)


@cli.command()
def schema():
    """Print the scenario JSON Schema (for editors and validators).

    \b
    Example:
      rampc schema > rampc.schema.json   # then, in a scenario: # yaml-language-server: $schema=rampc.schema.json
    """
    from rampc_cli.scenario import scenario_model

    click.echo(json.dumps(scenario_model().model_json_schema(), indent=2))


LABEL = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


def run_labels(name, tags, note) -> dict:
    """``--name``, ``--tag``, ``--note`` as manifest fields; exits 2 on a malformed one."""
    for flag, value in [("--name", name), *(("--tag", t) for t in tags)]:
        if value is not None and not LABEL.match(value):
            click.echo(f"error: {flag} {value!r}: use 1–100 letters, digits, '_', '.' or '-', "
                       "starting with a letter or digit", err=True)
            sys.exit(EXIT_INVALID)
    if note is not None and len(note) > 10_000:
        click.echo("error: --note: at most 10 000 characters", err=True)
        sys.exit(EXIT_INVALID)
    labels = {"name": name, "tags": list(dict.fromkeys(tags)), "note": note}
    return {k: v for k, v in labels.items() if v}


def pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
        return True
    except (OSError, TypeError, ValueError):
        return False


@cli.command()
@click.argument("run_dir")
@click.option("--repair", is_flag=True,
              help="Rebuild a missing or damaged metrics.json / manifest.json from the log.")
def show(run_dir, repair):
    """One run's summary: status, scenario, metrics, channels (a sweep: its aggregate).

    \b
    Examples:
      rampc show runs/aircraft_nmpc/20261212T075905Z-978e01
      rampc show latest                # the newest run; @NAME: the newest run of that name
      rampc show runs/horizon          # a sweep directory
      rampc show RUN --repair          # rebuild a damaged metrics.json / manifest.json
    """
    from rampc_cli.analysis.compare import fmt, resolve_run
    from rampc_cli.cli.runs import resolve_refs
    from rampc_cli.record.salvage import read_log, repair_run, try_json_object
    from rampc_cli.sweep import is_sweep, render_summary

    if is_sweep(Path(run_dir)):
        click.echo(render_summary(Path(run_dir)))
        return
    d = resolve_refs([run_dir], one=True)[0]
    manifest, manifest_problem = try_json_object(d / "manifest.json")
    if manifest_problem and not (d / "manifest.json").exists():
        manifest_problem = None  # no manifest at all: said below if nothing else is there
    status = str(manifest.get("status", "unknown"))
    if manifest.get("ending", status) != status:
        status += f" (ending: {manifest['ending']} at t = {manifest.get('t_end', float('nan')):g} s)"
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
    if isinstance(manifest.get("hardware"), dict):  # a hardware backend's exit: per-servo torque check
        click.echo(f"arm:       {manifest['hardware'].get('exit')}")
    click.echo(f"scenario:  {scn.get('name')} — {str(scn.get('description', '')).strip()}")
    click.echo(f"setup:     {part('plant')} / {part('controller')} / "
               f"{part('backend')}, {scn.get('duration')} s, seed {scn.get('seed')}")
    click.echo(f"created:   {manifest.get('created')}  ended: {manifest.get('ended')}  "
               f"wall: {manifest.get('wall_time_s')} s")
    click.echo(f"commit:    {manifest.get('git_commit')}")
    if log.note:
        click.echo(f"log:       {log.note}")
    if isinstance(manifest.get("check"), dict):  # rampc_cli.guarantees, recorded at the start
        from rampc_cli.guarantees.check import table

        try:
            click.echo("\n".join(table(manifest["check"])))
        except Exception:  # noqa: BLE001 - a damaged record: the rest of the summary still shows
            click.echo("check:     unreadable in manifest.json")
    if "verdict" in manifest:  # rampc_cli.guarantees.monitors.run_verdict, at the run's end
        click.echo(f"verdict:   {manifest['verdict']}")
    if "broken" in manifest:
        from rampc_cli.record.index import broken_of

        click.echo(f"broken:    {broken_of(manifest) or 'no (no monitored bound broke)'}")
    stored, metrics_problem = try_json_object(d / "metrics.json")
    if manifest.get("status") == "completed" and not metrics_problem and not log.note and stored:
        metrics = stored  # written by the runner from this very log when it completed
        click.echo("metrics:")
        for k, v in metrics.items():
            click.echo(f"  {k:<26} {fmt(v)}")
    else:  # an unfinished, killed or damaged run: compute them from what the log holds
        from rampc_cli.analysis.metrics import compute_metrics

        try:
            metrics = compute_metrics(log) if log.messages else {}
        except Exception as exc:  # noqa: BLE001 - a damaged log: say so, show the rest
            metrics, why = {}, f"{type(exc).__name__}: {exc}"
            click.echo(f"metrics:   cannot be computed from this log ({why[:120]})")
        else:
            click.echo("metrics:")
            for k, v in metrics.items():
                click.echo(f"  {k:<26} {fmt(v)}")
    if metrics_problem and not repair:
        click.echo(f"note:      {metrics_problem} (rampc show --repair rebuilds it from the log)")
    click.echo("channels:")
    for topic in log.topics():
        click.echo(f"  {topic:<26} {len(log.messages[topic])} messages")
    if repair:
        if not metrics and log.messages:
            from rampc_cli.analysis.metrics import compute_metrics

            metrics = compute_metrics(log)
        for line in repair_run(d, log, metrics, manifest_problem, metrics_problem):
            click.echo(f"repair:    {line}")


@cli.command()
@click.argument("runs", nargs=-1, required=True)
@click.option("--format", "form", type=click.Choice(["table", "markdown", "json"]), default="table",
              show_default=True)
@click.option("--plot", type=click.Path(dir_okay=False), help="Write an overlay of states and inputs (PNG).")
@click.option("--metric", default="total_cost", show_default=True,
              help="For a sweep with one gridded parameter: the metric --plot draws against it.")
@click.option("--label", "given", multiple=True, metavar="TEXT",
              help="The label of a run in the table and the plot (repeatable: one per run, in order).")
def compare(runs, form, plot, metric, given):
    """Metrics of RUNS side by side (read from their MCAP logs), with the change to the first.

    Runs are labelled by what differs between their scenarios (controller type, seed, a
    --set value…; a legend table names each label's run), or by --label. --plot overlays states and inputs with the constraint bounds; runs of
    different plants are refused for the overlay (the table shows the metrics they share).
    A sweep directory gives, per grid point, mean / std / min / max of every metric over
    its seeds; --plot then draws METRIC against the gridded parameter (or, without a grid,
    the spread of the states over the seeds).

    \b
    Examples:
      rampc compare runs/aircraft_ampc/<run> runs/aircraft_nmpc/<run> --plot fig23.png
      rampc compare runs/aircraft_nmpc @baseline   # all runs of a scenario folder, a named run
      rampc compare runs/horizon --metric total_cost --plot horizon.png
      rampc compare A B --label baseline --label "noisy" --plot ab.png
    """
    compare_command(runs, form, plot, metric, given)


def compare_command(runs, form, plot, metric, given=()) -> None:
    from rampc_cli.analysis.compare import load_runs, overlay_problem, render
    from rampc_cli.analysis.compare import plot as draw
    from rampc_cli.cli.runs import resolve_refs
    from rampc_cli.sweep import is_sweep, plot_sweep, render_summary

    sweeps = [Path(r) for r in runs if is_sweep(Path(r))]
    singles = resolve_refs([r for r in runs if not is_sweep(Path(r))]) if len(sweeps) < len(runs) else []
    for i, sw in enumerate(sweeps):
        click.echo(render_summary(sw, form))
        if plot:
            target = Path(plot) if len(sweeps) == 1 else Path(plot).with_stem(f"{Path(plot).stem}-{i}")
            try:
                click.echo(f"plot: {plot_sweep(sw, target, metric)}", err=form == "json")
            except ValueError as exc:
                click.echo(f"error: {exc}", err=True)
                sys.exit(EXIT_INVALID)
    if given and (len(given) != len(singles) or len(set(given)) < len(given)):
        why = (f"{len(given)} --label for {len(singles)} run{'s' * (len(singles) != 1)}"
               if len(given) != len(singles) else f"labels repeat ({', '.join(given)})")
        click.echo(f"error: --label: {why}; give one distinct --label per run, in the order "
                   "of the runs", err=True)
        sys.exit(EXIT_INVALID)
    if not singles:
        return
    try:
        loaded = load_runs(singles, given)
    except FileNotFoundError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_INVALID)
    click.echo(render(loaded, form))
    problem = overlay_problem(loaded)
    if problem and not plot:
        click.echo("note: the runs are of different plants or dimensions; the table shows the "
                   "metrics they share, without per-state ones", err=True)
    if plot and not sweeps:
        if problem:
            click.echo(f"error: {problem}", err=True)
            sys.exit(EXIT_INVALID)
        click.echo(f"plot: {draw(loaded, Path(plot))}", err=form == "json")


@cli.command()
@click.argument("scenario", shell_complete=complete_scenario)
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
@click.option("--log", "log", type=click.Choice(["full", "summary"]), default="full", show_default=True,
              help="full: every point's MCAP; summary: its manifest and metrics only (large studies).")
@click.option("--point-timeout", type=click.FloatRange(min=0, min_open=True), metavar="SECONDS",
              help="A point running longer is recorded failed and its worker replaced (default: no limit).")
@click.option("--quiet", "-q", is_flag=True, help="Print only the sweep directory.")
def sweep(scenario, seeds, grid, executor, workers, address, name, resume, out, sets, duration, log,
          point_timeout, quiet):
    """Run SCENARIO over seeds × a parameter grid; prints the aggregate, then the sweep dir.

    \b
    Examples:
      rampc sweep scenarios/aircraft_ampc.yaml --seeds 0..63 --set noise.type=uniform_ball --set noise.radius=0.05
      rampc sweep scenarios/crane_nmpc.yaml --seeds 0..15 --grid controller.horizon=0.65,1.3,1.95 --name horizon
    """
    import signal

    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.sweep import parse_grid, parse_seeds, render_summary, run_sweep

    scenario = scenario_file(scenario)  # a file or a shipped scenario's name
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

    previous = signal.signal(signal.SIGTERM, to_interrupt)  # restored when the sweep ends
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
                           resume=resume, log=log, point_timeout=point_timeout, progress=progress)
    except ScenarioError as err:
        invalid(err)
    except RuntimeError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    finally:
        signal.signal(signal.SIGTERM, previous)
        if bar is not None:
            bar.close()
    if not quiet:
        click.echo(render_summary(result.path))
        click.echo(f"wall time {result.wall_time:.2f} s")
    click.echo(str(result.path))
    sys.exit({"completed": 0, "interrupted": 130}.get(result.status, 1))


# An example for the --help of commands whose module gives none (added as an epilog).
EXAMPLES = {
    ("emulate",): "rampc emulate pincherx            # prints /dev/pts/N first; leave it running",
    ("figure", "partition"): "rampc figure partition scenarios/poly2_eampc.yaml --out fig45.png",
}


def _add_examples() -> None:
    for path, example in EXAMPLES.items():
        cmd = cli
        for name in path:
            cmd = cmd.commands[name]
        if f"rampc {' '.join(path)}" not in (cmd.help or "") + (cmd.epilog or ""):
            cmd.epilog = f"\b\nExample:\n  {example}"


def _register_commands() -> None:
    from rampc_cli.cli.catalogue import init
    from rampc_cli.cli.check import check
    from rampc_cli.cli.data import export_data
    from rampc_cli.cli.emulate import emulate
    from rampc_cli.cli.export import export
    from rampc_cli.cli.falsify import falsify
    from rampc_cli.cli.figure import figure
    from rampc_cli.cli.probe import probe
    from rampc_cli.cli.runs import runs
    from rampc_cli.cli.view import replay, view

    cli.add_command(figure)
    cli.add_command(emulate)
    cli.add_command(export)
    cli.add_command(export_data)
    cli.add_command(init)
    cli.add_command(check)
    cli.add_command(falsify)
    cli.add_command(runs)
    cli.add_command(view)
    cli.add_command(replay)
    cli.add_command(probe)


_register_commands()
_add_examples()


def main():
    cli(prog_name="rampc")


if __name__ == "__main__":
    main()

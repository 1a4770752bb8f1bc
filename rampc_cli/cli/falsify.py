"""``rampc falsify SCENARIO``: search the scenario's assumption class for the disturbance,
noise and initial state that break it (:mod:`rampc_cli.falsify`); exit 0 when nothing broke
within the budget, 1 with a counterexample scenario file, 2 on bad input."""

from __future__ import annotations

import sys

import click


@click.command()
@click.argument("scenario")
@click.option("--budget", type=click.IntRange(min=1, max=100_000), default=200, show_default=True,
              help="Candidates (runs) at most.")
@click.option("--executor", type=click.Choice(["local", "dask"]), default="local", show_default=True)
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes (default: CPU count).")
@click.option("--spec", "spec", metavar="STL",
              help="Also falsify this STL specification (rtamt), e.g. 'always (abs(x1) <= 2)'.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the search (CMA-ES); the runs keep the scenario's seed.")
@click.option("--out", default="runs", show_default=True, type=click.Path(file_okay=False),
              help="The folder <out>/<scenario>-falsify[-N] gets the candidates and the report.")
@click.option("--set", "sets", multiple=True, metavar="PATH=VALUE", help="Override the scenario (YAML).")
@click.option("--duration", type=float, help="Override the simulated duration [s].")
@click.option("--x0-radius", type=click.FloatRange(min=0, max=1), default=0.1, show_default=True,
              help="x0 is searched in x0 ± R·(half-width of X), inside X (0: x0 fixed).")
@click.option("--popsize", type=click.IntRange(min=2), help="CMA-ES population (default 4 + 3 ln d).")
@click.option("--point-timeout", type=click.FloatRange(min=0, min_open=True), metavar="SECONDS",
              help="A candidate running longer is recorded failed.")
@click.option("--quiet", "-q", is_flag=True, help="No progress lines.")
def falsify(scenario, budget, executor, workers, spec, seed, out, sets, duration, x0_radius, popsize,
            point_timeout, quiet):
    """Search where SCENARIO's guarantee breaks: disturbance, noise and x0 inside its class.

    \b
    Examples:
      rampc falsify scenarios/aircraft_tube.yaml --budget 200
      rampc falsify scenarios/poly2_eampc.yaml --set controller.tightening=example
      rampc falsify scenarios/aircraft_tube.yaml --spec 'always (abs(x1) <= 1.2)'
    """
    from rampc_cli.cli.arguments import scenario_file
    from rampc_cli.config.errors import ScenarioError
    from rampc_cli.falsify.search import FalsifyError, run_falsify
    from rampc_cli.falsify.stl import SpecError

    scenario = scenario_file(scenario)

    def say(msg):
        if not quiet:
            click.echo(msg, err=True)

    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=budget, unit="run", desc="falsify", leave=False)

    def candidate(rec):
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"c{rec['index']:04d}: {rec['score']['objective']:.3g}")

    def progress(g):
        if bar is not None:
            bar.clear()
        say(f"falsify: generation {g['generation']}: {g['evaluated']}/{budget} runs, best "
            f"{g['best']:.4g} ({g['worst_term']}), best so far {g['best_so_far']:.4g}, "
            f"{g['elapsed_s']:.1f} s")

    try:
        result = run_falsify(scenario, sets=sets, budget=budget, executor=executor, workers=workers,
                             spec_text=spec, seed=seed, out=out, x0_radius=x0_radius,
                             duration=duration, point_timeout=point_timeout, popsize=popsize,
                             progress=progress, announce=say, on_candidate=candidate)
    except ScenarioError as err:
        click.echo(str(err), err=True)
        sys.exit(2)
    except (SpecError, FalsifyError) as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except RuntimeError as exc:  # the executor could not start (dask missing, no scheduler)
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    finally:
        if bar is not None:
            bar.close()
    n = len(result.candidates)
    rate = f"{60.0 * n / result.wall_time:.1f} candidates/min" if result.wall_time > 0 else ""
    say(f"report: {result.path / 'falsify.json'}, plot {result.path / 'falsify.png'} ({n} runs, "
        f"{result.wall_time:.1f} s, {rate})")
    score = result.best["score"]
    if result.broken:
        click.echo(f"broken: {'; '.join(score['broken'])} (candidate c{result.best['index']:04d}); "
                   f"reproduce: rampc run {result.scenario_file}")
        sys.exit(1)
    click.echo(f"nothing broke in {n} candidates; closest: {score['worst']} = {score['objective']:.4g} "
               f"({result.scenario_file})")

"""``rampc export-data``: a run's topics as Parquet or CSV tables (one file per topic).

Tables follow :mod:`rampc_cli.record.table`: one row per message (per grid point for
``/truth/segment`` and ``/controller/prediction``), vector fields flattened to ``y[0]``,
``y[1]`` …. Parquet columns carry ``unit``, ``signal`` (the plant's name, e.g. ``x1``) and
``description`` in their field metadata, the file the topic, run and resolved scenario;
CSV has no metadata, so ``columns.json`` beside the files holds the same per column.
Values are the MCAP's numbers, unchanged (CSV writes the shortest exact decimal form).

The log is read as ``rampc show`` reads it (:func:`rampc_cli.record.salvage.read_log`): a
damaged one that was partly recovered is exported with a warning on stderr and its note in
the files (Parquet metadata ``log``, ``columns.json`` key ``"log"``); an unreadable one is
exit 1. Two topics that would be written to one file name are refused (exit 2).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import click


def _file_stem(topic: str) -> str:
    return topic.strip("/").replace("/", ".") or "root"


def write_parquet(table, path: Path, extra_meta: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields, arrays = [], []
    for c in table.columns:
        arr = pa.array(c.values.tolist() if c.values.dtype == object else c.values)
        meta = {"unit": c.unit, "signal": c.signal, "description": c.description}
        fields.append(pa.field(c.name, arr.type, metadata={k: v for k, v in meta.items() if v}))
        arrays.append(arr)
    schema = pa.schema(fields, metadata={"topic": table.topic, **extra_meta})
    pq.write_table(pa.Table.from_arrays(arrays, schema=schema), path)


def write_csv(table, path: Path) -> None:
    cols = [c.values.tolist() for c in table.columns]
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(table.names)
        w.writerows(zip(*cols))


def _topics_arg(values) -> list[str]:
    out = []
    for v in values:
        out += [t.strip() for t in v.split(",") if t.strip()]
    return [t if t.startswith("/") else "/" + t for t in out]


@click.command(name="export-data")
@click.argument("run")
@click.option("--format", "form", type=click.Choice(["parquet", "csv"]), default="parquet",
              show_default=True)
@click.option("--topics", "topics", multiple=True, metavar="TOPIC[,TOPIC…]",
              help="Only these topics (repeatable or comma-separated), e.g. /plant/y,/truth/x. "
                   "Default: every topic.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False),
              help="Directory for the files (default: RUN/data).")
@click.option("--quiet", "-q", is_flag=True, help="Print only the output directory.")
def export_data(run, form, topics, out_dir, quiet):
    """A run's signals as tables: one Parquet (or CSV) file per topic in --out.

    \b
    Example:
      rampc export-data runs/aircraft_nmpc/<run> --format parquet --out data/
      python -c "import pyarrow.parquet as pq; print(pq.read_table('data/plant.y.parquet'))"
    """
    from rampc_cli.analysis.compare import resolve_run
    from rampc_cli.cli.errors import EXIT_INVALID
    from rampc_cli.cli.runs import resolve_refs
    from rampc_cli.record.salvage import read_log
    from rampc_cli.record.table import topic_table

    run = str(resolve_refs([run], one=True)[0])  # a directory, latest or @NAME

    try:
        d = resolve_run(run)
    except FileNotFoundError as exc:
        raise click.ClickException(str(exc)) from None
    log = read_log(d / "log.mcap")  # the salvaging reader, as `rampc show`
    if log.note and not log.messages:
        raise click.ClickException(f"{d / 'log.mcap'}: {log.note}")
    wanted = list(dict.fromkeys(_topics_arg(topics))) or log.topics()
    missing = [t for t in wanted if t not in log.messages]
    if missing:
        raise click.ClickException(f"{d}: no topic {', '.join(missing)}; topics: {', '.join(log.topics())}")
    files: dict[str, list[str]] = {}
    for topic in wanted:
        files.setdefault(f"{_file_stem(topic)}.{form}", []).append(topic)
    clash = {name: ts for name, ts in files.items() if len(ts) > 1}
    if clash:
        name, ts = next(iter(clash.items()))
        click.echo(f"error: topics {' and '.join(ts)} would both be written to {name}; export "
                   f"them one at a time with --topics and different --out folders", err=True)
        sys.exit(EXIT_INVALID)
    if log.note:  # a partial export is never silent (also with -q)
        click.echo(f"warning: {d / 'log.mcap'}: {log.note}; the export holds only what was "
                   "recovered", err=True)
    out = Path(out_dir) if out_dir else d / "data"
    out.mkdir(parents=True, exist_ok=True)
    extra = {"run": str(d.resolve()), "scenario": json.dumps(log.scenario)}
    if log.note:
        extra["log"] = log.note
    columns = {}
    for topic in wanted:
        table = topic_table(log, topic)
        path = out / f"{_file_stem(topic)}.{form}"
        if form == "parquet":
            write_parquet(table, path, extra)
        else:
            write_csv(table, path)
        columns[topic] = {"file": path.name, "columns": {
            c.name: {"unit": c.unit, "signal": c.signal, "description": c.description}
            for c in table.columns}}
        if not quiet:
            click.echo(f"{topic:<26} {len(table):>7} rows  {len(table.columns):>3} columns  {path}")
    if form == "csv":
        if log.note:
            columns = {"log": log.note, **columns}
        (out / "columns.json").write_text(json.dumps(columns, indent=2, ensure_ascii=False) + "\n",
                                          encoding="utf-8")
    click.echo(str(out))

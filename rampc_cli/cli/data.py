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
exit 1. A topic the run does not have (with the closest names) and two topics that would be
written to one file name are refused (exit 2).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import click


def _file_stem(topic: str) -> str:
    return topic.strip("/").replace("/", ".") or "root"


def write_parquet(table, path, extra_meta: dict) -> None:
    """``table`` as Parquet into ``path`` (a file name or a binary file object)."""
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


def write_csv(table, f) -> None:
    """``table`` as CSV into the binary file object ``f``."""
    import io

    cols = [c.values.tolist() for c in table.columns]
    text = io.TextIOWrapper(f, encoding="utf-8", newline="")
    w = csv.writer(text)
    w.writerow(table.names)
    w.writerows(zip(*cols))
    text.flush()
    text.detach()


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
    from rampc_cli.cli.errors import EXIT_INVALID, did_you_mean
    from rampc_cli.cli.runs import resolve_refs
    from rampc_cli.record.salvage import read_log
    from rampc_cli.record.table import topic_table

    run = str(resolve_refs([run], one=True)[0])  # a directory, latest or @NAME

    try:
        d = resolve_run(run)
    except FileNotFoundError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_INVALID)
    log = read_log(d / "log.mcap")  # the salvaging reader, as `rampc show`
    if log.note and not log.messages:
        raise click.ClickException(f"{d / 'log.mcap'}: {log.note}")
    wanted = list(dict.fromkeys(_topics_arg(topics))) or log.topics()
    missing = [t for t in wanted if t not in log.messages]
    if missing:  # an argument error: exit 2, the closest topics first
        hint = did_you_mean(missing[0], log.topics()) or f"; topics: {', '.join(log.topics())}"
        click.echo(f"error: --topics: {d} has no topic {', '.join(missing)}{hint}", err=True)
        sys.exit(EXIT_INVALID)
    files: dict[str, list[str]] = {}
    for topic in wanted:
        files.setdefault(f"{_file_stem(topic)}.{form}", []).append(topic)
    clash = {name: ts for name, ts in files.items() if len(ts) > 1}
    if clash:
        name, ts = next(iter(clash.items()))
        click.echo(f"error: topics {' and '.join(ts)} would both be written to {name}; export "
                   f"them one at a time with --topics and different --out folders", err=True)
        sys.exit(EXIT_INVALID)
    out = Path(out_dir) if out_dir else d / "data"
    from rampc_cli.record.safe_files import UnsafeFile, refuse_link, write_new

    try:  # every output is a new file of ours: never written through a link (safe_files)
        for name in [*files, "columns.json"]:
            refuse_link(out / name, "an output file")
    except UnsafeFile as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(EXIT_INVALID)
    if log.note:  # a partial export is never silent (also with -q)
        click.echo(f"warning: {d / 'log.mcap'}: {log.note}; the export holds only what was "
                   "recovered", err=True)
    out.mkdir(parents=True, exist_ok=True)
    extra = {"run": str(d.resolve()), "scenario": json.dumps(log.scenario)}
    if log.note:
        extra["log"] = log.note
    columns = {}
    for topic in wanted:
        table = topic_table(log, topic)
        path = out / f"{_file_stem(topic)}.{form}"
        try:
            if form == "parquet":
                write_new(path, lambda f, table=table: write_parquet(table, f, extra))
            else:
                write_new(path, lambda f, table=table: write_csv(table, f))
        except UnsafeFile as exc:
            raise click.ClickException(str(exc)) from None
        columns[topic] = {"file": path.name, "columns": {
            c.name: {"unit": c.unit, "signal": c.signal, "description": c.description}
            for c in table.columns}}
        if not quiet:
            click.echo(f"{topic:<26} {len(table):>7} rows  {len(table.columns):>3} columns  {path}")
    if form == "csv":
        if log.note:
            columns = {"log": log.note, **columns}
        data = (json.dumps(columns, indent=2, ensure_ascii=False) + "\n").encode("utf-8")
        try:
            write_new(out / "columns.json", lambda f: f.write(data))
        except UnsafeFile as exc:
            raise click.ClickException(str(exc)) from None
    click.echo(str(out))

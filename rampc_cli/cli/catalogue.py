"""``rampc list`` (catalogue, shipped scenarios, one component's fields) and ``rampc init``."""

from __future__ import annotations

import shutil
import sys
import typing
from pathlib import Path

import click

KINDS = ("plants", "controllers", "disturbances", "noise", "backends", "costs")
SINGULAR = {"plant": "plants", "controller": "controllers", "disturbance": "disturbances",
            "backend": "backends", "cost": "costs", "scenario": "scenarios"}


def _fail(msg: str) -> None:
    click.echo(f"error: {msg}", err=True)
    sys.exit(2)


def _summary(cls) -> str:
    return (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""


def _type_text(annotation) -> str:
    """A short readable type: float, list[float], 'a' | 'b', a model's name…"""
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        return " | ".join(repr(a) for a in typing.get_args(annotation))
    if origin is typing.Annotated:
        return _type_text(typing.get_args(annotation)[0])
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        return " | ".join(_type_text(a) for a in typing.get_args(annotation))
    if origin is not None:
        args = ", ".join(_type_text(a) for a in typing.get_args(annotation))
        return f"{getattr(origin, '__name__', str(origin))}[{args}]"
    if annotation is type(None):
        return "null"
    fields = getattr(annotation, "model_fields", None)
    if fields is not None and "type" in fields and isinstance(fields["type"].default, str):
        return f"{{type: {fields['type'].default}}}"  # a component: named by its `type:` tag
    if fields is not None:
        return "{" + ", ".join(fields) + "}"
    return getattr(annotation, "__name__", str(annotation))


def _default_text(field) -> str:
    from pydantic_core import PydanticUndefined

    if field.is_required():
        return "(required)"
    if field.default_factory is not None:
        try:
            value = field.default_factory()
        except TypeError:
            return "(computed)"
        if hasattr(value, "model_dump"):
            import json

            return json.dumps(value.model_dump(mode="json"), ensure_ascii=False)
        return str(value)
    return "(required)" if field.default is PydanticUndefined else repr(field.default)


def component_fields(cls) -> list[tuple[str, str, str, str]]:
    """``(field, type, default, description)`` of a component config, in order."""
    rows = []
    for name, field in cls.model_fields.items():
        if name == "type":
            continue
        rows.append((name, _type_text(field.annotation), _default_text(field),
                     (field.description or "").replace("\n", " ")))
    return rows


def print_component(family: str, name: str, cls) -> None:
    click.echo(f"{family[:-1] if family != 'noise' else 'noise'} {name}: {_summary(cls)}")
    rows = component_fields(cls)
    if not rows:
        click.echo("  (no fields besides type)")
        return
    w_name = max(len(r[0]) for r in rows)
    w_default = min(max(len(r[2]) for r in rows), 24)
    for fname, ftype, default, desc in rows:
        if len(default) <= w_default:
            click.echo(f"  {fname:<{w_name}}  {default:<{w_default}}  {ftype}")
        else:  # a long default (a nested block): its type on a line of its own
            click.echo(f"  {fname:<{w_name}}  {default}")
            click.echo(f"  {'':<{w_name}}  type: {ftype}")
        if desc:
            click.echo(f"  {'':<{w_name}}  {desc}")


def list_shipped() -> None:
    from rampc_cli.config.shipped import describe, shipped, shipped_dir

    found = shipped()
    click.echo(f"scenarios (shipped in {shipped_dir()}; run one by name, copy one with `rampc init`):")
    w = max((len(n) for n in found), default=0)
    for name, path in found.items():
        text = describe(path)
        click.echo(f"  {name:<{w}}  {text if len(text) <= 90 else text[:89] + '…'}")


def list_command(kind: str | None, name: str | None) -> None:
    from rampc_cli.registry import catalogue

    if kind is not None:
        kind = SINGULAR.get(kind, kind)
    if kind == "scenarios":
        if name:
            from rampc_cli.config.shipped import shipped

            path = shipped().get(name)
            if path is None:
                _fail(f"no shipped scenario {name!r}; `rampc list scenarios` shows them")
            click.echo(path.read_text(encoding="utf-8"), nl=False)
            return
        list_shipped()
        return
    if kind is not None and kind not in KINDS:  # a component's name alone: `rampc list crane`
        hits = [(k, kind) for k in KINDS if kind in catalogue(k)]
        if not hits:
            known = ", ".join([*KINDS, "scenarios"])
            _fail(f"{kind!r} is neither a kind ({known}) nor a component's name; `rampc list` shows them")
        (kind, name), = hits[:1]
    if name is not None:
        cat = catalogue(kind)
        if name not in cat:
            _fail(f"no {kind[:-1] if kind != 'noise' else 'noise model'} {name!r}; known: {', '.join(cat)}")
        print_component(kind, name, cat[name])
        return
    for k in [kind] if kind else KINDS:
        click.echo(f"{k}:")
        for cname, cls in catalogue(k).items():
            click.echo(f"  {cname:<14} {_summary(cls)}")
    if not kind:
        from rampc_cli.registry import compatibility_table

        click.echo("\n".join(compatibility_table()))
        click.echo("scenarios: `rampc list scenarios`; one component's fields: `rampc list KIND NAME`")


PLANT_TEMPLATES = {"ode": "ode_nmpc"}  # `rampc init --plant KIND`: the commented template


@click.command()
@click.argument("name")
@click.option("--from", "source", default=None,
              help="The shipped scenario (or a file) to start from [default: pincherx_reach].")
@click.option("--plant", type=click.Choice(["ode"]), default=None,
              help="Start from the commented template of your own plant (ode: ẋ = f(x, u) "
                   "written as expressions; the shipped ode_nmpc).")
@click.option("--force", is_flag=True, help="Overwrite NAME.yaml if it exists.")
def init(name, source, plant, force):
    """Copy a shipped scenario into ./NAME.yaml to edit (its `name:` becomes NAME).

    \b
    Examples:
      rampc init my_reach                          # from pincherx_reach
      rampc init fast_crane --from crane_lampc && rampc run fast_crane.yaml
      rampc init my_system --plant ode             # your own ẋ = f(x, u) (docs/your-own-system.md)
    """
    import re

    if plant is not None and source is not None:
        _fail("give --plant or --from, not both")
    source = source or (PLANT_TEMPLATES[plant] if plant else "pincherx_reach")

    from rampc_cli.config.shipped import find_scenario
    from rampc_cli.record import safe_files
    from rampc_cli.scenario import MAX_FILE_BYTES

    stem = name[:-5] if name.endswith(".yaml") else name
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", Path(stem).name):
        _fail(f"{name!r}: a scenario name is letters, digits, _ . - (it names the run directory)")
    try:  # inside the working folder, never through a link (rampc_cli.record.safe_files)
        target = Path(stem + ".yaml")
        safe_files.refuse_link(target, "the scenario file")
        safe_files.confined(target, Path.cwd(), "scenario file")
    except safe_files.UnsafeFile as exc:
        _fail(str(exc))
    if target.exists() and not force:
        _fail(f"{target} exists; pass --force to overwrite it or choose another NAME")
    try:
        src = find_scenario(source)
        text = safe_files.read_regular(src, MAX_FILE_BYTES, what="the scenario").decode("utf-8")
    except FileNotFoundError as exc:
        _fail(str(exc))
    except safe_files.UnsafeFile as exc:
        _fail(str(exc))
    except UnicodeDecodeError as exc:
        _fail(f"{source}: not UTF-8 text (byte {exc.start}); a scenario is a YAML file")
    new, count = re.subn(r"(?m)^name:\s*\S+", f"name: {Path(stem).name}", text, count=1)
    if count == 0:
        new = f"name: {Path(stem).name}\n" + text
    if target.parent != Path("."):
        target.parent.mkdir(parents=True, exist_ok=True)
    try:
        safe_files.write_text(target, new, mode=0o644, what="the scenario file")
    except safe_files.UnsafeFile as exc:
        _fail(str(exc))
    shutil.copymode(src, target)
    click.echo(f"wrote {target} (from {src.name}); run it with: rampc run {target}")

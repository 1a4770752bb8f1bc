"""The scenarios that come with rampc, and how a scenario argument is found.

The top-level ``scenarios/`` directory is shipped as package data (``rampc_cli/scenarios``
links to it), so an installed rampc finds its scenarios from any working directory:
``rampc run pincherx_reach`` runs ``./pincherx_reach.yaml`` or ``./pincherx_reach`` when
such a file exists, else the shipped ``pincherx_reach.yaml``.
"""

from __future__ import annotations

from pathlib import Path


def shipped_dir() -> Path:
    """The directory of the shipped scenario files."""
    return Path(__file__).resolve().parents[1] / "scenarios"


def shipped() -> dict[str, Path]:
    """``{name: path}`` of every shipped scenario, sorted by name."""
    d = shipped_dir()
    return {p.stem: p for p in sorted(d.glob("*.yaml"))} if d.is_dir() else {}


def describe(path: Path) -> str:
    """The first line of a scenario file's ``description:`` (without loading the model)."""
    import yaml

    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError):
        return ""
    text = str(data.get("description", "") or "").strip()
    return text.splitlines()[0] if text else ""


def find_scenario(arg: str | Path) -> Path:
    """A scenario argument as a file: the path itself when it exists (also with ``.yaml``
    added), else the shipped scenario of that name; raises FileNotFoundError with the
    names that exist."""
    p = Path(arg)
    if "\0" in str(arg):
        raise FileNotFoundError("a path contains a NUL byte (\\0); remove it")
    for candidate in (p, p.with_name(p.name + ".yaml")):
        if candidate.is_file():
            return candidate
    if p.exists() and not p.is_dir():  # a FIFO, a device…: the scenario reader says what it is
        return p
    if p.is_dir():
        raise FileNotFoundError(f"{arg}: is a directory, not a scenario file")
    found = shipped()
    if len(p.parts) == 1 and not p.suffix and p.name in found:
        return found[p.name]
    import difflib

    stem = p.stem if p.suffix in (".yaml", ".yml") else p.name
    if len(p.parts) > 1 or p.suffix:  # an explicit path: never silently a shipped scenario
        hint = (f"; the shipped scenario of that name is run as `{stem}`" if stem in found else "")
        raise FileNotFoundError(f"{arg}: no such file{hint}")
    close = difflib.get_close_matches(p.name, list(found), n=3)
    hint = f"did you mean {', '.join(close)}? " if close else ""
    raise FileNotFoundError(f"{arg}: no such scenario file, and no shipped scenario of that name "
                            f"({hint}`rampc list scenarios` lists them)")

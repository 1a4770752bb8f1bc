"""The layering of rampc_cli, held by walking every import (ast), also those inside functions.

Layers, lowest first, read from the table in docs/conventions.md "Layout" (its only list): a module may import its own layer and
lower ones, never a higher one; only ``rampc_cli.cli`` imports click; the module graph has
no cycle.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "rampc_cli"

DOCS = Path(__file__).resolve().parents[1] / "docs" / "conventions.md"
MAX_TOP_LEVEL = 7  # modules directly in rampc_cli/ (the faces), __init__ and __main__ included


def read_layers(text: str) -> list[set[str]]:
    """The layer table of docs/conventions.md ("| 0 | `interfaces.py`, `config/` | …"): one
    set of top-level names per layer, lowest first."""
    layers: dict[int, set[str]] = {}
    for line in text.splitlines():
        m = re.match(r"^\|\s*(\d+)\s*\|([^|]*)\|", line)
        if m:
            names = {n.rstrip("/").removesuffix(".py") for n in re.findall(r"`([^`]+)`", m.group(2))}
            layers[int(m.group(1))] = names
    assert layers and sorted(layers) == list(range(len(layers))), "docs/conventions.md: no layer table"
    return [layers[i] for i in range(len(layers))]


LAYERS = read_layers(DOCS.read_text(encoding="utf-8"))
RANK = {top: i for i, tops in enumerate(LAYERS) for top in tops}


def modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        rel = p.relative_to(PKG).with_suffix("")
        parts = [x for x in rel.parts if x != "__init__"]
        out[".".join(["rampc_cli", *parts])] = p
    return out


def imports(path: Path, name: str) -> set[str]:
    """Every module ``path`` imports, absolute (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}
    return found


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {m: {i for i in imports(p, m) if i in mods and i != m} for m, p in mods.items()}


def top(module: str) -> str:
    return module.split(".")[1] if "." in module else ""


def test_every_top_level_module_has_a_layer():
    tops = {top(m) for m in modules() if m != "rampc_cli"}
    assert tops <= set(RANK), f"modules without a layer: {sorted(tops - set(RANK))}"


def test_no_upward_import():
    bad = [f"{m} (layer {RANK[top(m)]}) imports {i} (layer {RANK[top(i)]})"
           for m, deps in graph().items() if m != "rampc_cli"
           for i in deps if i != "rampc_cli" and RANK[top(i)] > RANK[top(m)]]
    assert not bad, "\n".join(bad)


def test_only_cli_imports_click():
    mods = modules()
    bad = [m for m, p in mods.items()
           if top(m) != "cli" and any(i == "click" or i.startswith("click.") for i in imports(p, m))]
    assert not bad, f"click imported outside rampc_cli.cli: {bad}"


def test_no_import_cycle():
    g = graph()
    # a package imports its submodules through __init__: that edge is not a dependency cycle
    g = {m: {i for i in deps if not m.startswith(i + ".") and not i.startswith(m + ".")}
         for m, deps in g.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for i in sorted(g.get(m, ())):
            if state.get(i) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*stack[stack.index(i):], i]))
            if i not in state:
                visit(i)
        stack.pop()
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m)


def test_the_rule_catches_an_upward_import(tmp_path):
    """The walker sees an import inside a function (the kind that hid the old cycle)."""
    p = tmp_path / "mod.py"
    p.write_text("def f():\n    from rampc_cli.cli import main\n    from . import sibling\n")
    found = imports(p, "rampc_cli.plants.mod")
    assert "rampc_cli.cli.main" in found and "rampc_cli.plants.sibling" in found


def test_interfaces_stand_alone():
    """The contracts (layer 0) import nothing of rampc_cli: every layer may use them."""
    mods = modules()
    deps = {i for i in imports(mods["rampc_cli.interfaces"], "rampc_cli.interfaces") if i.startswith("rampc_cli")}
    assert deps == set(), deps


def test_the_top_level_holds_only_the_faces():
    tops = sorted(p.name for p in PKG.glob("*.py"))
    assert len(tops) <= MAX_TOP_LEVEL, f"{len(tops)} modules directly in rampc_cli/: {tops}"


def test_the_layer_table_is_read_from_the_docs():
    """The table parses as the docs show it, and a row naming a module moves that module."""
    assert {"interfaces", "config", "record"} <= LAYERS[0] and "cli" in LAYERS[-1]
    moved = read_layers("| 0 | `cli/` |\n| 1 | `interfaces.py` |\n")
    assert moved == [{"cli"}, {"interfaces"}]


def test_no_controller_type_string_is_compared_outside_its_module():
    """A controller's ``type`` tag is compared only in its own module (and the registry): the
    checks, monitors and figures find what they need through the config (``theory``) instead."""
    from rampc_cli.registry import CONTROLLERS, type_name

    tags = {type_name(c) for c in CONTROLLERS}
    alt = "|".join(sorted(tags))
    pat = re.compile(rf"""(==|!=|\bin)\s*\(?\s*["']({alt})["']|["']({alt})["']\s*(==|!=)""")
    bad = []
    for name, path in modules().items():
        if name == "rampc_cli.registry" or name.startswith("rampc_cli.controllers."):
            continue
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if pat.search(line):
                bad.append(f"{path.relative_to(PKG.parent)}:{i}: {line.strip()}")
    assert not bad, "\n".join(bad)

"""The hardened YAML loader: duplicate keys are errors, YAML 1.2 floats, only true/false are
booleans, depth and alias expansion bounded."""

from __future__ import annotations

import re
from typing import Any

import yaml

from rampc_cli.config.errors import (
    CLI_MARK,
    Problem,
    ScenarioError,
    field_path,
    short_repr,
)

_TOP = "the scenario must be a mapping of fields such as name, plant, controller"
_BOOL, _FLOAT = "tag:yaml.org,2002:bool", "tag:yaml.org,2002:float"
_MERGE = "tag:yaml.org,2002:merge"


class StrictLoader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats and booleans, and positions on construction errors."""

    def construct_object(self, node, deep=False):
        # Some SafeLoader constructors raise bare ValueError (a timestamp such as 2021-02-30,
        # an int past Python's digit limit); give those a position like any YAML error.
        try:
            return super().construct_object(node, deep)
        except (ValueError, OverflowError) as e:
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read {short_repr(node.value)}: {e}", node.start_mark
            ) from e


# Drop YAML 1.1's bool (yes/no/on/off) and float (needs a dot before 'e') resolvers and add
# YAML 1.2 ones. The int resolver stays first in each list, so "12" is still an int.
StrictLoader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers if tag not in (_BOOL, _FLOAT)]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
StrictLoader.add_implicit_resolver(_BOOL, re.compile(r"^(?:true|false)$", re.IGNORECASE), list("tTfF"))
StrictLoader.add_implicit_resolver(
    _FLOAT,
    re.compile(
        r"""^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
            |[-+]?\.(?:inf|Inf|INF)
            |\.(?:nan|NaN|NAN))$""",
        re.VERBOSE,
    ),
    list("-+0123456789."),
)


def at_mark(where: str, mark, field: str, message: str) -> Problem:
    """Problem at a node mark: file line/col, or just the --set argument for override nodes."""
    if mark is None or mark.name.startswith(CLI_MARK):
        return Problem(mark.name if mark is not None else where, 0, 0, field, message)
    return Problem(where, mark.line + 1, mark.column + 1, field, message)


def _yaml_problem(e: yaml.YAMLError, where: str, text: str) -> Problem:
    if isinstance(e, yaml.MarkedYAMLError):
        mark = e.problem_mark or e.context_mark
        what = e.problem or e.context or "unreadable"
        if e.context and e.problem and e.context_mark and mark is not e.context_mark:
            what = f"{e.problem} ({e.context} at line {e.context_mark.line + 1})"
        return at_mark(where, mark, "", f"invalid YAML: {what}")
    if isinstance(e, yaml.reader.ReaderError):  # bad character: has an offset but no mark
        line = text.count("\n", 0, e.position)
        col = e.position - (text.rfind("\n", 0, e.position) + 1)
        mark = yaml.Mark(where, e.position, line, col, None, None)
        return at_mark(where, mark, "", f"unacceptable character {chr(e.character)!r}")
    return at_mark(where, yaml.Mark(where, 0, 0, 0, None, None), "", f"YAML error: {e}")


def _duplicates(loader: StrictLoader, root, where: str) -> list[Problem]:
    """Duplicate keys in any mapping of the (not yet constructed) node tree."""
    problems, visited = [], set()

    def walk(node, field: tuple) -> None:
        if id(node) in visited:  # aliases share nodes; also stops on recursive anchors
            return
        visited.add(id(node))
        if isinstance(node, yaml.MappingNode):
            first: dict = {}
            for k, v in node.value:
                if k.tag == _MERGE:  # "<<: *base" may repeat keys on purpose
                    continue
                if isinstance(k, yaml.ScalarNode):
                    key = loader.construct_object(k)  # so that 1 and 0x1 count as equal
                    if key in first:
                        problems.append(at_mark(where, k.start_mark, field_path(field + (k.value,)),
                                            f"duplicate key {k.value!r} (first at line "
                                            f"{first[key].start_mark.line + 1})"))
                    else:
                        first[key] = k
                walk(v, field + (k.value if isinstance(k, yaml.ScalarNode) else "?",))
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                walk(item, field + (i,))

    walk(root, ())
    return problems


MAX_DEPTH = 64  # nested mappings/lists; a scenario uses fewer than 10
MAX_NODES = 100_000  # nodes after alias expansion; a scenario has a few hundred
MAX_KEYS = 5_000  # mapping keys in the file; a scenario has about a hundred (9 000 take 13 s)
_KEY_SEPARATOR = re.compile(r":(?=[ \t\r\n]|$)")  # "key: value": one per block-style key


def _check_key_count(text: str, where: str) -> None:
    """Refuse a file with more than ``MAX_KEYS`` key separators before the (pure-Python,
    slow) YAML scanner reads it; :func:`_check_expansion` counts the keys exactly."""
    for count, match in enumerate(_KEY_SEPARATOR.finditer(text), 1):
        if count > MAX_KEYS:
            line = text.count("\n", 0, match.start()) + 1
            raise ScenarioError([Problem(where, line, 1, "", _too_many_keys())])


def _too_many_keys() -> str:
    return f"more than {MAX_KEYS} keys; a scenario has about a hundred (is this file generated by mistake?)"


def _check_depth(text: str, where: str) -> None:
    """Refuse nesting deeper than ``MAX_DEPTH`` before the (recursive) composer sees it."""
    t = yaml.tokens
    opens = (t.BlockMappingStartToken, t.BlockSequenceStartToken, t.FlowMappingStartToken,
             t.FlowSequenceStartToken)
    closes = (t.BlockEndToken, t.FlowMappingEndToken, t.FlowSequenceEndToken)
    depth = 0
    for tok in yaml.scan(text, Loader=StrictLoader):
        if isinstance(tok, opens):
            depth += 1
            if depth > MAX_DEPTH:
                raise ScenarioError([at_mark(where, tok.start_mark, "",
                                         f"nested more than {MAX_DEPTH} levels deep; flatten it")])
        elif isinstance(tok, closes):
            depth -= 1


def _check_expansion(root, where: str) -> None:
    """Refuse a document whose aliases expand to more than ``MAX_NODES`` nodes (a
    "billion laughs" file), or that has more than ``MAX_KEYS`` mapping keys, before
    anything walks or validates the expanded data."""
    sizes: dict[int, int] = {}
    keys = 0
    open_: set[int] = set()  # on the current path: an alias back to one is a cycle (not counted)
    stack = [(root, False)]
    while stack:  # post-order, iterative: sizes of children before their parent
        node, ready = stack.pop()
        if id(node) in sizes:
            continue
        kids = ([c for kv in node.value for c in kv] if isinstance(node, yaml.MappingNode)
                else list(node.value) if isinstance(node, yaml.SequenceNode) else [])
        if not ready and id(node) in open_:  # a recursive alias: validation reports it
            continue
        if ready or not kids:
            if isinstance(node, yaml.MappingNode):
                keys += len(node.value)
                if keys > MAX_KEYS:
                    raise ScenarioError([at_mark(where, node.value[-1][0].start_mark, "", _too_many_keys())])
            open_.discard(id(node))
            sizes[id(node)] = 1 + sum(sizes.get(id(k), 0) for k in kids)
            if sizes[id(node)] > MAX_NODES:
                raise ScenarioError([at_mark(where, node.start_mark, "",
                                         f"aliases (*name) expand to more than {MAX_NODES} values; "
                                         "a scenario needs far fewer (is this file a YAML bomb?)")])
        else:
            open_.add(id(node))
            stack.append((node, True))
            stack += [(k, False) for k in kids if id(k) not in sizes]


_PARSED: dict[tuple[str, str], tuple] = {}  # (text, where) -> parse_yaml's result
_PARSED_MAX = 64


def parse_yaml(text: str, where: str) -> tuple[Any, Any, list[Problem]]:
    """(data, root node or None, duplicate-key problems); YAML errors raise ScenarioError.
    Nesting depth and alias expansion are bounded before construction.

    The documents parsed last are remembered in this process, so a sweep's worker parses
    the scenario file and each override's text once, not once per point. Each caller gets
    its own data (a deep copy: validators may change it) and its own root node (``--set``
    changes the root in place and copies every node below before it changes it,
    :func:`~rampc_cli.config.overrides.set_override`)."""
    import copy

    key = (text, where)
    hit = _PARSED.get(key)
    if hit is None:
        hit = _parse_yaml(text, where)
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.pop(next(iter(_PARSED)))
        _PARSED[key] = hit
    data, root, dupes = hit
    if isinstance(root, yaml.CollectionNode):
        root = copy.copy(root)
        root.value = list(root.value)
    return copy.deepcopy(data), root, list(dupes)


def _parse_yaml(text: str, where: str) -> tuple[Any, Any, list[Problem]]:
    loader = None
    try:
        _check_key_count(text, where)
        _check_depth(text, where)
        loader = StrictLoader(text)  # already checks for unprintable characters
        loader.name = where  # becomes mark.name on every node
        root = loader.get_single_node()
        if root is None:
            return None, None, []
        _check_expansion(root, where)
        dupes = _duplicates(loader, root, where)
        return loader.construct_document(root), root, dupes
    except yaml.YAMLError as e:
        raise ScenarioError([_yaml_problem(e, where, text)]) from None
    finally:
        if loader is not None:
            loader.dispose()


def load_yaml(text: str, path: str, problems: list[Problem] | None = None) -> tuple[dict, Any]:
    """Parse a scenario document; return (data, root node) for ``locate``/``set_override``.

    Duplicate keys raise ScenarioError, unless a ``problems`` list is given: then they are
    appended to it and loading goes on (the last value wins), so they can be reported
    together with validation errors. Syntax errors and a non-mapping top level always raise.
    """
    data, root, dupes = parse_yaml(text, path)
    if root is None:
        raise ScenarioError(dupes + [Problem(path, 1, 1, "", f"the file is empty; {_TOP}")])
    if not isinstance(root, yaml.MappingNode) or not isinstance(data, dict):
        got = "a list" if isinstance(data, list) else f"{short_repr(data)}"
        raise ScenarioError(dupes + [at_mark(path, root.start_mark, "", f"{_TOP} (got {got})")])
    if problems is None and dupes:
        raise ScenarioError(dupes)
    if problems is not None:
        problems.extend(dupes)
    return data, root


# --------------------------------------------------------------------------- locating



"""YAML loading and pydantic error reporting with file line/column positions.

Generic: works with any pydantic model and imports none of rampc's.

Typical use (``load_model`` does exactly this)::

    problems = []
    data, root = load_yaml(text, path, problems)    # duplicate keys are recorded, not raised
    for arg in sets:
        set_override(data, root, arg)                # CLI ``--set PATH=VALUE``
    try:
        model.model_validate(data)
    except ValidationError as err:
        problems += validation_problems(err, root, path, model=model)
    if problems:
        raise ScenarioError(problems)   # "FILE:LINE:COL: field.path: message", one line each

The loader is PyYAML's SafeLoader with three changes: duplicate mapping keys are errors,
floats follow YAML 1.2 (``1e-3`` is a float, not a string), and only ``true``/``false``
(any case) are booleans, so ``yes``/``no``/``on``/``off`` stay strings. Note that pydantic's
lax mode still turns the *string* ``'yes'`` into True for a plain ``bool`` field; declare
``StrictBool`` where that matters.

Cross-field errors (convention): a ``model_validator`` that rejects a value raises
``ValueError`` whose message starts with the offending field's dotted path relative to that
model, in brackets (several problems: one such line each, joined by newlines)::

    raise ValueError(f"[controller.period] must be <= horizon (got {p} > {h})")

The path is appended to the error's loc, so the report points at the line of
``controller.period`` and reads ``FILE:L:C: controller.period: must be <= horizon (...)``.
List indices are plain numbers (``[disturbance.0.amplitude]``). A path naming a field that the
file leaves at its default is reported at the nearest enclosing key that exists.

Overrides: ``set_override`` splices the parsed VALUE into both the data and the node tree.
The spliced nodes carry marks named ``--set PATH=VALUE``, so problems found on them are
reported as ``--set PATH=VALUE: field: message`` instead of a file position. The node tree
is the record of where each value came from; no separate bookkeeping is needed.
"""

from __future__ import annotations

import copy
import difflib
import re
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import yaml
from pydantic import BaseModel, ValidationError

__all__ = [
    "Problem",
    "ScenarioError",
    "load_yaml",
    "locate",
    "validation_problems",
    "set_override",
    "load_model",
]

_SET = "--set "  # mark-name prefix of nodes that came from a CLI override
_TOP = "the scenario must be a mapping of fields such as name, plant, controller"
_BOOL, _FLOAT = "tag:yaml.org,2002:bool", "tag:yaml.org,2002:float"
_MAP, _STR, _NULL = "tag:yaml.org,2002:map", "tag:yaml.org,2002:str", "tag:yaml.org,2002:null"
_MERGE = "tag:yaml.org,2002:merge"


@dataclass(frozen=True)
class Problem:
    """One user-facing error. ``line == 0`` means "no position" (e.g. a --set argument)."""

    path: str
    line: int
    col: int
    field: str
    message: str

    def __str__(self) -> str:
        path = self.path if len(self.path) <= 100 else self.path[:97] + "..."  # a huge --set VALUE
        where = f"{path}:{self.line}:{self.col}" if self.line else path
        text = f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"
        return _one_line(text)


def _one_line(text: str) -> str:
    """Escape control and line-separator characters (e.g. U+0085 from a YAML key), so each
    problem stays one line."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in text)


class ScenarioError(Exception):
    """A scenario could not be loaded; ``problems`` lists every reason found."""

    def __init__(self, problems: Sequence[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(map(str, self.problems)))


# --------------------------------------------------------------------------- loading


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats and booleans, and positions on construction errors."""

    def construct_object(self, node, deep=False):
        # Some SafeLoader constructors raise bare ValueError (a timestamp such as 2021-02-30,
        # an int past Python's digit limit); give those a position like any YAML error.
        try:
            return super().construct_object(node, deep)
        except (ValueError, OverflowError) as e:
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read {_short(node.value)}: {e}", node.start_mark
            ) from e


# Drop YAML 1.1's bool (yes/no/on/off) and float (needs a dot before 'e') resolvers and add
# YAML 1.2 ones. The int resolver stays first in each list, so "12" is still an int.
_Loader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers if tag not in (_BOOL, _FLOAT)]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(_BOOL, re.compile(r"^(?:true|false)$", re.IGNORECASE), list("tTfF"))
_Loader.add_implicit_resolver(
    _FLOAT,
    re.compile(
        r"""^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?
            |[-+]?\.(?:inf|Inf|INF)
            |\.(?:nan|NaN|NAN))$""",
        re.VERBOSE,
    ),
    list("-+0123456789."),
)


def _at(where: str, mark, field: str, message: str) -> Problem:
    """Problem at a node mark: file line/col, or just the --set argument for override nodes."""
    if mark is None or mark.name.startswith(_SET):
        return Problem(mark.name if mark is not None else where, 0, 0, field, message)
    return Problem(where, mark.line + 1, mark.column + 1, field, message)


def _yaml_problem(e: yaml.YAMLError, where: str, text: str) -> Problem:
    if isinstance(e, yaml.MarkedYAMLError):
        mark = e.problem_mark or e.context_mark
        what = e.problem or e.context or "unreadable"
        if e.context and e.problem and e.context_mark and mark is not e.context_mark:
            what = f"{e.problem} ({e.context} at line {e.context_mark.line + 1})"
        return _at(where, mark, "", f"invalid YAML: {what}")
    if isinstance(e, yaml.reader.ReaderError):  # bad character: has an offset but no mark
        line = text.count("\n", 0, e.position)
        col = e.position - (text.rfind("\n", 0, e.position) + 1)
        mark = yaml.Mark(where, e.position, line, col, None, None)
        return _at(where, mark, "", f"unacceptable character {chr(e.character)!r}")
    return _at(where, yaml.Mark(where, 0, 0, 0, None, None), "", f"YAML error: {e}")


def _duplicates(loader: _Loader, root, where: str) -> list[Problem]:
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
                        problems.append(_at(where, k.start_mark, _dotted(field + (k.value,)),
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


def _check_depth(text: str, where: str) -> None:
    """Refuse nesting deeper than ``MAX_DEPTH`` before the (recursive) composer sees it."""
    t = yaml.tokens
    opens = (t.BlockMappingStartToken, t.BlockSequenceStartToken, t.FlowMappingStartToken,
             t.FlowSequenceStartToken)
    closes = (t.BlockEndToken, t.FlowMappingEndToken, t.FlowSequenceEndToken)
    depth = 0
    for tok in yaml.scan(text, Loader=_Loader):
        if isinstance(tok, opens):
            depth += 1
            if depth > MAX_DEPTH:
                raise ScenarioError([_at(where, tok.start_mark, "",
                                         f"nested more than {MAX_DEPTH} levels deep; flatten it")])
        elif isinstance(tok, closes):
            depth -= 1


def _check_expansion(root, where: str) -> None:
    """Refuse a document whose aliases expand to more than ``MAX_NODES`` nodes (a
    "billion laughs" file), before anything walks or validates the expanded data."""
    sizes: dict[int, int] = {}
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
            open_.discard(id(node))
            sizes[id(node)] = 1 + sum(sizes.get(id(k), 0) for k in kids)
            if sizes[id(node)] > MAX_NODES:
                raise ScenarioError([_at(where, node.start_mark, "",
                                         f"aliases (*name) expand to more than {MAX_NODES} values; "
                                         "a scenario needs far fewer (is this file a YAML bomb?)")])
        else:
            open_.add(id(node))
            stack.append((node, True))
            stack += [(k, False) for k in kids if id(k) not in sizes]


def _parse(text: str, where: str) -> tuple[Any, Any, list[Problem]]:
    """(data, root node or None, duplicate-key problems); YAML errors raise ScenarioError.
    Nesting depth and alias expansion are bounded before construction."""
    loader = None
    try:
        _check_depth(text, where)
        loader = _Loader(text)  # already checks for unprintable characters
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
    data, root, dupes = _parse(text, path)
    if root is None:
        raise ScenarioError(dupes + [Problem(path, 1, 1, "", f"the file is empty; {_TOP}")])
    if not isinstance(root, yaml.MappingNode) or not isinstance(data, dict):
        got = "a list" if isinstance(data, list) else f"{_short(data)}"
        raise ScenarioError(dupes + [_at(path, root.start_mark, "", f"{_TOP} (got {got})")])
    if problems is None and dupes:
        raise ScenarioError(dupes)
    if problems is not None:
        problems.extend(dupes)
    return data, root


# --------------------------------------------------------------------------- locating


def _child(node, part):
    """(key node or None, value node) for a key/index in a mapping/sequence node, else None."""
    if isinstance(node, yaml.MappingNode):
        for k, v in reversed(node.value):  # the last duplicate wins, as in the data
            if isinstance(k, yaml.ScalarNode) and k.value == str(part):
                return k, v
    elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and 0 <= part < len(node.value):
        return None, node.value[part]
    return None


def _walk(root, loc: Sequence, key: bool = False):
    """Follow loc through the node tree: (mark of the deepest node reached, parts used).

    Parts that are not a key/index at the current level are skipped: pydantic puts
    discriminator tags, union branch labels ("list[X]", "tagged-union[A,B]", a class name)
    and validator names into locs. The walk goes on with the next part.
    """
    node, mark, real = root, root.start_mark, []
    for part in loc:
        found = _child(node, part)
        if found is None:
            continue
        k, node = found
        mark = k.start_mark if key and k is not None else node.start_mark
        real.append(part)
    return mark, tuple(real)


def locate(root_node, loc: tuple, key: bool = False) -> tuple[int, int]:
    """1-based (line, col) of the value at a pydantic loc (of its key if ``key``)."""
    mark, _ = _walk(root_node, loc, key)
    return mark.line + 1, mark.column + 1


# --------------------------------------------------------------------------- model schema


def _branches(tp) -> list:
    """Concrete alternatives of an annotation (unwraps Annotated, Optional, Union)."""
    origin = get_origin(tp)
    if origin is Annotated:
        return _branches(get_args(tp)[0])
    if origin is Union or origin is types.UnionType:
        return [b for a in get_args(tp) for b in _branches(a)]
    return [tp]


def _is_model(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _step(tp, part):
    """Annotation reached from ``tp`` through a field name or index, or None."""
    if _is_model(tp):
        for name, f in tp.model_fields.items():
            if part in (name, f.alias):
                return f.annotation
        return None
    origin, args = get_origin(tp), get_args(tp)
    if origin in (list, set, frozenset, Sequence) and isinstance(part, int) and args:
        return args[0]
    if origin is tuple and isinstance(part, int) and args:
        return args[0] if args[-1] is Ellipsis else args[min(part, len(args) - 1)]
    if origin is dict and len(args) == 2:
        return args[1]
    return None


def _literals(model, field: str | None = None) -> list:
    """Values of the Literal-typed fields of a model (of one field if given)."""
    values = []
    for name, f in model.model_fields.items():
        if field in (None, name, f.alias) and get_origin(f.annotation) is Literal:
            values += get_args(f.annotation)
    return values


_CONTAINERS = {"list", "tuple", "set", "frozenset", "dict"}


def _named(tp, part) -> bool:
    """Does a non-key loc part (branch label or discriminator tag) refer to branch ``tp``?"""
    if not isinstance(part, str):
        return False
    head = part.split("[", 1)[0]
    if head in _CONTAINERS:
        return getattr(get_origin(tp), "__name__", None) == head
    return _is_model(tp) and (part in _literals(tp) or tp.__name__ in re.findall(r"\w+", part))


def _models_at(model, loc: Sequence) -> list:
    """Model classes that can sit at a pydantic loc of ``model``."""
    cands = [model]
    for part in loc:
        flat = [b for c in cands for b in _branches(c)]
        nxt = [s for s in (_step(b, part) for b in flat) if s is not None]
        cands = nxt or [b for b in flat if _named(b, part)] or flat
    return [b for c in cands for b in _branches(c) if _is_model(b)]


def _unique(items) -> list:
    return list(dict.fromkeys(items))


def _fields_of(model) -> Callable[[tuple], list[str] | None]:
    def fields_at(loc):
        models = _models_at(model, loc)
        return _unique(f.alias or n for m in models for n, f in m.model_fields.items()) or None

    return fields_at


# --------------------------------------------------------------------------- validation

_BRACKET = re.compile(r"^\[([^\[\]\s]+)\]\s*(.*)$", re.DOTALL)


def _short(value) -> str:
    r = repr(value)
    return r if len(r) <= 60 else r[:57] + "..."


def _dotted(parts: Sequence) -> str:
    return ".".join(map(str, parts))


def _plausible(errors: list[dict], root) -> list[dict]:
    """Keep the errors of the union branch that matches the YAML node.

    For ``Union[X, list[X]]`` pydantic reports both branches; a branch whose only complaint
    is "wrong kind of node" (e.g. "Input should be a valid list" for a mapping) is dropped
    when another branch got further there. If no branch did (a scalar where a mapping or a
    list belongs), their messages are merged into one.
    """
    located = [(e, _walk(root, e["loc"])[1]) for e in errors]

    def wrong_kind(e, real):  # pydantic's "*_type" errors: not a list, not a dict, not an int...
        return e["type"].endswith("_type") and len(e["loc"]) > len(real)  # a label was skipped

    def got_further(o, r, real):
        deeper = len(r) > len(real) and r[: len(real)] == real
        return deeper or (r == real and not o["type"].endswith("_type"))

    keep, merged = [], {}
    for e, real in located:
        if not wrong_kind(e, real):
            keep.append(e)
        elif not any(got_further(o, r, real) for o, r in located if o is not e):
            if real in merged:  # "Input should be a valid dictionary ..., or a valid list"
                first = merged[real]
                first["msg"] += ", or " + e["msg"].removeprefix("Input should be ")
            else:
                merged[real] = dict(e)
                keep.append(merged[real])
    return keep


def _problem(e: dict, root, path: str, model, fields_at) -> Problem:
    loc, kind, ctx = tuple(e["loc"]), e["type"], e.get("ctx") or {}
    text = str(ctx["error"]) if "error" in ctx else e["msg"]
    bracket = _BRACKET.match(text)
    if bracket:  # cross-field check: "[a.b] message", path relative to the model at loc
        extra = tuple(int(p) if p.isdigit() else p for p in bracket[1].split("."))
        prefix = _walk(root, loc)[1]
        mark, real = _walk(root, loc + extra)
        if len(real) < len(prefix + extra):  # field left at its default: point at the parent key
            mark, _ = _walk(root, loc + extra, key=True)
        return _at(path, mark, _dotted(prefix + extra), bracket[2])
    if kind == "missing":
        mark, real = _walk(root, loc[:-1], key=True)
        return _at(path, mark, _dotted(real + loc[-1:]), "required field missing")
    if kind == "invalid_key":
        mark, real = _walk(root, loc, key=True)
        return _at(path, mark, _dotted(real), f"field names must be strings (got {loc[-1]!r})")
    if kind == "extra_forbidden":
        mark, real = _walk(root, loc, key=True)
        name, allowed = str(loc[-1]), fields_at(loc[:-1]) if fields_at else None
        msg = f"unknown field {name!r}"
        if allowed:
            close = difflib.get_close_matches(name, allowed, n=1)
            msg += f"; did you mean {close[0]!r}?" if close else f"; allowed: {', '.join(allowed)}"
        return _at(path, mark, _dotted(real), msg)
    if kind == "union_tag_invalid":
        disc = ctx["discriminator"].strip("'")
        mark, real = _walk(root, loc + (disc,))
        known = ", ".join(re.findall(r"'([^']*)'", ctx["expected_tags"]))
        return _at(path, mark, _dotted(real), f"unknown {disc} {ctx['tag']!r}; known {disc}s: {known}")
    if kind == "union_tag_not_found":
        disc = ctx["discriminator"].strip("'")
        mark, real = _walk(root, loc, key=True)
        tags = _unique(t for m in _models_at(model, loc) for t in _literals(m, disc)) if model else []
        msg = f"missing '{disc}:'" + (f"; one of: {', '.join(map(str, tags))}" if tags else "")
        return _at(path, mark, _dotted(real), msg)
    mark, real = _walk(root, loc)
    hint = "; write true or false" if kind in ("bool_parsing", "bool_type") else ""
    return _at(path, mark, _dotted(real), f"{text} (got {_short(e.get('input'))}{hint})")


def _split_lines(errors: list[dict]) -> list[dict]:
    """A cross-field validator may report several problems, one ``[path] message`` per line."""
    out = []
    for e in errors:
        text = str((e.get("ctx") or {}).get("error", ""))
        lines = text.splitlines()
        if len(lines) > 1 and all(_BRACKET.match(line) for line in lines):
            out += [{**e, "ctx": {**e["ctx"], "error": line}} for line in lines]
        else:
            out.append(e)
    return out


def validation_problems(
    err: ValidationError,
    root_node,
    path: str,
    *,
    model: type[BaseModel] | None = None,
    fields_at: Callable[[tuple], list[str] | None] | None = None,
) -> list[Problem]:
    """One Problem per (plausible) pydantic error, located in the YAML node tree.

    ``model`` (the validated class) lets messages name allowed fields ("did you mean") and
    discriminator tags. ``fields_at(loc)`` overrides the field lookup: given the pydantic loc
    of a mapping (tags and branch labels included), return its allowed keys or None.
    """
    if fields_at is None and model is not None:
        fields_at = _fields_of(model)
    errors = _plausible(_split_lines(err.errors(include_url=False)), root_node)
    return _unique(_problem(e, root_node, path, model, fields_at) for e in errors)


# --------------------------------------------------------------------------- overrides


def _set_error(where: str, message: str) -> ScenarioError:
    return ScenarioError([Problem(where, 0, 0, "", message)])


def _copy_node(node):
    """Shallow copy, so editing one alias site does not edit the anchor's other uses."""
    if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
        return type(node)(node.tag, list(node.value), node.start_mark, node.end_mark, node.flow_style)
    return node


def _put(node, part: str, key, key_node, new_node) -> None:
    """Store ``new_node`` under ``part`` in a mapping/sequence node (no-op on other nodes)."""
    if isinstance(node, yaml.SequenceNode) and isinstance(key, int):
        node.value[key] = new_node
    elif isinstance(node, yaml.MappingNode):
        pair = (key_node, new_node)
        for i in range(len(node.value) - 1, -1, -1):
            k = node.value[i][0]
            if isinstance(k, yaml.ScalarNode) and k.value == part:
                node.value[i] = pair
                return
        node.value.append(pair)


def set_override(data: dict, root_node, assignment: str) -> None:
    """Apply ``PATH=VALUE`` (e.g. ``controller.horizon=2.0``, ``disturbance.0.amplitude=[1,1]``)
    to the loaded data and node tree. VALUE is parsed by the same YAML loader. Missing
    mapping keys are created; bad syntax, a path into a scalar or an index out of range
    raise ScenarioError naming the ``--set`` argument.
    """
    where = _SET + assignment
    dotted, eq, text = assignment.partition("=")
    parts = dotted.strip().split(".")
    if not eq or not all(parts):
        raise _set_error(where, "expected PATH=VALUE, e.g. controller.horizon=2.0")
    value, value_node, dupes = _parse(text, where)
    if dupes:
        raise ScenarioError(dupes)
    mark = yaml.Mark(where, 0, 0, 0, None, None)
    if value_node is None:  # "PATH=" sets null
        value_node = yaml.ScalarNode(_NULL, "", mark, mark)
    obj, node = data, root_node
    for i, part in enumerate(parts):
        here = _dotted(parts[:i]) or "the top level"
        if isinstance(obj, dict):
            key = int(part) if part not in obj and part.isdigit() and int(part) in obj else part
            old = obj.get(key)
        elif isinstance(obj, list):
            if not part.isdigit():
                raise _set_error(where, f"{here} is a list; {part!r} is not an index")
            key = int(part)
            if key >= len(obj):
                raise _set_error(where, f"index {key} out of range: {here} has length {len(obj)}")
            old = obj[key]
        else:
            raise _set_error(where, f"cannot set {part!r} inside {here}, which is {_short(obj)}")
        # Set or created entries get a key node with the override's mark, so errors about
        # them name --set; entries only passed through keep the file's key node.
        key_node = yaml.ScalarNode(_STR, part, mark, mark)
        if i == len(parts) - 1:
            new, new_node = value, value_node
        elif old is None:  # missing or empty: create the mapping
            new, new_node = {}, yaml.MappingNode(_MAP, [], mark, mark)
        else:
            found = _child(node, key if isinstance(obj, list) else part)
            key_node = found[0] if found and found[0] is not None else key_node
            new, new_node = copy.copy(old), _copy_node(found[1] if found else None)
        obj[key] = new
        _put(node, part, key, key_node, new_node)
        obj, node = new, new_node


# --------------------------------------------------------------------------- all together


def load_model(model: type[BaseModel], text: str, path: str, sets: Sequence[str] = ()):
    """Load YAML ``text``, apply ``--set`` overrides and validate as ``model``.

    Raises one ScenarioError listing every problem found (duplicate keys, bad overrides and
    validation errors), file positions in order, --set problems last.
    """
    problems: list[Problem] = []
    data, root = load_yaml(text, path, problems)
    for assignment in sets:
        try:
            set_override(data, root, assignment)
        except ScenarioError as e:
            problems += e.problems
    result = None
    try:
        result = model.model_validate(data)
    except ValidationError as e:
        problems += validation_problems(e, root, path, model=model)
    if problems:
        raise ScenarioError(sorted(problems, key=lambda p: (p.line == 0, p.line, p.col)))
    return result

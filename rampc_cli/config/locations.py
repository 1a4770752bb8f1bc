"""Where a pydantic error points in the YAML file: the field path walked on the node tree to a
FILE:LINE:COL, the closest field name for a typo, one line per problem."""

from __future__ import annotations

import difflib
import re
import types
from collections.abc import Callable, Sequence
from typing import Annotated, Literal, Union, get_args, get_origin

import yaml
from pydantic import BaseModel, ValidationError

from rampc_cli.config.errors import CLI_MARK, Problem, field_path, short_repr
from rampc_cli.config.yaml_loader import at_mark


def child(node, part):
    """(key node or None, value node) for a key/index in a mapping/sequence node, else None.

    A mapping's keys are indexed once per node (a scan per lookup made K errors in a
    mapping of K keys cost K² comparisons: 20 000 unknown keys kept ``validate`` busy for
    minutes)."""
    if isinstance(node, yaml.MappingNode):
        name, pairs = str(part), node.value
        for _ in range(2):
            index = getattr(node, "_rampc_keys", None)
            if index is None or index[0] != len(pairs):  # a key added (--set): index again
                index = node._rampc_keys = (len(pairs), {  # positions; the last duplicate wins
                    k.value: i for i, (k, _) in enumerate(pairs) if isinstance(k, yaml.ScalarNode)})
            i = index[1].get(name)
            if i is None:
                return None
            k, v = pairs[i]  # read now: a value replaced in place (--set) is the one returned
            if isinstance(k, yaml.ScalarNode) and k.value == name:
                return k, v
            node._rampc_keys = None  # a pair replaced by another key: index again, once
        return None
    if isinstance(node, yaml.SequenceNode) and isinstance(part, int) and 0 <= part < len(node.value):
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
        found = child(node, part)
        if found is None:
            continue
        k, node = found
        mark = k.start_mark if key and k is not None else node.start_mark
        real.append(part)
    return mark, tuple(real)


def _node_at(root, loc):
    node = root
    for part in loc:
        found = child(node, part)
        if found is not None:
            node = found[1]
    return node


def string_position(node, offset: int) -> tuple[int, int] | None:
    """0-based (line, column) in the file of character ``offset`` of a scalar's value, for
    the styles where the value maps back to the source: a plain or quoted scalar on one
    line ('' and backslash escapes counted), and a literal block scalar (``|``). None for
    the others (folded ``>``, a plain or quoted scalar broken over lines)."""
    buf = getattr(node.start_mark, "buffer", None)
    start, end = node.start_mark, node.end_mark
    if buf is None:
        return None
    src = buf[start.pointer:end.pointer]
    if node.style in (None, "'", '"') and start.line == end.line:
        if node.style is None:
            return start.line, start.column + offset
        i, k = 1, 0  # source index (after the quote), value characters consumed
        while k < offset and i < len(src):
            if node.style == "'" and src.startswith("''", i):
                i += 2
            elif node.style == '"' and src[i] == "\\":
                width = {"x": 4, "u": 6, "U": 10}.get(src[i + 1:i + 2], 2)
                i += width
            else:
                i += 1
            k += 1
        return start.line, start.column + i
    if node.style == "|":
        lines = src.split("\n")[1:]  # after the header "|" / "|-" / "|2"
        body = [t for t in lines if t.strip()]
        if not body:
            return None
        indent = len(body[0]) - len(body[0].lstrip(" "))
        row = node.value[:offset].count("\n")
        col = offset - (node.value.rfind("\n", 0, offset) + 1)
        return start.line + 1 + row, indent + col
    return None


def _in_string(path: str, node, field: str, message: str, offset: int, length: int) -> Problem:
    """A problem inside a string value: located at the offending character, with the file's
    line and a caret under the part (``Problem.excerpt``)."""
    at = string_position(node, offset)
    if at is None or node.start_mark.name.startswith(CLI_MARK):
        return at_mark(path, node.start_mark, field, message)
    line, col = at
    text = node.start_mark.buffer.split("\n")[line] if line < node.start_mark.buffer.count("\n") + 1 else ""
    text = text.rstrip("\r\0")
    end = string_position(node, offset + length)
    width = end[1] - col if end is not None and end[0] == line and end[1] > col else length
    width = max(1, min(width, len(text) - col))
    return Problem(path, line + 1, col + 1, field, message, excerpt=f"{text}\n{' ' * col}{'^' * width}")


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
        where, _, inside = bracket[1].partition("@")  # "[a.b@12:3]": 3 characters at 12 in a string
        extra = tuple(int(p) if p.isdigit() else p for p in where.split("."))
        prefix = _walk(root, loc)[1]
        mark, real = _walk(root, loc + extra)
        if len(real) < len(prefix + extra):  # field left at its default: point at the parent key
            mark, _ = _walk(root, loc + extra, key=True)
        elif inside:
            node = _node_at(root, loc + extra)
            offset, _, length = inside.partition(":")
            if isinstance(node, yaml.ScalarNode) and offset.isdigit():
                return _in_string(path, node, field_path(prefix + extra), bracket[2],
                                  int(offset), int(length) if length.isdigit() else 1)
        return at_mark(path, mark, field_path(prefix + extra), bracket[2])
    if kind == "missing":
        mark, real = _walk(root, loc[:-1], key=True)
        return at_mark(path, mark, field_path(real + loc[-1:]), "required field missing")
    if kind == "invalid_key":
        mark, real = _walk(root, loc, key=True)
        return at_mark(path, mark, field_path(real), f"field names must be strings (got {loc[-1]!r})")
    if kind == "extra_forbidden":
        mark, real = _walk(root, loc, key=True)
        name, allowed = str(loc[-1]), fields_at(loc[:-1]) if fields_at else None
        msg = f"unknown field {name!r}"
        if allowed:
            close = difflib.get_close_matches(name, allowed, n=1)
            msg += f"; did you mean {close[0]!r}?" if close else f"; allowed: {', '.join(allowed)}"
        return at_mark(path, mark, field_path(real), msg)
    if kind == "union_tag_invalid":
        disc = ctx["discriminator"].strip("'")
        mark, real = _walk(root, loc + (disc,))
        known = ", ".join(re.findall(r"'([^']*)'", ctx["expected_tags"]))
        return at_mark(path, mark, field_path(real), f"unknown {disc} {ctx['tag']!r}; known {disc}s: {known}")
    if kind == "union_tag_not_found":
        disc = ctx["discriminator"].strip("'")
        mark, real = _walk(root, loc, key=True)
        tags = _unique(t for m in _models_at(model, loc) for t in _literals(m, disc)) if model else []
        msg = f"missing '{disc}:'" + (f"; one of: {', '.join(map(str, tags))}" if tags else "")
        return at_mark(path, mark, field_path(real), msg)
    mark, real = _walk(root, loc)
    hint = "; write true or false" if kind in ("bool_parsing", "bool_type") else ""
    return at_mark(path, mark, field_path(real), f"{text} (got {short_repr(e.get('input'))}{hint})")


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



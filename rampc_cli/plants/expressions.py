"""The expression grammar of the ``ode`` plant: a right-hand side written in the scenario,
parsed by the standard library's :mod:`ast` restricted to a whitelist of node types, into
CasADi SX. Nothing is ever evaluated by Python (no ``eval``, no ``exec``, no attribute
access, no import): the tree is walked and each allowed node is mapped to one SX operation.

Grammar (Python's own precedence and associativity)::

    expr   := number | name | expr OP expr | − expr | + expr | ( expr ) | func ( expr, … )
    OP     := +  −  *  /  **
    number := 3, 2.5, 1e-3, 1.287e12 (no complex, no strings, no booleans)
    name   := a state, an input, a parameter, a definition (given before it), or pi

Functions (arity): sin cos tan asin acos atan sinh cosh tanh exp log log10 sqrt abs sign
(1); atan2 pow hypot (2); min max (2 or more). ``^`` is not a power (write ``**``).

Every problem is an :class:`ExprError` carrying the character offset and length of the
offending part of the string, so the scenario loader can put a caret under it.
"""

from __future__ import annotations

import ast
import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from rampc_cli.config.lazy import lazy

ca = lazy("casadi")

# name -> (arity: int, or -2 for "2 or more"; SX implementation; numpy implementation)
_UNARY = ("sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "log",
          "log10", "sqrt")
FUNCTIONS: dict[str, tuple[int, Callable, Callable]] = {
    **{f: (1, (lambda name: lambda a: getattr(ca, name)(a))(f), getattr(np, f)) for f in _UNARY},
    "abs": (1, lambda a: ca.fabs(a), np.abs),
    "sign": (1, lambda a: ca.sign(a), np.sign),
    "atan2": (2, lambda a, b: ca.atan2(a, b), np.arctan2),
    "pow": (2, lambda a, b: a ** b, np.power),
    "hypot": (2, lambda a, b: ca.sqrt(a * a + b * b), np.hypot),
    "min": (-2, lambda *a: _fold(ca.fmin, a), lambda *a: _fold(np.fmin, a)),
    "max": (-2, lambda *a: _fold(ca.fmax, a), lambda *a: _fold(np.fmax, a)),
}
CONSTANTS: dict[str, float] = {"pi": math.pi}
RESERVED = frozenset(FUNCTIONS) | frozenset(CONSTANTS)

_BINOPS = {ast.Add: ("+", lambda a, b: a + b), ast.Sub: ("-", lambda a, b: a - b),
           ast.Mult: ("*", lambda a, b: a * b), ast.Div: ("/", lambda a, b: a / b),
           ast.Pow: ("**", lambda a, b: a ** b)}
_HINTS = {ast.BitXor: "'^' is not a power here; write '**'", ast.Compare: "comparisons are not allowed",
          ast.Attribute: "attribute access is not allowed", ast.Subscript: "indexing is not allowed",
          ast.IfExp: "conditionals are not allowed (use min, max, abs or sign)",
          ast.BoolOp: "'and'/'or' are not allowed", ast.Lambda: "lambda is not allowed"}
MAX_LENGTH = 2000  # characters of one expression (a right-hand side is a line or two)
MAX_DEPTH = 300  # nesting of the tree (a sum of 300 terms; Python recursion stays far below its limit)


def _fold(op, args):
    out = args[0]
    for a in args[1:]:
        out = op(out, a)
    return out


class ExprError(ValueError):
    """A problem in an expression: ``message``, and the ``offset`` (characters from the start
    of the string) and ``length`` of the offending part."""

    def __init__(self, message: str, offset: int = 0, length: int = 1):
        super().__init__(message)
        self.message, self.offset, self.length = message, max(0, offset), max(1, length)


@dataclass(frozen=True)
class Parsed:
    """An expression's checked tree (``ast.Expression``) and its text."""

    text: str
    tree: ast.Expression


def _line_starts(text: str) -> list[int]:
    """Character offset of the start of each line (ast's lineno is 1-based)."""
    return [0] + [i + 1 for i, c in enumerate(text) if c == "\n"]


def _to_offset(wrapped: str, lineno: int, byte_col: int) -> int:
    """Character offset in the user's text of (lineno, UTF-8 byte column) in ``wrapped``
    (the text behind an added "(")."""
    starts = _line_starts(wrapped)
    start = starts[min(lineno, len(starts)) - 1]
    line = wrapped[start:].split("\n", 1)[0]
    col = len(line.encode("utf-8")[:byte_col].decode("utf-8", errors="ignore"))
    return start + col - 1  # the added "(" (on line 1; later lines start one later too)


def span(parsed: Parsed, node: ast.AST) -> tuple[int, int]:
    """(character offset, length) of ``node`` in the expression text."""
    wrapped = "(" + parsed.text
    a = _to_offset(wrapped, node.lineno, node.col_offset)
    b = _to_offset(wrapped, node.end_lineno, node.end_col_offset)
    return a, max(1, b - a)


def parse(text: str) -> Parsed:
    """Parse and check the node types (names are resolved by :class:`Compiler`); raises
    :class:`ExprError`."""
    if not text.strip():
        raise ExprError("empty expression; write the right-hand side, e.g. '-k*x + u'", 0, 1)
    if len(text) > MAX_LENGTH:
        raise ExprError(f"expression longer than {MAX_LENGTH} characters; use definitions "
                        "(define:) for its parts", MAX_LENGTH, 1)
    wrapped = "(" + text + "\n)"  # in parentheses, a block scalar's newlines are allowed
    try:
        tree = ast.parse(wrapped, mode="eval")
    except SyntaxError as e:
        starts = _line_starts(wrapped)
        lineno = min(e.lineno or 1, len(starts))
        off = starts[lineno - 1] + (e.offset or 1) - 1 - 1  # 1-based, the added "("
        msg = e.msg or "invalid syntax"
        if off >= len(text.rstrip()) or "never closed" in msg:
            end = len(text.rstrip())
            off = end if "never closed" not in msg else _open_paren(text, off)
            msg = msg.replace("'(' was never closed", "this '(' is never closed")
            if "never closed" not in msg:
                extra = _unmatched_close(text)
                off, msg = (extra, "unmatched ')'") if extra is not None else (off, "the expression ends too early")
        raise ExprError(f"syntax error: {msg}", min(max(off, 0), max(len(text) - 1, 0)), 1) from None
    except (RecursionError, MemoryError):
        raise ExprError("expression nested too deeply", 0, 1) from None
    parsed = Parsed(text, tree)
    _check_nodes(parsed, tree.body, 0)
    return parsed


def _unmatched_close(text: str) -> int | None:
    depth = 0
    for i, c in enumerate(text):
        depth += (c == "(") - (c == ")")
        if depth < 0:
            return i
    return None


def _open_paren(text: str, guess: int) -> int:
    """The '(' left open (the first one without its ')')."""
    stack = []
    for i, c in enumerate(text):
        if c == "(":
            stack.append(i)
        elif c == ")" and stack:
            stack.pop()
    return stack[0] if stack else guess


def _check_nodes(parsed: Parsed, node: ast.AST, depth: int) -> None:
    if depth > MAX_DEPTH:
        a, n = span(parsed, node)
        raise ExprError(f"expression nested more than {MAX_DEPTH} levels deep", a, n)

    def bad(msg: str, where: ast.AST = node):
        a, n = span(parsed, where)
        raise ExprError(msg, a, n)

    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            bad(f"only numbers are allowed here (got {node.value!r})")
        if not math.isfinite(float(node.value)):
            bad("the number is not finite")
        return
    if isinstance(node, ast.Name):
        return
    if isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, (ast.USub, ast.UAdd)):
            bad("only unary − and + are allowed")
        return _check_nodes(parsed, node.operand, depth + 1)
    if isinstance(node, ast.BinOp):
        if type(node.op) not in _BINOPS:
            a, _ = span(parsed, node.left)
            b, n = span(parsed, node.left)
            c, _ = span(parsed, node.right)
            gap = parsed.text[a + n:c]
            at = a + n + len(gap) - len(gap.lstrip(" \t\n()")) if gap.strip() else a
            width = max(1, len(gap.strip(" \t\n()")))
            raise ExprError(_HINTS.get(type(node.op), "operator not allowed (allowed: + - * / **)"),
                            at, width)
        _check_nodes(parsed, node.left, depth + 1)
        return _check_nodes(parsed, node.right, depth + 1)
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name):
            bad("only a function name can be called, e.g. sin(x)", node.func)
        if node.keywords:
            bad("keyword arguments are not allowed", node.keywords[0].value)
        for a in node.args:
            if isinstance(a, ast.Starred):
                bad("'*' arguments are not allowed", a)
            _check_nodes(parsed, a, depth + 1)
        return
    bad(_HINTS.get(type(node), f"{type(node).__name__.lower()} is not allowed in an expression "
                               "(numbers, names, + - * / **, functions)"))


class Compiler:
    """Turns parsed expressions into SX (``compile``) or numbers (``value``), names resolved in
    ``names`` (name -> SX or float); ``kinds`` says what each name is, for messages."""

    def __init__(self, names: Mapping[str, object], kinds: Mapping[str, str]):
        self.names, self.kinds = dict(names), dict(kinds)

    def _unknown(self, name: str, functions: bool) -> str:
        pool = list(FUNCTIONS) if functions else list(self.names) + list(CONSTANTS)
        close = difflib.get_close_matches(name, pool, n=1)
        if not close and not functions:
            close = difflib.get_close_matches(name, list(FUNCTIONS), n=1)
        what = "function" if functions else "name"
        hint = f"; did you mean '{close[0]}'?" if close else (
            f"; functions: {', '.join(FUNCTIONS)}" if functions
            else "; names are the states, inputs, parameters and definitions, and pi")
        return f"unknown {what} '{name}'{hint}"

    def compile(self, parsed: Parsed, numeric: Mapping[str, float] | None = None):
        """SX of the expression; with ``numeric`` (values of every name), also checks that
        each part is finite there, raising at the innermost part that is not."""
        return self._walk(parsed, parsed.tree.body, numeric)[0]

    def _walk(self, parsed: Parsed, node: ast.AST, numeric):
        def fail(msg: str, where: ast.AST = node):
            a, n = span(parsed, where)
            raise ExprError(msg, a, n)

        def finite(sx, val, what=""):
            if numeric is not None:
                v = np.asarray(val, float)
                if not np.all(np.isfinite(v)):
                    fail(f"{what or 'this part '}is {'NaN' if np.any(np.isnan(v)) else 'infinite'} at x0 "
                         f"(with the inputs at the point of U nearest 0); check the domain "
                         f"(log, sqrt, /, **) or x0")
            return sx, val

        if isinstance(node, ast.Constant):
            return float(node.value), float(node.value)
        if isinstance(node, ast.Name):
            if node.id in CONSTANTS:
                return CONSTANTS[node.id], CONSTANTS[node.id]
            if node.id in FUNCTIONS:
                fail(f"'{node.id}' is a function; call it, e.g. {node.id}(x)")
            if node.id not in self.names:
                fail(self._unknown(node.id, False))
            return self.names[node.id], (None if numeric is None else numeric[node.id])
        if isinstance(node, ast.UnaryOp):
            sx, val = self._walk(parsed, node.operand, numeric)
            if isinstance(node.op, ast.USub):
                return -sx, (None if val is None else -np.float64(val))
            return sx, val
        if isinstance(node, ast.BinOp):
            a, av = self._walk(parsed, node.left, numeric)
            b, bv = self._walk(parsed, node.right, numeric)
            op = _BINOPS[type(node.op)][1]
            val = None
            if numeric is not None:
                with np.errstate(all="ignore"):
                    val = op(np.float64(av), np.float64(bv))
            return finite(op(a, b), val)
        # Call (the only node left after _check_nodes)
        name = node.func.id
        if name not in FUNCTIONS:
            if name in self.names:
                fail(f"'{name}' is a {self.kinds.get(name, 'name')}, not a function", node.func)
            fail(self._unknown(name, True), node.func)
        arity, sx_fn, np_fn = FUNCTIONS[name]
        k = len(node.args)
        if (arity >= 0 and k != arity) or (arity == -2 and k < 2):
            want = "2 or more arguments" if arity == -2 else f"{arity} argument{'s' * (arity != 1)}"
            fail(f"{name}() takes {want} (got {k})")
        parts = [self._walk(parsed, a, numeric) for a in node.args]
        val = None
        if numeric is not None:
            with np.errstate(all="ignore"):
                val = np_fn(*[np.float64(v) for _, v in parts])
        return finite(sx_fn(*[s for s, _ in parts]), val, f"{name}(…) ")


def free_names(parsed: Parsed) -> list[ast.Name]:
    """The name nodes of an expression (function names excluded), in text order."""
    out = [n for n in ast.walk(parsed.tree.body) if isinstance(n, ast.Name)]
    calls = {id(c.func) for c in ast.walk(parsed.tree.body) if isinstance(c, ast.Call)}
    return sorted((n for n in out if id(n) not in calls), key=lambda n: (n.lineno, n.col_offset))

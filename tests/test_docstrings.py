"""The public faces document themselves: every public function and class of
``rampc_cli.api``, ``interfaces``, ``registry`` and ``conformance`` has a docstring that names
each of its arguments (or says it takes none) and says what it returns.

Public: the module's ``__all__``, else every name without a leading ``_`` defined in the
module; for a class also its public methods defined in it. An argument is named when the
word appears in the docstring (a class's own docstring names its constructor's arguments;
a method may be described in its class's docstring instead); "what it returns" is a word
``return``/``returns``/``yields``/``gives``, an arrow ``->`` or ``→``, a function annotated
``-> None`` needs none, and neither do methods called for their effect (``__init__``-like:
annotated ``-> None``).
"""

from __future__ import annotations

import importlib
import inspect
import re

import pytest

FACES = ("rampc_cli.api", "rampc_cli.interfaces", "rampc_cli.registry", "rampc_cli.conformance")
RETURNS = re.compile(r"\b(returns?|yields?|gives)\b|->|→", re.I)
NO_ARGS = re.compile(r"no arguments?|takes none|takes no\b", re.I)


def public(module):
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n, v in vars(module).items() if not n.startswith("_")
                 and (inspect.isfunction(v) or inspect.isclass(v))
                 and getattr(v, "__module__", None) == module.__name__]
    return [(n, getattr(module, n)) for n in names
            if inspect.isfunction(getattr(module, n)) or inspect.isclass(getattr(module, n))]


def params(fn, bound: bool) -> list[str]:
    sig = inspect.signature(fn)
    names = [p.name for p in sig.parameters.values()]
    return names[1:] if bound and names else names


def returns_nothing(fn) -> bool:
    ann = inspect.signature(fn).return_annotation
    return ann in (None, "None")


def problems_of_function(label, fn, doc, bound=False, context="") -> list[str]:
    if not doc.strip():
        return [f"{label}: no docstring"]
    text = doc + "\n" + context
    out = []
    args = params(fn, bound)
    if args:
        missing = [a for a in args if not re.search(rf"\b{re.escape(a)}\b", text)]
        if missing:
            out.append(f"{label}: the docstring does not name {missing}")
    elif not NO_ARGS.search(text) and not bound:
        out.append(f"{label}: takes no arguments: say so ('takes no arguments')")
    if not returns_nothing(fn) and not RETURNS.search(doc):
        out.append(f"{label}: the docstring does not say what it returns")
    return out


def own_methods(cls):
    for name, value in vars(cls).items():
        if name.startswith("_") or not (inspect.isfunction(value) or isinstance(value, (classmethod, staticmethod))):
            continue
        yield name, value


def problems(module_name: str) -> list[str]:
    module = importlib.import_module(module_name)
    out = []
    for name, obj in public(module):
        label = f"{module_name}.{name}"
        doc = inspect.getdoc(obj) or ""
        if inspect.isfunction(obj):
            out += problems_of_function(label, obj, doc)
            continue
        if not doc.strip():
            out.append(f"{label}: no docstring")
            continue
        try:
            init_args = params(obj, bound=False)
        except (TypeError, ValueError):
            init_args = []
        if "__init__" in vars(obj) or "__dataclass_fields__" in vars(obj):
            missing = [a for a in init_args if a not in ("args", "kwargs")
                       and not re.search(rf"\b{re.escape(a)}\b", doc)]
            if missing:
                out.append(f"{label}: the class docstring does not name its arguments {missing}")
        for mname, meth in own_methods(obj):
            fn = meth.__func__ if isinstance(meth, (classmethod, staticmethod)) else meth
            mdoc = inspect.getdoc(fn) or ""
            if not mdoc.strip() and re.search(rf"\b{mname}\b", doc):
                mdoc = doc  # described in the class's docstring
            out += problems_of_function(f"{label}.{mname}", fn, mdoc,
                                        bound=not isinstance(meth, staticmethod), context=doc)
    return out


@pytest.mark.parametrize("module_name", FACES)
def test_the_public_faces_document_arguments_and_returns(module_name):
    found = problems(module_name)
    assert not found, "\n".join(found)


def test_the_rule_catches_a_missing_argument_and_return():
    def f(seed, path):
        """Open the run at ``path``."""

    def g() -> int:
        """The answer; takes no arguments."""

    assert problems_of_function("f", f, f.__doc__) == ["f: the docstring does not name ['seed']",
                                                       "f: the docstring does not say what it returns"]
    assert problems_of_function("g", g, g.__doc__) == ["g: the docstring does not say what it returns"]

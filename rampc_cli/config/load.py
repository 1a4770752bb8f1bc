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

from collections.abc import Sequence

from pydantic import BaseModel, ValidationError

from rampc_cli.config.errors import Problem, ScenarioError
from rampc_cli.config.locations import validation_problems
from rampc_cli.config.overrides import set_override
from rampc_cli.config.yaml_loader import load_yaml


def load_model(model: type[BaseModel], text: str, path: str, sets: Sequence = ()):
    """Load YAML ``text``, apply ``--set`` overrides and validate as ``model``. An override is
    ``PATH=VALUE`` or ``(PATH=VALUE, label)``, the label being what problems name.

    Raises one ScenarioError listing every problem found (duplicate keys, bad overrides and
    validation errors), file positions in order, --set problems last.
    """
    problems: list[Problem] = []
    data, root = load_yaml(text, path, problems)
    for item in sets:
        assignment, label = item if isinstance(item, tuple) else (item, None)
        try:
            set_override(data, root, assignment, label)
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

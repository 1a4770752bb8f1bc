"""``--set PATH=VALUE``: the parsed VALUE spliced into the data and the node tree, its nodes
marked ``--set PATH=VALUE`` so problems on them name the override, not a file position."""

from __future__ import annotations

import copy

import yaml

from rampc_cli.config.errors import (
    CLI_MARK,
    SET_MARK,
    Problem,
    ScenarioError,
    field_path,
    short_repr,
)
from rampc_cli.config.locations import child
from rampc_cli.config.yaml_loader import parse_yaml

_MAP, _STR, _NULL = "tag:yaml.org,2002:map", "tag:yaml.org,2002:str", "tag:yaml.org,2002:null"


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


def set_override(data: dict, root_node, assignment: str, label: str | None = None) -> None:
    """Apply ``PATH=VALUE`` (e.g. ``controller.horizon=2.0``, ``disturbance.0.amplitude=[1,1]``)
    to the loaded data and node tree. VALUE is parsed by the same YAML loader. Missing
    mapping keys are created; bad syntax, a path into a scalar or an index out of range
    raise ScenarioError naming the ``--set`` argument (``label``: the argument as the user
    typed it, when ``assignment`` was expanded from it, e.g. ``controller=lampc``).
    """
    where = label if label and label.startswith(CLI_MARK) else SET_MARK + (label or assignment)
    dotted, eq, text = assignment.partition("=")
    parts = dotted.strip().split(".")
    if not eq or not all(parts):
        raise _set_error(where, "expected PATH=VALUE, e.g. controller.horizon=2.0")
    value, value_node, dupes = parse_yaml(text, where)
    if dupes:
        raise ScenarioError(dupes)
    mark = yaml.Mark(where, 0, 0, 0, None, None)
    if value_node is None:  # "PATH=" sets null
        value_node = yaml.ScalarNode(_NULL, "", mark, mark)
    obj, node = data, root_node
    for i, part in enumerate(parts):
        here = field_path(parts[:i]) or "the top level"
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
            raise _set_error(where, f"cannot set {part!r} inside {here}, which is {short_repr(obj)}")
        # Set or created entries get a key node with the override's mark, so errors about
        # them name --set; entries only passed through keep the file's key node.
        key_node = yaml.ScalarNode(_STR, part, mark, mark)
        if i == len(parts) - 1:
            new, new_node = value, value_node
        elif old is None:  # missing or empty: create the mapping
            new, new_node = {}, yaml.MappingNode(_MAP, [], mark, mark)
        else:
            found = child(node, key if isinstance(obj, list) else part)
            key_node = found[0] if found and found[0] is not None else key_node
            new, new_node = copy.copy(old), _copy_node(found[1] if found else None)
        obj[key] = new
        _put(node, part, key, key_node, new_node)
        obj, node = new, new_node


# --------------------------------------------------------------------------- all together



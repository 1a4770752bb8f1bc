"""The problems a scenario file can have, and the one exception that carries them (FILE:LINE:COL lines)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

SET_MARK = "--set "  # mark-name prefix of nodes that came from a CLI override
CLI_MARK = "--"  # any mark name starting so is a command-line option (--set, --seed, --duration)


@dataclass(frozen=True)
class Problem:
    """One user-facing error. ``line == 0`` means "no position" (e.g. a --set argument)."""

    path: str
    line: int
    col: int
    field: str
    message: str
    excerpt: str = ""  # the file's line and a caret line under the offending part (an expression)

    def __str__(self) -> str:
        path = self.path if len(self.path) <= 100 else self.path[:97] + "..."  # a huge --set VALUE
        where = f"{path}:{self.line}:{self.col}" if self.line else path
        text = f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"
        if self.excerpt:  # shown under the one line, as a compiler does
            return one_line(text) + "".join("\n    " + one_line(t) for t in self.excerpt.split("\n"))
        return one_line(text)


def one_line(text: str) -> str:
    """Escape control and line-separator characters (e.g. U+0085 from a YAML key), so each
    problem stays one line."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in text)


class ScenarioError(Exception):
    """A scenario could not be loaded; ``problems`` lists every reason found."""

    def __init__(self, problems: Sequence[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(map(str, self.problems)))


# --------------------------------------------------------------------------- loading




def short_repr(value) -> str:
    """``repr(value)`` cut to 60 characters, for messages."""
    r = repr(value)
    return r if len(r) <= 60 else r[:57] + "..."


def field_path(parts) -> str:
    """A field path as ``a.b.0.c``."""
    return ".".join(map(str, parts))

"""What a plant provides and what a controller (or one of its solver options) needs.

A plant config declares ``provides`` (a frozenset of :class:`Capability`), a controller
config ``needs`` (for its ``type:``), ``solver_needs`` (extra needs per ``solver:`` value;
``None``: that option runs on no plant) and ``waivers`` (a capability the scenario may stand
in for by giving a config field, e.g. ``lipschitz`` for ``L_f``). The scenario refuses an
incompatible pair before anything runs (:mod:`rampc_cli.scenario`), naming the plants that
do fit; ``rampc list`` prints the whole matrix (:func:`rampc_cli.registry.compatibility`).

Layer 0: imports nothing of rampc_cli.
"""

from __future__ import annotations

from enum import Enum


class Capability(str, Enum):
    """One thing a plant can provide to a controller."""

    LINEAR = "linear"  # f(x, u) = A x + B u exactly, A and B exposed
    CONTROL_AFFINE = "control_affine"  # ẋ = f(x) + B u: `drift` and constant `input_matrix`
    L_X = "l_x"  # analytic Lipschitz constants l_x, l_u of f (2.3), (4.6) in constants
    L_F = "L_f"  # analytic Lipschitz constant L_f of f over X × U (3.13) in constants

    @property
    def text(self) -> str:
        return _TEXT[self]


_TEXT = {
    Capability.LINEAR: "a linear plant (A, B)",
    Capability.CONTROL_AFFINE: "a control-affine plant ẋ = f(x) + B u (drift, input_matrix)",
    Capability.L_X: "the plant's Lipschitz constants l_x, l_u (2.3)",
    Capability.L_F: "the plant's Lipschitz constant L_f (3.13)",
}

NONE: frozenset[Capability] = frozenset()


def _field(cfg, path: str):
    value = cfg
    for part in path.split("."):
        value = getattr(value, part, None)
    return value


def needs(cls, solver: str | None = None, given=NONE) -> list[tuple[str, frozenset[Capability] | None]]:
    """``[(path, needs)]`` of controller config class ``cls``: ``("type", …)`` and, when the
    ``solver:`` option adds needs, ``("solver", …)`` (``None``: the option runs on no plant);
    capabilities in ``given`` (stood in for by the scenario) are dropped."""
    given = frozenset(given)
    out: list[tuple[str, frozenset[Capability] | None]] = [
        ("type", frozenset(getattr(cls, "needs", NONE)) - given)]
    extra = getattr(cls, "solver_needs", {})
    if solver in extra:
        need = extra[solver]
        out.append(("solver", None if need is None else frozenset(need) - given))
    return out


def given(cfg) -> frozenset[Capability]:
    """The capabilities a controller config stands in for (its waiver fields that are set)."""
    return frozenset(cap for cap, path in getattr(cfg, "waivers", {}).items()
                     if _field(cfg, path) is not None)


def missing(cls, provides, solver: str | None = None, given=NONE) -> list[tuple[str, frozenset[Capability] | None]]:
    """The needs of controller ``cls`` (with ``solver``) a plant with ``provides`` does not meet."""
    have = frozenset(provides)
    return [(path, need) for path, need in needs(cls, solver, given)
            if need is None or not need <= have]


def describe(need: frozenset[Capability]) -> str:
    return " and ".join(c.text for c in Capability if c in need)

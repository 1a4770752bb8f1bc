"""Heavy modules imported on first use, so commands that never compute stay light.

``ca = lazy("casadi")`` at a module's top reads like ``import casadi as ca`` but imports
CasADi only when an attribute is first taken (``ca.SX``…). ``rampc --help``, ``list``,
``validate`` and ``show`` load every configuration class and never build a plant, so they
never import CasADi (tests/test_startup.py checks ``sys.modules``).
"""

from __future__ import annotations

import importlib


class LazyModule:
    """A stand-in for module ``name``: the first attribute access imports it, and copies
    its namespace in, so later accesses cost what a module attribute costs."""

    def __init__(self, name: str):
        self.__dict__["_lazy_name"] = name

    def __getattr__(self, attr: str):
        module = importlib.import_module(self.__dict__["_lazy_name"])
        self.__dict__.update(vars(module))
        return getattr(module, attr)

    def __repr__(self) -> str:
        return f"<lazy module {self.__dict__['_lazy_name']!r}>"


def lazy(name: str) -> LazyModule:
    return LazyModule(name)

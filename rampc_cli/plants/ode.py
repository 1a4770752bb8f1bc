"""Plant ``ode``: your own system, written in the scenario as ``ẋ = f(x, u)``.

Named states and inputs (with units and bounds: the boxes X and U), named parameters,
optional named definitions (intermediate expressions, each may use those before it), the
initial state ``x0`` and one right-hand side per state in the grammar of
:mod:`rampc_cli.plants.expressions` (numbers, names, ``+ - * / **``, unary ``-``,
parentheses, ``sin cos tan asin acos atan sinh cosh tanh exp log log10 sqrt abs sign``,
``atan2 pow hypot``, ``min max``, the constant ``pi``)::

    plant:
      type: ode
      states:
        - {name: theta, unit: rad, min: -1, max: 1}
        - {name: omega, unit: rad/s, min: -1, max: 1}
      inputs:
        - {name: tau, unit: "1/s^2", min: -1, max: 1}
      parameters: {b: 0.1}
      rhs:
        theta: omega
        omega: -sin(theta) - b*omega + tau
      x0: [0.5, 0]

=================  ======================================================================
field              meaning
=================  ======================================================================
states, inputs     ``{name, unit, min, max}`` each: the names the expressions use, X, U
parameters         ``{name: number}``, substituted as constants
define             ``{name: expression}``, in order (e.g. an Arrhenius rate)
rhs                ``{state name: expression}``: ``ẋ_i``, one per state
x0                 initial state (in X); every expression must be finite there
time               ``continuous`` (the only form: a discrete map is refused, see below)
disturbance_input  ``additive`` (default): Δ(t, x) ∈ Rⁿ is added to every ``ẋ_i``; or an
                   n×p matrix ``E``: ``ẋ = f(x, u) + E Δ(t, x)`` with the scenario's Δ ∈ Rᵖ
constants          ``{l_x, l_u, L_f, f_max}`` you know for f (they enable ampc, eampc, …)
=================  ======================================================================

With a matrix ``E`` the scenario's ``disturbance:`` is sized p (a sinusoid's amplitude has p
entries, an ``affine_state`` matrix is p×n); what the simulator adds, what the runner logs as
``/truth/…delta`` and what the monitors and the controllers' theory call Δ is the
effective n-vector ``E Δ`` (its bounds: those of Δ times ``‖E‖``,
:func:`rampc_cli.backends.disturbances.plant_delta_bounds`). ``rampc check`` states it.

Nothing in the file is ever run as Python: the expressions are parsed with :mod:`ast`,
only whitelisted node types are accepted, and each is mapped to one CasADi SX operation.
A bad expression is one ``FILE:LINE:COL`` line with a caret under the offending part.

Capabilities are derived from the SX expression (rampc_cli.config.capabilities):
``linear`` when ``∂f/∂x`` and ``∂f/∂u`` are constant and ``f(0, 0) = 0`` (``A``, ``B``
exposed: the QP paths, tube MPC), ``control_affine`` when ``∂f/∂u`` is constant
(``drift`` and ``input_matrix``: EAMPC), ``l_x`` / ``L_f`` when ``constants`` gives them.
The class-level facts (``OdeConfig.n_states``, ``provides``, the ``rampc list`` matrix)
are those of :meth:`OdeConfig.example`, a damped normalised pendulum; a scenario's plant
has its own, from its expressions.

Not supported (refused at validation): ``time: discrete``. The controllers, their
guarantees (the dissertation's sampled-data setting: a continuous-time ``ẋ = f(x, u)``
under a zero-order hold) and the simulator are for continuous time; a zero-order-hold
model ``x⁺ = A_d x + B_d u`` at period ``T`` is the ODE ``ẋ = A x + B u`` with
``A = logm(A_d)/T``, ``B = (A_d − I)⁻¹ A B_d`` (docs/your-own-system.md).
"""

from __future__ import annotations

import functools
import keyword
from typing import Annotated, ClassVar, Literal, Union

import numpy as np
from pydantic import Field, FiniteFloat, PositiveFloat, StringConstraints, model_validator

from rampc_cli.config.base import Matrix, Strict, Vector
from rampc_cli.config.capabilities import Capability as C
from rampc_cli.config.lazy import lazy
from rampc_cli.plants import expressions as ex
from rampc_cli.plants.base import (
    Box,
    Plant,
    PlantConfigBase,
    TheoryConstants,
    control_affine_plant,
)

ca = lazy("casadi")

Identifier = Annotated[str, StringConstraints(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$", max_length=40)]
MAX_STATES = 50
Expression = Annotated[str, StringConstraints(max_length=100_000)]  # the grammar says more past 2000


DISCRETE_REFUSED = (
    "[time] a discrete map x⁺ = f(x, u) is not supported: the controllers, their guarantees (the "
    "dissertation's sampled-data setting, a continuous-time ẋ = f(x, u) under a zero-order hold) "
    "and the simulator are for continuous time; write the ODE and leave time: continuous (a "
    "zero-order-hold x⁺ = A_d x + B_d u at period T is ẋ = A x + B u with A = logm(A_d)/T, "
    "B = (A_d − I)⁻¹ A B_d; see docs/your-own-system.md)")


class SignalSpec(Strict):
    """One state or input: its name (as the expressions use it), unit and bounds."""

    name: Identifier = Field(description="the name the expressions use (letters, digits, _)")
    unit: str = Field(default="", max_length=40, description="unit, for plots and tables")
    min: FiniteFloat = Field(description="lower bound (the box X or U)")
    max: FiniteFloat = Field(description="upper bound (the box X or U)")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.min < self.max:
            raise ValueError(f"[max] must be greater than min (got min {self.min}, max {self.max})")
        return self


class OdeConstants(Strict):
    """Constants of f you know (norms as the controllers' docs say); each enables what needs it."""

    l_x: PositiveFloat | None = Field(default=None, description="Lipschitz constant of f in x (2.3), (4.6)")
    l_u: PositiveFloat | None = Field(default=None, description="Lipschitz constant of f in u (2.3)")
    L_f: PositiveFloat | None = Field(default=None, description="Lipschitz constant of f over X × U (3.13)")
    f_max: PositiveFloat | None = Field(default=None, description="bound on ‖f‖ over X (4.7)")


class _Model:
    """The compiled model of one config: symbols, ``f`` as SX, derived structure."""

    def __init__(self, cfg: OdeConfig):
        names, kinds = {}, {}
        x = ca.SX.sym("x", len(cfg.states))
        u = ca.SX.sym("u", len(cfg.inputs))
        for i, s in enumerate(cfg.states):
            names[s.name], kinds[s.name] = x[i], "state"
        for j, s in enumerate(cfg.inputs):
            names[s.name], kinds[s.name] = u[j], "input"
        for k, v in cfg.parameters.items():
            names[k], kinds[k] = float(v), "parameter"
        comp = ex.Compiler(names, kinds)
        for k, text in cfg.define.items():
            comp.names[k], comp.kinds[k] = comp.compile(ex.parse(text)), "definition"
        self.x, self.u = x, u
        self.f = ca.vertcat(*[comp.compile(ex.parse(cfg.rhs[s.name])) for s in cfg.states])
        self.f = ca.SX(self.f) if not isinstance(self.f, ca.SX) else self.f
        xu = ca.vertcat(x, u)
        self.Jx, self.Ju = ca.jacobian(self.f, x), ca.jacobian(self.f, u)
        self.input_constant = not ca.depends_on(self.Ju, xu)
        zero = ca.Function("f0", [x, u], [self.f])(np.zeros(x.shape[0]), np.zeros(u.shape[0]))
        self.linear = (self.input_constant and not ca.depends_on(self.Jx, xu)
                       and bool(np.all(np.asarray(zero, float) == 0.0)))

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        fn = ca.Function("J", [self.x, self.u], [self.Jx, self.Ju])
        A, B = fn(np.zeros(self.x.shape[0]), np.zeros(self.u.shape[0]))
        return np.asarray(A, float), np.asarray(B, float)


@functools.lru_cache(maxsize=64)
def _compiled(key: str) -> _Model:
    return _Model(OdeConfig.model_validate_json(key))


class _ByModel:
    """A plant fact derived from the model: on an instance, from its expressions; on the
    class, the fact of :meth:`OdeConfig.example` (what ``rampc list`` and the matrix show),
    stated here so that the catalogue commands never import CasADi (a test checks it
    against the example's model)."""

    def __init__(self, fn, of_example):
        self.fn, self.of_example = fn, of_example

    def __get__(self, obj, owner):
        return self.of_example if obj is None else self.fn(obj)


class OdeConfig(PlantConfigBase):
    """Your own ẋ = f(x, u), written in the scenario: named states, inputs, parameters, expressions."""

    type: Literal["ode"] = "ode"
    time: Literal["continuous", "discrete"] = Field(
        default="continuous", description="continuous-time ẋ = f(x, u) (discrete maps are refused)")
    states: list[SignalSpec] = Field(min_length=1, max_length=MAX_STATES,
                                     description="the states x, in order: {name, unit, min, max}")
    inputs: list[SignalSpec] = Field(min_length=1, max_length=MAX_STATES,
                                     description="the inputs u, in order: {name, unit, min, max}")
    parameters: dict[Identifier, FiniteFloat] = Field(
        default_factory=dict, description="named constants the expressions use")
    define: dict[Identifier, Expression] = Field(
        default_factory=dict, description="named intermediate expressions, in order")
    rhs: dict[Identifier, Expression] = Field(description="ẋ_i for each state name, an expression")
    x0: Vector = Field(description="initial state, in the order of states")
    disturbance_input: Union[Literal["additive"], Matrix] = Field(
        default="additive", description="how Δ enters: 'additive' (Δ ∈ Rⁿ added to every ẋ_i) "
                                        "or an n×p matrix E (ẋ = f + E Δ, the scenario's Δ ∈ Rᵖ)")
    constants: OdeConstants = Field(default_factory=OdeConstants,
                                    description="constants of f you know: l_x, l_u, L_f, f_max")

    matrix_note: ClassVar[str] = ("ode: the column is its example's (a control-affine pendulum "
                                  "with l_x given); a scenario's ode plant has the capabilities "
                                  "its expressions and constants give")
    n_states = _ByModel(lambda c: len(c.states), 2)
    n_inputs = _ByModel(lambda c: len(c.inputs), 1)
    linear = _ByModel(lambda c: c.model().linear, False)
    provides = _ByModel(lambda c: c._provides(), frozenset({C.CONTROL_AFFINE, C.L_X}))

    @classmethod
    @functools.cache
    def example(cls) -> OdeConfig:
        """A damped normalised pendulum θ̈ = −sin θ − 0.1 θ̇ + τ on |θ|, |θ̇|, |τ| ≤ 1 (control
        affine; ∞-norm l_x = 1.1, l_u = 1, f_max = max over X of ‖drift‖∞ = 1)."""
        return cls(states=[{"name": "theta", "unit": "rad", "min": -1, "max": 1},
                           {"name": "omega", "unit": "rad/s", "min": -1, "max": 1}],
                   inputs=[{"name": "tau", "unit": "rad/s^2", "min": -1, "max": 1}],
                   parameters={"b": 0.1},
                   rhs={"theta": "omega", "omega": "-sin(theta) - b*omega + tau"},
                   x0=[0.0, 0.0], constants={"l_x": 1.1, "l_u": 1.0, "f_max": 1.0})

    # ----------------------------------------------------------------- validation

    @model_validator(mode="after")
    def _expressions(self):
        problems = self._name_problems()
        if not problems:
            problems = self._expression_problems()
        if self.time == "discrete":
            problems.append(DISCRETE_REFUSED)
        problems += self._input_matrix_problems()
        if problems:
            raise ValueError("\n".join(problems))
        return self

    def _input_matrix_problems(self) -> list[str]:
        E, n = self.disturbance_input, len(self.states)
        if E == "additive":
            return []
        widths = {len(r) for r in E}
        if len(E) != n or len(widths) != 1:
            shape = f"{len(E)} rows of {'/'.join(str(w) for w in sorted(widths))} entries"
            return [f"[disturbance_input] must be an n×p matrix E in ẋ = f + E Δ: {n} rows (one "
                    f"per state) of p entries each (one per entry of Δ); got {shape}"]
        return []

    def disturbance_size(self) -> int:
        """``p``: the columns of the disturbance input matrix (``n`` when additive)."""
        E = self.disturbance_input
        return len(self.states) if E == "additive" else len(E[0])

    def input_matrix(self) -> np.ndarray | None:
        """``E`` (n×p) as an array, ``None`` when Δ is additive (the identity)."""
        return None if self.disturbance_input == "additive" else np.asarray(self.disturbance_input, float)

    def _name_problems(self) -> list[str]:
        problems, seen = [], {}
        groups = [("states", [s.name for s in self.states]), ("inputs", [s.name for s in self.inputs]),
                  ("parameters", list(self.parameters)), ("define", list(self.define))]
        for group, names in groups:
            for i, name in enumerate(names):
                where = f"{group}.{i}.name" if group in ("states", "inputs") else f"{group}.{name}"
                if name in ex.RESERVED or keyword.iskeyword(name):
                    problems.append(f"[{where}] '{name}' is a function, constant or keyword of the "
                                    "expression grammar; choose another name")
                elif name in seen:
                    problems.append(f"[{where}] the name '{name}' is already used by {seen[name]}")
                else:
                    seen[name] = group.rstrip("s") if group != "define" else "a definition"
        state_names = [s.name for s in self.states]
        for key in self.rhs:
            if key not in state_names:
                import difflib

                close = difflib.get_close_matches(key, state_names, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else f"; the states are {', '.join(state_names)}"
                problems.append(f"[rhs.{key}] '{key}' is not a state{hint}")
        missing = [s for s in state_names if s not in self.rhs]
        if missing:
            problems.append(f"[rhs] no right-hand side for {', '.join(missing)}: give one "
                            f"expression per state ({', '.join(state_names)})")
        return problems

    def _expression_problems(self) -> list[str]:
        """Parse, resolve and (when x0 fits) evaluate every expression at x0: the first
        problem of each as ``[field@offset:length] message``."""
        x0_fits = len(self.x0) == len(self.states)
        u0 = np.clip(0.0, [s.min for s in self.inputs], [s.max for s in self.inputs])
        numeric = {}
        names, kinds = {}, {}
        x = ca.SX.sym("x", len(self.states))
        u = ca.SX.sym("u", len(self.inputs))
        for i, s in enumerate(self.states):
            names[s.name], kinds[s.name] = x[i], "state"
            numeric[s.name] = float(self.x0[i]) if x0_fits else 0.0
        for j, s in enumerate(self.inputs):
            names[s.name], kinds[s.name] = u[j], "input"
            numeric[s.name] = float(u0[j])
        for k, v in self.parameters.items():
            names[k], kinds[k], numeric[k] = float(v), "parameter", float(v)
        comp = ex.Compiler(names, kinds)
        problems = []
        items = [(f"define.{k}", k, t) for k, t in self.define.items()]
        items += [(f"rhs.{k}", None, t) for k, t in self.rhs.items()]
        for field, name, text in items:
            try:
                parsed = ex.parse(text)
                sx = comp.compile(parsed, numeric if x0_fits else None)
            except ex.ExprError as e:
                problems.append(f"[{field}@{e.offset}:{e.length}] {e.message}")
                if name is not None:  # a broken definition: later uses are not its problem
                    comp.names[name], comp.kinds[name], numeric[name] = 0.0, "definition", 0.0
                continue
            if name is not None:
                comp.names[name], comp.kinds[name] = sx, "definition"
                if x0_fits:
                    numeric[name] = float(ca.Function("v", [x, u], [sx])(
                        np.asarray(self.x0, float), u0))
        return problems

    # ----------------------------------------------------------------- the plant

    def model(self) -> _Model:
        return _compiled(self.model_dump_json())

    def _provides(self) -> frozenset[C]:
        m = self.model()
        caps = set()
        if m.linear:
            caps.add(C.LINEAR)
        if m.input_constant:
            caps.add(C.CONTROL_AFFINE)
        if self.constants.l_x is not None:
            caps.add(C.L_X)
        if self.constants.L_f is not None:
            caps.add(C.L_F)
        return frozenset(caps)

    def boxes(self) -> tuple[Box, Box]:
        return (Box([s.min for s in self.states], [s.max for s in self.states]),
                Box([s.min for s in self.inputs], [s.max for s in self.inputs]))

    def build(self) -> Plant:
        plant = self._build()
        plant.disturbance_input = self.input_matrix()
        return plant

    def _build(self) -> Plant:
        m = self.model()
        X, U = self.boxes()
        sn, su = [s.name for s in self.states], [s.unit for s in self.states]
        un, uu = [s.name for s in self.inputs], [s.unit for s in self.inputs]
        c = self.constants
        consts = TheoryConstants(l_x=c.l_x, l_u=c.l_u, L_f=c.L_f, f_max=c.f_max,
                                 parameters=dict(self.parameters))
        if m.input_constant:  # linear ones too: A x is their drift (tube and eampc both run)
            A, B = m.matrices()
            drift = ca.substitute(m.f, m.u, ca.DM.zeros(m.u.shape[0]))
            plant = control_affine_plant("ode", drift, m.x, B, X, U, sn, un, su, uu, constants=consts)
            if m.linear:
                plant.A, plant.B = A, B
            return plant
        f = ca.Function("f", [m.x, m.u], [m.f], ["x", "u"], ["xdot"])
        return Plant("ode", sn, un, su, uu, X, U, f, constants=consts)

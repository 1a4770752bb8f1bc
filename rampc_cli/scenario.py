"""The scenario file: one experiment, validated before anything runs.

A scenario names a plant, a controller, the disturbance ``Δ`` (a list is summed), the
measurement noise ``ω``, the backend and the logging options. Every component is a
discriminated union on ``type:`` (``rampc list`` prints the catalogue, ``rampc schema``
the JSON Schema). Cross-field checks run here, so a bad file never reaches the runner:
every component's ``size_problems(n, m)`` and ``plant_problems(plant)`` (the same two
hooks on every config, :class:`rampc_cli.config.Strict`; the plant's own include
``x0 ∈ X``), the controller's needs against the plant's capabilities
(:mod:`rampc_cli.config.capabilities`), and the first controller period against the duration.
"""

from __future__ import annotations

import re
from typing import Literal, Union

from pydantic import (
    BaseModel,
    Field,
    FiniteFloat,
    NonNegativeInt,
    PositiveFloat,
    StrictBool,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    model_validator,
)

from rampc_cli.backends.disturbances import DisturbanceSpec, NoDisturbanceConfig
from rampc_cli.backends.noise import NoNoiseConfig
from rampc_cli.backends.sim import SimConfig
from rampc_cli.config.base import Strict, problems_of, under
from rampc_cli.config.errors import SET_MARK, Problem, ScenarioError
from rampc_cli.config.load import load_model
from rampc_cli.config.locations import validation_problems
from rampc_cli.config.overrides import set_override
from rampc_cli.config.yaml_loader import load_yaml
from rampc_cli.registry import (
    BackendConfig,
    ControllerConfig,
    NoiseConfig,
    PlantConfig,
    capability_problems,
)

MAX_NAME = 100  # a run directory name; the file system allows 255 bytes, a sweep adds suffixes
MAX_SEED = 2**64 - 1  # the random generators take 64-bit seeds
MAX_DURATION = 1e7  # simulated seconds (≈ 116 days): finite work
MAX_UPDATES = 10_000_000  # controller periods per run
MAX_FILE_BYTES = 1_000_000  # a scenario file is a few kB; anything larger is not one


CODE_KEYS = ("module", "import", "plugin", "entry_point", "class", "path")
NO_CODE = ("a scenario names a component by its type: tag and never makes rampc import code; "
           "load your component with `rampc --plugin FILE.py …` (or RAMPC_PLUGINS) or install "
           "a package with a rampc.plants/controllers/… entry point, then write its type:")


class LoggingConfig(Strict):
    """What the run records and how often the record is made durable."""

    flush_interval: PositiveFloat = Field(
        default=0.5, description="wall-clock seconds between MCAP chunk flushes (bounds data lost on a kill)")
    compression: Literal["zstd", "lz4", "none"] = Field(default="zstd", description="MCAP chunk compression")
    prediction: StrictBool = Field(default=True, description="log the predicted trajectories every update")


PARTS = ("plant", "controller", "disturbance", "noise", "backend")


def cross_field_problems(parts: dict, duration: float | None) -> list[str]:
    """``"[path] message"`` of the checks across components: every component's
    ``size_problems(n, m)`` and (when the sizes fit) ``plant_problems(plant)``, the
    controller's needs against the plant's capabilities, the backend's ``truth_problems(plant,
    disturbance)`` (whether it can integrate them), and the controller period against the
    duration. ``parts`` maps each of :data:`PARTS` to its validated config (a missing
    one is skipped: it had its own errors); the plant must be there."""
    p = parts["plant"]
    n, m = p.n_states, p.n_inputs
    paths = [path for path in PARTS if parts.get(path) is not None]
    problems: list[str] = []
    for path in paths:
        if path == "disturbance":
            problems += _disturbance_size_problems(parts[path], p, n, m)
        else:
            problems += problems_of(parts[path], path, "size_problems", n, m)
    ctrl = parts.get("controller")
    refused = under("controller", capability_problems(ctrl, p)) if ctrl is not None else []
    if not problems:  # what needs the plant assumes the sizes fit (a tube design builds it)
        for path in paths:
            if not (refused and path == "controller"):
                problems += problems_of(parts[path], path, "plant_problems", p)
    problems += refused
    backend = parts.get("backend")
    if not problems and hasattr(backend, "truth_problems"):  # how the backend integrates the truth
        problems += under("backend", backend.truth_problems(p, parts.get("disturbance")))
    key = getattr(ctrl, "period_key", "period")
    period = getattr(ctrl, key, 0.0)
    if duration is not None and period > duration:
        symbol = "δ" if key == "period" else key
        problems.append(f"[controller.{key}] {symbol} = {period} s exceeds the duration {duration} s")
    return problems


def _disturbance_size_problems(spec, plant, n: int, m: int) -> list[str]:
    """The disturbance is sized ``p = plant.disturbance_size()``: ``n`` unless Δ enters
    through an n×p ``plant.disturbance_input``, which each problem then names."""
    from rampc_cli.backends.disturbances import disturbance_size_problems

    size = getattr(plant, "disturbance_size", None)
    p = size() if callable(size) else n
    problems = under("disturbance", disturbance_size_problems(spec, p, m, n))
    if p == n and getattr(plant, "disturbance_input", "additive") == "additive":
        return problems
    why = f" (Δ ∈ R^{p} enters as E Δ through the {n}×{p} matrix plant.disturbance_input)"
    return [q.replace("one per state", "one per entry of Δ") + why for q in problems]


class Scenario(Strict):
    """One closed-loop experiment."""

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", max_length=MAX_NAME,
                      description=f"run directory name under runs/ (letters, digits, _ . -; "
                                  f"at most {MAX_NAME} characters)")
    description: str = Field(default="", description="free text shown by `rampc show`")
    seed: NonNegativeInt = Field(default=0, le=MAX_SEED,
                                 description="seeds every random source of the run (< 2⁶⁴)")
    duration: FiniteFloat = Field(gt=0, le=MAX_DURATION, description="simulated time in s")
    plant: PlantConfig
    controller: ControllerConfig
    disturbance: DisturbanceSpec = Field(default_factory=NoDisturbanceConfig,
                                         description="Δ(t, x); a list is summed")
    noise: NoiseConfig = Field(default_factory=NoNoiseConfig, description="measurement noise ω")
    backend: BackendConfig = Field(default_factory=SimConfig, description="where the plant lives")
    logging: LoggingConfig = Field(default_factory=LoggingConfig)

    @model_validator(mode="before")
    @classmethod
    def _no_code(cls, data):
        """A scenario names components by their ``type:`` tag; it can never make rampc
        import code (no module paths, no ``module:`` keys)."""
        if isinstance(data, dict):
            problems = []
            for part in PARTS:
                value = data.get(part)
                for i, v in enumerate(value if isinstance(value, list) else [value]):
                    if not isinstance(v, dict):
                        continue
                    at = f"{part}.{i}" if isinstance(value, list) else part
                    problems += [f"[{at}.{k}] {NO_CODE}" for k in CODE_KEYS if k in v]
                    tag = v.get("type")
                    if isinstance(tag, str) and any(c in tag for c in ".:/\\"):
                        problems.append(f"[{at}.type] {tag!r} looks like a module path: {NO_CODE}")
            if problems:
                raise ValueError("\n".join(problems))
        return data

    @model_validator(mode="after")
    def _cross_field(self):
        parts = {path: getattr(self, path) for path in PARTS}
        problems = cross_field_problems(parts, self.duration)
        if problems:
            raise ValueError("\n".join(problems))
        return self

    @model_validator(mode="after")
    def _bounded_work(self):
        """Finite work: at most ``MAX_UPDATES`` controller periods in the duration."""
        period = getattr(self.controller, "period", 0.0)
        if isinstance(period, float) and period > 0 and self.duration / period > MAX_UPDATES:
            raise ValueError(f"[duration] {self.duration:g} s is {self.duration / period:.3g} controller "
                             f"periods; at most {MAX_UPDATES:.0e} per run (shorten it)")
        return self

    @model_validator(mode="after")
    def _declared_delay(self):
        """``delay_compensation: predict`` without ``delay_estimate``: τ̂ is the delay the
        backend declares (``compute_delay`` fixed: τ; distribution: its median), written into
        the resolved scenario (rampc_cli.controllers.compensation)."""
        ctrl, delay = self.controller, getattr(self.backend, "compute_delay", None)
        if (getattr(ctrl, "delay_compensation", "none") == "predict" and ctrl.delay_estimate is None
                and hasattr(delay, "nominal")):
            ctrl.delay_estimate = delay.nominal()
        return self

    def resolved(self) -> dict:
        """The scenario with every default filled in, JSON-able (written to the run dir)."""
        return self.model_dump(mode="json")


_MODELS: dict[tuple, type[Scenario]] = {}


def scenario_model() -> type[Scenario]:
    """The scenario model for the components known now: :class:`Scenario` itself, or (with
    plugins loaded, :func:`rampc_cli.registry.load_plugins`) a subclass whose ``type:``
    unions also hold the plugins' config classes (cached per set of plugins): the top-level
    ones, ``affine_state``'s nested ``plus:``, and each controller's ``cost:`` (the plugin
    costs the controller can use, :func:`rampc_cli.registry.cost_users`)."""
    from pydantic import create_model

    from rampc_cli.backends.disturbances import DISTURBANCES
    from rampc_cli.registry import FAMILIES, family, plugin_key, tagged_union

    key = plugin_key()
    fams = {f: family(f) for f in ("plants", "controllers", "backends", "disturbances", "costs")}
    if all(fams[f] == FAMILIES[f] for f in fams):
        return Scenario
    if key not in _MODELS:
        fields = Scenario.model_fields
        plugin_costs = fams["costs"][len(FAMILIES["costs"]):]
        dist = _open_disturbances(DISTURBANCES + fams["disturbances"][len(DISTURBANCES):])
        controllers = tuple(_open_costs(c, plugin_costs) for c in fams["controllers"])
        _MODELS[key] = create_model(
            "Scenario", __base__=Scenario, __doc__=Scenario.__doc__,
            __validators__={"_plugin_costs": model_validator(mode="before")(_plugin_cost_refused)},
            plant=(tagged_union(fams["plants"]), ...),
            controller=(tagged_union(controllers), ...),
            backend=(tagged_union(fams["backends"]), Field(default_factory=SimConfig,
                                                          description=fields["backend"].description)),
            disturbance=(Union[dist, list[dist]], Field(default_factory=NoDisturbanceConfig,
                                                       description=fields["disturbance"].description)))
    return _MODELS[key]


def _open_disturbances(classes):
    """The disturbance union of ``classes`` with ``affine_state`` replaced by a subclass whose
    ``plus:`` takes the same union (plugins nest like the built-ins)."""
    from typing import ForwardRef

    from pydantic import create_model

    from rampc_cli.backends.disturbances import AffineStateConfig
    from rampc_cli.registry import tagged_union

    if not any(c is AffineStateConfig for c in classes):
        return tagged_union(classes)
    field = AffineStateConfig.model_fields["plus"]
    opened = create_model("AffineStateConfig", __base__=AffineStateConfig, __doc__=AffineStateConfig.__doc__,
                          plus=(Union[ForwardRef("OpenSpec"), None], Field(default=None, description=field.description)))
    dist = tagged_union(tuple(opened if c is AffineStateConfig else c for c in classes))
    opened.model_rebuild(_types_namespace={"OpenSpec": Union[dist, list[dist]]})
    return dist


def _open_costs(ctrl_cls, plugin_costs):
    """``ctrl_cls``, or (when a plugin cost fits its ``cost:`` field) a subclass whose ``cost:``
    also takes those plugin costs; a ``cost:`` without ``type:`` stays ``quadratic``."""
    from pydantic import create_model, field_validator

    from rampc_cli.registry import cost_builtins, tagged_union, type_name

    builtins = cost_builtins(ctrl_cls)
    fits = tuple(c for c in plugin_costs if any(issubclass(c, b) for b in builtins))
    if not fits:
        return ctrl_cls
    field = ctrl_cls.model_fields["cost"]
    default = type_name(builtins[0]) if len(builtins) == 1 else None  # a union already needs type:

    def typed(cls, v):
        return {"type": default, **v} if isinstance(v, dict) and default is not None else v

    return create_model(ctrl_cls.__name__, __base__=ctrl_cls, __doc__=ctrl_cls.__doc__,
                        __validators__={"_cost_type": field_validator("cost", mode="before")(typed)},
                        cost=(tagged_union(builtins + fits), Field(description=field.description)))


def _plugin_cost_refused(cls, data):
    """A plugin cost named in a controller that cannot use it: one line saying which can."""
    from rampc_cli.registry import FAMILIES, catalogue, cost_users

    ctrl = data.get("controller") if isinstance(data, dict) else None
    cost = ctrl.get("cost") if isinstance(ctrl, dict) else None
    tag = cost.get("type") if isinstance(cost, dict) else None
    costs = catalogue("costs")
    if not isinstance(tag, str) or tag not in costs or costs[tag] in FAMILIES["costs"]:
        return data
    users = cost_users(costs[tag])
    ctrl_cls = catalogue("controllers").get(ctrl.get("type"))
    if ctrl_cls is None or ctrl.get("type") in users:
        return data
    from rampc_cli.registry import cost_builtins

    takes = " or ".join(c.__name__ for c in cost_builtins(ctrl_cls)) or "no cost: field"
    raise ValueError(f"[controller.cost.type] the plugin cost {tag!r} cannot be used by {ctrl['type']}: it "
                     f"takes a cost that is a {takes} (a plugin cost subclasses one; "
                     f"docs/adding-a-component.md); controllers that accept {tag!r}: "
                     f"{', '.join(users) if users else 'none'}")


def load_scenario(path: str, sets=(), seed=None, duration=None):
    """Read, override and validate a scenario; raises :class:`ScenarioError`."""
    sets = list(sets)
    if seed is not None:  # problems name the option as typed, not a --set
        sets.append((f"seed={seed}", f"--seed {seed}"))
    if duration is not None:
        sets.append((f"duration={duration}", f"--duration {duration}"))
    text = read_scenario_text(path)
    sets = component_sets(text, sets)
    try:
        return load_model(scenario_model(), text, path, sets)
    except ScenarioError as err:
        more = _independent_problems(text, path, sets, err.problems) + _swap_hints(sets)
        if not more:
            raise
        raise ScenarioError(sorted(err.problems + more, key=lambda p: (p.line == 0, p.line, p.col))) from None


def _swap_hints(sets) -> list[Problem]:
    """For ``--set controller.type=lampc`` that failed: how to swap the whole section."""
    return [Problem(SET_MARK + s.strip(), 0, 0, "", f"this changes only the type and keeps the other "
                    f"fields of {m[1]}; to swap the whole {m[1]} for {m[2]}'s preset use "
                    f"--set {m[1]}={m[2]}")
            for s in sets if isinstance(s, str) and (m := _TYPE_SET.match(s))]


SWAPPABLE = {"plant": "plants", "controller": "controllers", "noise": "noise",
             "disturbance": "disturbances", "backend": "backends"}  # --set SECTION=NAME
_SECTIONS = "|".join(SWAPPABLE)
_SWAP = re.compile(rf"^\s*({_SECTIONS})\s*=\s*([A-Za-z_][A-Za-z0-9_-]*)\s*$")
_TYPE_SET = re.compile(rf"^\s*({_SECTIONS})\.type\s*=\s*([A-Za-z_][A-Za-z0-9_-]*)\s*$")


def component_sets(text: str, sets) -> list:
    """``--set controller=lampc`` (also ``plant=``, ``noise=``, ``disturbance=``, ``backend=``):
    the whole section replaced by that component's preset for this plant, as Hydra's config
    groups do — the section of a shipped scenario with the same plant (any plant, for
    ``plant=``), else the component's ``example()``. Problems in the preset name the
    override, not the file the preset came from. Other overrides pass through unchanged."""
    import json

    import yaml

    swaps = [(i, m) for i, s in enumerate(sets) if isinstance(s, str) and (m := _SWAP.match(s))]
    if not swaps:
        return list(sets)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        return list(sets)  # the loader reports the file's own problem
    plant = ((data or {}).get("plant") or {}).get("type") if isinstance(data, dict) else None
    out = list(sets)
    for i, m in sorted(swaps, key=lambda im: im[1][1] != "plant"):  # a new plant first
        section, name = m[1], m[2]
        preset = _preset(section, name, plant, sets[i])
        if section == "plant":
            plant = name
        out[i] = (f"{section}={json.dumps(preset)}", sets[i].strip())
    return out


def _preset(section: str, name: str, plant: str | None, arg: str) -> dict:
    import difflib

    import yaml

    from rampc_cli.config.shipped import shipped
    from rampc_cli.registry import catalogue

    def refuse(why: str):
        return ScenarioError([Problem(SET_MARK + arg.strip(), 0, 0, "", why)])

    family = catalogue(SWAPPABLE[section])
    if name not in family:
        close = difflib.get_close_matches(name, list(family), n=3)
        hint = f"did you mean {', '.join(close)}? " if close else ""
        raise refuse(f"unknown {section} {name!r}; {hint}known: {', '.join(family)}")
    cls = family[name]
    if section == "controller" and plant in catalogue("plants"):
        from rampc_cli.config import capabilities

        gaps = capabilities.missing(cls, catalogue("plants")[plant].provides)
        lacking = {c for _, need in gaps if need for c in need} - set(getattr(cls, "waivers", {}))
        if lacking:
            raise refuse(f"{name} needs {capabilities.describe(frozenset(lacking))}; plant "
                         f"{plant!r} does not provide it")
    found = None
    for path in shipped().values():
        try:
            scn = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except (OSError, yaml.YAMLError):
            continue
        part = scn.get(section) if isinstance(scn, dict) else None
        same_plant = section == "plant" or (scn.get("plant") or {}).get("type") == plant
        if isinstance(part, dict) and part.get("type") == name and same_plant:
            found = part
            break
    if found is None and hasattr(cls, "example"):
        found = cls.example().model_dump(mode="json")
    if found is None:
        raise refuse(f"no preset of {section} {name!r} for plant {plant!r} (no shipped scenario "
                     f"pairs them); give the section's fields instead (rampc schema lists them)")
    return found


def read_scenario_text(path) -> str:
    """The text of a scenario file: a regular file (no FIFO, device or directory) of at most
    ``MAX_FILE_BYTES``, UTF-8; anything else raises :class:`ScenarioError`."""
    import os
    import stat

    def refuse(why: str):
        return ScenarioError([Problem(str(path), 1, 1, "", why)])

    if "\0" in str(path):
        raise refuse("the path contains a NUL byte (\\0)")
    try:  # O_NONBLOCK: opening a FIFO with no writer must not hang
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise refuse(f"cannot read the file: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO" if stat.S_ISFIFO(st.st_mode)
                    else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "not a file")
            raise refuse(f"not a regular file ({kind}); give a scenario .yaml file")
        data = f.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise refuse(f"the file is larger than {MAX_FILE_BYTES // 1000} kB; a scenario is a few kB of YAML")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise refuse(f"not UTF-8 text (byte {exc.start}: {exc.reason})") from None

class _Raise(BaseModel):
    """Carries cross-field messages through pydantic, so they are located like every other."""

    @model_validator(mode="after")
    def _raise(self, info: ValidationInfo):
        raise ValueError("\n".join(info.context["problems"]))


def _independent_problems(text: str, path: str, sets, found: list[Problem]) -> list[Problem]:
    """The cross-field problems a failed validation did not reach (pydantic runs
    :meth:`Scenario._cross_field` only when every field is valid): each component is
    validated on its own and the checks run on those that are valid, so field errors,
    cross-field and size problems come in one pass. Needs a valid plant (its n, m)."""
    quiet: list[Problem] = []
    try:
        data, root = load_yaml(text, path, quiet)
        for item in sets:
            assignment, label = item if isinstance(item, tuple) else (item, None)
            set_override(data, root, assignment, label)
    except ScenarioError:
        return []
    if not isinstance(data, dict):
        return []
    model = scenario_model()
    parts, fields = {}, model.model_fields
    for name in PARTS:
        if name not in data:
            parts[name] = fields[name].get_default(call_default_factory=True)
            continue
        try:
            parts[name] = TypeAdapter(fields[name].annotation).validate_python(data[name])
        except (ValidationError, ValueError, TypeError):
            parts[name] = None
    if parts["plant"] is None:
        return []
    try:
        duration = TypeAdapter(PositiveFloat).validate_python(data.get("duration"))
    except ValidationError:
        duration = None
    try:
        problems = cross_field_problems(parts, duration)
    except Exception:  # noqa: BLE001 - a component too broken to check across: its own errors say why
        return []
    if not problems:
        return []
    try:
        _Raise.model_validate({}, context={"problems": problems})
    except ValidationError as e:
        new = validation_problems(e, root, path, model=model)
    seen = {(p.field, p.message) for p in found}
    return [p for p in new if (p.field, p.message) not in seen]

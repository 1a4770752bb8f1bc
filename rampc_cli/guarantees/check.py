"""The check machinery: items with how they were obtained and their verdict, one verdict line
per scenario (``guaranteed`` or ``heuristic: …``), and the :class:`Theory` a controller
config declares (``theory`` class attribute: its check and its run-time monitors).

**Provenance decides the verdict.** Every item says how it was obtained (:data:`PROVENANCE`):
``analytic`` (closed form, or decided exactly from the configuration), ``certified`` (an
interval bound, :mod:`rampc_cli.solvers.certified`), ``given`` (a scenario's value that could
only be compared with a lower bound), ``sampled`` (a lower estimate) or ``not checked``. The
verdict is ``guaranteed`` only when every item outside ``run time`` (the lemmas the monitors
watch) is ``analytic`` or ``certified`` and holds; any other item makes it ``heuristic``,
naming the item and how it was obtained.

``check_scenario`` asks the scenario's controller config for its theory; nothing here knows
a controller by name. The result is a plain dict (recorded in every run's manifest under
``check``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field

SECTIONS = ("constants", "sets", "assumptions", "run time")
PROVENANCE = ("analytic", "certified", "given", "sampled", "not checked")  # how an item was obtained
PROVEN = ("analytic", "certified")  # the provenances a guarantee can rest on


@dataclass
class Item:
    """One row: ``section`` (constants | assumptions | sets | run time), a name with its
    equation, the value, how it was obtained, the verdict and whether it departs from the
    theory (``heuristic``)."""

    section: str
    name: str
    value: str
    source: str
    verdict: str
    heuristic: bool = False
    short: str = ""  # what departs, for the verdict line
    how: str = ""  # one of PROVENANCE ("": not yet stated)


@dataclass
class Check:
    controller: str
    theorem: str
    items: list[Item] = field(default_factory=list)

    def add(self, section, name, value, source, verdict, heuristic=False, short="", how="") -> None:
        if how and how not in PROVENANCE:
            raise ValueError(f"how={how!r}: one of {', '.join(PROVENANCE)}")
        self.items.append(Item(section, name, value, source, verdict, heuristic, short, how))

    @property
    def departures(self) -> list[str]:
        """What keeps the verdict from ``guaranteed``: failing or heuristic items, then items
        not checked, then items whose provenance is not a proof (module docstring)."""
        out, unchecked, weak = [], [], {}
        for i in self.items:
            if i.heuristic or i.verdict.startswith(("fails", "wrong")):
                out.append(i.short or f"{i.name} {i.verdict}")
            elif i.section == "run time":  # a lemma of the theorem, watched by a monitor
                continue
            elif i.verdict.startswith("not checked") or i.how == "not checked":
                unchecked.append(i.name)  # an assumption nobody checked backs nothing
            elif i.how not in PROVEN:
                weak.setdefault(i.how or "no provenance stated", []).append(i.name)
        out += [f"not checked: {'; '.join(unchecked)}"] if unchecked else []
        labels = {"sampled": "only sampled", "given": "given, not proven"}
        return out + [f"{labels.get(how, how)}: {'; '.join(names)}" for how, names in weak.items()]

    @property
    def verdict(self) -> str:
        d = self.departures
        return "guaranteed" if not d else "heuristic: " + "; ".join(d)

    @property
    def guaranteed(self) -> bool:
        return not self.departures

    def as_dict(self) -> dict:
        return {"controller": self.controller, "theorem": self.theorem,
                "items": [asdict(i) for i in self.items], "verdict": self.verdict,
                "guaranteed": self.guaranteed}


@dataclass(frozen=True)
class Theory:
    """What a controller family can promise: ``check(scn, plant) -> Check`` (``rampc check``,
    the manifest's ``check``) and ``monitors(scn, plant, controller) -> [monitor]`` (the
    run-time monitors of its lemmas, :mod:`rampc_cli.guarantees.monitors`)."""

    check: Callable
    monitors: Callable = lambda scn, plant, controller: []


def theory_of(cfg) -> Theory | None:
    """The theory a controller config declares (``None``: it declares none)."""
    return getattr(type(cfg), "theory", None)


def table(check: dict) -> list[str]:
    """The check (``Check.as_dict()``) as text lines."""
    lines = [f"check: {check['controller']} — {check['theorem']}"]
    section = None
    order = {s: i for i, s in enumerate(SECTIONS)}
    for it in sorted(check["items"], key=lambda i: order.get(i["section"], len(order))):
        if it["section"] != section:
            section = it["section"]
            lines.append(f"  {section}:")
        how = it.get("how") or "no provenance"
        src = it["source"] if it["source"].startswith(how) else f"{how}; {it['source']}" if it["source"] else how
        src = f" [{src}]"
        val = f" = {it['value']}" if it["value"] else ""
        lines.append(f"    {it['name']}{val}{src}" + (f": {it['verdict']}" if it["verdict"] else ""))
    lines.append(f"  verdict: {check['verdict']}")
    return lines


_RECORDS: dict[str, dict] = {}


def check_record(scn) -> dict:
    """``check_scenario(scn).as_dict()``, never raising (a check that cannot be made says
    why), computed once per plant + controller + disturbance in a process (sweeps)."""
    import json

    r = scn.resolved()
    key = json.dumps([r["plant"], r["controller"], r["disturbance"], r["noise"], r["duration"],
                      r.get("backend")], sort_keys=True)
    if key not in _RECORDS:
        try:
            _RECORDS[key] = check_scenario(scn).as_dict()
        except Exception as exc:  # noqa: BLE001 - the check is a report, never a reason to fail a run
            _RECORDS[key] = {"controller": scn.controller.type, "theorem": "", "items": [],
                             "verdict": f"heuristic: the check could not be made ({type(exc).__name__}: {exc})",
                             "guaranteed": False}
    return _RECORDS[key]


def check_scenario(scn) -> Check:
    """The check of a validated :class:`rampc_cli.scenario.Scenario`, from its controller's
    :class:`Theory`."""
    theory = theory_of(scn.controller)
    if theory is None:
        c = Check(scn.controller.type, "no theorem recorded for this controller")
        c.add("assumptions", "guarantee", "", "",
              "not checked (its config declares no theory: docs/adding-a-component.md)", True, how="not checked")
        computation_delay(scn, c)
        return c
    from rampc_cli.guarantees.mismatch import mismatch_item

    plant = scn.plant.build()
    c = theory.check(scn, plant)
    disturbance_entry(plant, c)
    mismatch_item(scn, c)
    computation_delay(scn, c)
    return c


def disturbance_entry(plant, c: Check) -> None:
    """A plant whose Δ enters through an n×p matrix ``E`` (``ẋ = f + E Δ``) says so: every
    bound of Δ in the check (θ, l_Δ, …) and every monitor is of the effective ``E Δ``."""
    import numpy as np

    E = getattr(plant, "disturbance_input", None)
    if E is None:
        return
    n, p = E.shape
    rows = "; ".join(", ".join(f"{v:g}" for v in r) for r in E)
    c.add("assumptions", "how Δ enters: ẋ = f(x, u) + E Δ, E = plant.disturbance_input",
          f"[{rows}] ({n}×{p})",
          f"the plant; ‖E‖₂ = {np.linalg.norm(E, 2):.4g}, ‖E‖∞ = {np.linalg.norm(E, np.inf):.4g}",
          f"Δ ∈ R^{p}; θ, l_Δ, b_Δ, … and the monitors are of the effective E Δ ∈ R^{n} "
          "(its bounds: Δ's times ‖E‖)", how="analytic")


def computation_delay(scn, c: Check) -> None:
    """A configured ``backend.compute_delay`` (rampc_cli.backends.delay): no theorem of the
    dissertation covers an input that acts after its sample time (each assumes the input
    computed from x(t_k) is applied on [t_k, t_k+1)), so the item is ``not covered`` and the
    verdict heuristic; ``delay_compensation: predict`` is named, and is a heuristic too (it
    predicts with the nominal model)."""
    delay = getattr(getattr(scn, "backend", None), "compute_delay", None)
    if delay is None or delay.type == "none":
        return
    value = {"fixed": lambda: f"τ = {delay.tau:g} s", "measured": lambda: f"{delay.scale:g} × solve time",
             "distribution": lambda: f"{delay.law}"}[delay.type]()
    comp = getattr(scn.controller, "delay_compensation", "none")
    how = (f"; compensated by predict (τ̂ = {scn.controller.delay_estimate if scn.controller.delay_estimate is not None else 'last solve time'}"
           f"{' s' if scn.controller.delay_estimate is not None else ''}, nominal model)" if comp == "predict" else "")
    c.add("assumptions", "computation delay (backend.compute_delay)", value,
          f"deadline {delay.deadline}",
          "not covered: the theorem applies u(t_k) from t_k; a delayed input is outside it" + how,
          heuristic=True, short="not covered: computation delay", how="analytic")

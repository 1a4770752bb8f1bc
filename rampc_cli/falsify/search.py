"""The search: CMA-ES (the ``cma`` package, Hansen's reference implementation) over the
candidates of :mod:`rampc_cli.falsify.space`, each candidate one run on the sweep's
executors (:class:`rampc_cli.sweep.executors.Executor`: warm local workers or Dask), scored
by :mod:`rampc_cli.falsify.objective`.

Generation by generation CMA-ES proposes ``popsize`` points in ``[0, 1]^d``; they run in
parallel; their objectives (smallest robustness, < 0: broken) are told back. The search ends
when the budget of runs is spent or after the first generation in which something broke.
Deterministic for a given ``seed`` (CMA-ES's own generator; every run is deterministic for
the scenario's seed, and the results are told in candidate order whatever order they finish
in). Every candidate is a run directory ``c0000/ …`` under the falsification folder.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rampc_cli.falsify.objective import score_run
from rampc_cli.falsify.space import assumption_class, decode

SIGMA0 = 0.3  # CMA-ES initial step in the unit cube
FLOOR = -1e6  # what CMA-ES is told for a run that failed (-inf is not a number it takes)


class FalsifyError(ValueError):
    """The search cannot start (nothing to search, a missing package): one line, exit 2."""


@dataclass
class FalsifyResult:
    path: Path
    broken: bool
    best: dict
    scenario_file: Path | None
    generations: list[dict] = field(default_factory=list)
    candidates: list[dict] = field(default_factory=list)
    cls: dict = field(default_factory=dict)
    wall_time: float = 0.0


def _folder(out, name: str) -> Path:
    base = Path(out) / name
    path, i = base, 1
    while path.exists():
        i += 1
        path = base.with_name(f"{base.name}-{i}")
    path.mkdir(parents=True)
    return path


def run_falsify(scenario_path: str, *, sets=(), budget: int = 200, executor: str = "local",
                workers: int | None = None, spec_text: str | None = None, seed: int = 0,
                out="runs", x0_radius: float = 0.1, duration: float | None = None,
                point_timeout: float | None = None, popsize: int | None = None,
                progress: Callable[[dict], None] | None = None,
                announce: Callable[[str], None] = lambda line: None,
                on_candidate: Callable[[dict], None] | None = None) -> FalsifyResult:
    """Search the scenario's assumption class with at most ``budget`` runs (see the module)."""
    try:
        import cma
    except ImportError:
        raise FalsifyError("rampc falsify needs the cma package: pip install 'rampc[falsify]'") from None
    from rampc_cli.falsify.report import write_report
    from rampc_cli.falsify.stl import Spec
    from rampc_cli.scenario import load_scenario
    from rampc_cli.sweep.executors import Executor

    scn = load_scenario(scenario_path, sets, None, duration)
    plant = scn.plant.build()
    cls = assumption_class(scn, plant, x0_radius)
    spec = Spec(spec_text, [*plant.state_names, *plant.input_names]) if spec_text else None
    d = cls.dimension
    if d == 0:
        raise FalsifyError(f"{scenario_path}: nothing to search: the class has no disturbance, no "
                           "noise and a fixed x0 (" + "; ".join(cls.describe()) + "); give --x0-radius > 0")
    folder = _folder(out, f"{scn.name}-falsify")
    announce(f"falsify: {scn.name}: {d} parameters, budget {budget} runs, {executor} executor; the class:")
    for line in cls.describe():
        announce(f"  {line}")
    opts = {"bounds": [0.0, 1.0], "seed": int(seed) % (2**31 - 1) + 1, "verbose": -9,
            "maxfevals": budget}
    if popsize:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy([0.5] * max(d, 2), SIGMA0, opts)  # cma needs 2 dimensions
    ex = Executor(executor, workers, None, point_timeout)
    t0 = time.perf_counter()
    candidates: list[dict] = []
    generations: list[dict] = []
    try:
        while len(candidates) < budget:
            zs = es.ask()
            take = min(len(zs), budget - len(candidates))
            batch = []
            for z in zs[:take]:
                idx = len(candidates) + len(batch)
                cand = decode(list(z)[:d], cls)
                run_dir = folder / f"c{idx:04d}"
                batch.append({"index": idx, "z": [float(v) for v in z[:d]],
                              "sets": cand.overrides(), "run_dir": str(run_dir)})
            tasks = [(c["index"], (str(scenario_path), [*sets, *c["sets"]], duration, c["run_dir"], "full"))
                     for c in batch]
            by_index = {c["index"]: c for c in batch}
            for key, res in ex.run(tasks):
                rec = by_index[key]
                rec["score"] = score_run(res, rec["run_dir"], plant, spec).as_dict()
                rec["wall_time_s"] = res.get("wall_time_s")
                if on_candidate:
                    on_candidate(rec)
            candidates += batch
            values = [c["score"]["objective"] for c in batch]
            if take == len(zs):
                es.tell(zs, [max(FLOOR, v) if math.isfinite(v) or v < 0 else -FLOOR for v in values])
            best_so_far = min(c["score"]["objective"] for c in candidates)
            gen = {"generation": len(generations), "evaluated": len(candidates),
                   "best": min(values), "best_so_far": best_so_far,
                   "worst_term": min(batch, key=lambda c: c["score"]["objective"])["score"]["worst"],
                   "broken": sum(bool(c["score"]["broken"]) for c in batch),
                   "elapsed_s": round(time.perf_counter() - t0, 3)}
            generations.append(gen)
            if progress:
                progress(gen)
            if gen["broken"]:
                break
    finally:
        ex.close()
    wall = time.perf_counter() - t0
    broken = [c for c in candidates if c["score"]["broken"]]
    best = min(broken or candidates, key=lambda c: c["score"]["objective"])
    result = FalsifyResult(folder, bool(broken), best, None, generations, candidates, cls.as_dict(), wall)
    write_report(result, scn, scenario_path, list(sets), seed, budget, executor, spec_text)
    return result

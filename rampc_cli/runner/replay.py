"""A recorded run replayed open-loop through another controller (``rampc replay``).

The measurements ``/plant/y`` of a run (a hardware run above all) are fed, at their recorded
instants, to the controller of the run's own resolved scenario with the user's overrides
(``--set controller=lampc``, ``--set controller.horizon=2``…). Nothing is simulated: the
new controller never acts on the plant, so what it computes is what it *would have applied*
to the measurements that the recorded controller produced. The replay is a run directory of
its own (``runs/<scenario>-replay/…``, manifest ``replay_of``) whose log holds, per recorded
step, ``/plant/y`` and ``/plant/u`` as recorded and ``/replay/u`` (with ``/replay/status``)
beside them; ``metrics.json`` compares the two inputs.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rampc_cli.record.mcap_sink import McapSink
from rampc_cli.record.rundir import RunDir, utc_now
from rampc_cli.record.salvage import read_log
from rampc_cli.record.sink import RunMeta, SignalInfo
from rampc_cli.scenario import load_scenario


@dataclass
class ReplayOutcome:
    run_dir: RunDir
    status: str  # completed | failed
    metrics: dict
    error: str | None
    note: str | None  # what a damaged source log lost (None: sound)


def input_difference(recorded: np.ndarray, replayed: np.ndarray, names: list[str]) -> dict:
    """``max``/``rms`` of ``u_replay − u_recorded`` per input and over all."""
    d = np.asarray(replayed, float) - np.asarray(recorded, float)
    out = {"steps_compared": int(len(d))}
    if len(d):
        out["u_difference.max"] = float(np.max(np.abs(d)))
        out["u_difference.rms"] = float(np.sqrt(np.mean(d * d)))
        for j, name in enumerate(names):
            out[f"u_difference.max.{name}"] = float(np.max(np.abs(d[:, j])))
    return out


def replay(source: Path, sets=(), out: Path = Path("runs"), argv=None) -> ReplayOutcome:
    """Replay the run in ``source`` through its scenario's controller with ``sets`` applied."""
    source = Path(source)
    log = read_log(source / "log.mcap", decode_all=True)
    scn = load_scenario(str(source / "scenario.yaml"), list(sets))
    plant = scn.plant.build()
    rd = RunDir.create(out, f"{scn.name}-replay")
    rd.write_scenario(scn.resolved())
    manifest = rd.start_manifest(f"{scn.name}-replay", str(source / "scenario.yaml"), argv or [],
                                 {"replay_of": str(source), "sets": list(sets)})
    names = list(plant.input_names)
    units = ",".join(plant.input_units)
    signals = {"/plant/y": {"y": SignalInfo([f"{n} measured" for n in plant.state_names],
                                            ",".join(plant.state_units), "recorded measurement y = x + ω")},
               "/plant/u": {"u": SignalInfo(names, units, "recorded applied input")},
               "/replay/u": {"u": SignalInfo(names, units, "input the replayed controller would have applied")}}
    sink = McapSink(rd.mcap)
    sink.open(RunMeta(rd.run_id, f"{scn.name}-replay", rd.path, scn.resolved(), manifest["versions"],
                      signals))
    recorded = {int(m["step"]): m["u"] for m in log.messages.get("/plant/u", [])}
    pairs, status, error, k = [], "completed", None, 0
    try:
        ctrl = scn.controller.build(plant)
        ctrl.reset(scn.seed)
        for t, msg in zip(log.times.get("/plant/y", []), log.messages.get("/plant/y", [])):
            k = int(msg.get("step", k))
            y = np.asarray(msg["y"], float)
            cmd = ctrl.step(t, y)
            u = np.asarray(cmd.u, float).reshape(-1)
            sink.write("/plant/y", t, k, {"y": y.tolist()})
            st = cmd.info.get("/controller/status") or {}
            sink.write("/replay/u", t, k, {"u": u.tolist()})
            sink.write("/replay/status", t, k, {"path": str(st.get("path", "")),
                                                  "success": bool(st.get("success", True))})
            if k in recorded:
                sink.write("/plant/u", t, k, {"u": list(recorded[k])})
                pairs.append((recorded[k], u))
    except Exception as exc:  # noqa: BLE001 - a controller that fails on the record: logged, reported
        status, error = "failed", f"{type(exc).__name__}: {exc}"
        (rd.path / "error.txt").write_text(traceback.format_exc())
        sink.write("/controller/event", 0.0, k, {"level": "error", "message": error})
    finally:
        sink.close()
    rec = np.array([p[0] for p in pairs], float).reshape(len(pairs), -1)
    rep = np.array([p[1] for p in pairs], float).reshape(len(pairs), -1)
    metrics = input_difference(rec, rep, names)
    rd.write_json(rd.metrics_path, metrics)
    manifest.update(status=status, ending=status, error=error, ended=utc_now(), steps=len(pairs),
                    source_note=log.note)
    rd.write_json(rd.manifest_path, manifest)
    return ReplayOutcome(rd, status, metrics, error, log.note)

"""How a run ended: its status and ending, the backend's close (or abort) and a hardware
backend's exit report."""

from __future__ import annotations

from rampc_cli.interfaces import SafeStopBackend

ENDINGS = ("completed", "stop_rule", "interrupted", "failed", "aborted_safe")


def run_ending(scn, error, stop, t_reached: float, hw: dict | None):
    """``(status, ending)``. ``ending`` is one of :data:`ENDINGS`; ``status`` is the same
    except that a run ended by the plant's stop rule has status ``completed`` (it finished
    its experiment). A hardware fault (``hw["fault"]``, from the backend's exit report)
    ends ``aborted_safe`` when every servo confirmed the safe stop, else ``failed``."""
    fault = (hw or {}).get("fault")
    if fault:
        status = "aborted_safe" if hw.get("safe") else "failed"
    elif error:
        status = "failed"
    elif stop.signal:
        status = "interrupted"
    else:
        status = "completed"
    ending = "stop_rule" if status == "completed" and t_reached < scn.duration - 1e-9 else status
    return status, ending


def close_backend(backend, failed: bool) -> dict | None:
    """Close the backend (``abort()`` after a failure, when it declares one,
    :class:`~rampc_cli.interfaces.SafeStopBackend`: a hardware backend then makes the arm
    safe without moving it). Returns its exit report, if it gives one."""
    abort = failed and isinstance(backend, SafeStopBackend)
    report = backend.abort() if abort else backend.close()
    return report if isinstance(report, dict) else None


def record_hardware_exit(sink, hw: dict, t: float, k: int, error: str | None) -> str | None:
    """Log a hardware backend's exit report: ``/hardware/safe_stop`` (per servo: torque,
    hardware error, result), ``/hardware/fault`` and a ``/controller/event``; return the
    run's error (the fault, when it happened at the exit)."""
    servos = hw.get("servos") or {}
    ids = sorted(servos)

    def per_servo(key, missing=None):
        return [missing if servos[i][key] is None else servos[i][key] for i in ids]

    sink.write("/hardware/safe_stop", t, k, {
        "ids": ids, "torque": per_servo("torque", -1), "hw_error": per_servo("hw_error", -1),
        "result": per_servo("result"), "safe": bool(hw.get("safe")), "message": hw.get("exit") or ""})
    fault = hw.get("fault")
    if fault:
        sink.write("/hardware/fault", t, k, {"message": fault})
        if error is None:
            error = f"HardwareError: {fault}; safe stop: {hw.get('exit')}"
            sink.write("/controller/event", t, k, {"level": "error", "message": error})
    level = "info" if hw.get("safe") else "error"
    sink.write("/controller/event", t, k, {"level": level, "message": f"arm: {hw.get('exit')}"})
    return error

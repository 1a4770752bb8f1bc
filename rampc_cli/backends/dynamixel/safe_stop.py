"""Every exit of the ``dynamixel`` backend: the safe stop after a fault, the torque-off
attempt confirmed (or not) per servo, the move back to rest, and the signals routed so that
``close`` runs.

:class:`SafeStop` is owned by the backend and acts on its :class:`~.bus.Bus`. The outcome is
:attr:`SafeStop.report` (``DynamixelBackend.close`` returns it): ``fault`` (the hardware
fault that stopped the run or its exit, or ``None``), ``exit`` (one honest sentence),
``safe`` (every servo confirmed in the state asked for: torque off, or holding), ``servos``
({ID: {torque, hw_error, result}}: what each servo answered when asked after the stop;
``torque`` is ``None`` when it did not answer).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import NoReturn

from rampc_cli.backends.dynamixel.arming import HardwareError
from rampc_cli.backends.dynamixel.bus import ids_text
from rampc_cli.dxl import xl430 as xl
from rampc_cli.dxl.protocol import describe_hw_error

# Reading Torque Enable .. Hardware Error Status (64..70) at once: no other read of the
# backend has this length, so a late reply to an earlier read is never taken for it.
_BLOCK = xl.HW_ERROR.addr + 1 - xl.TORQUE.addr
PATIENCE = 0.6  # s: the last confirmation read of a servo waits this long (a late reply)


class SafeStop:
    """The safe stop of one ``dynamixel`` backend (``cfg``: its config; ``ids``: every
    servo; ``last_ticks()``: the last measured positions, {ID: ticks}, held by ``hold``).

    ``bus`` is set once the port is open (:meth:`attach`); ``touched`` from the first write
    that moves or holds the arm (from then on every exit makes the arm safe); ``fault`` is
    the hardware fault that stopped the run (or its exit); ``done``: the safe stop has run;
    ``aborting``: the run failed (the exit makes safe as ``on_fault`` says, never moves)."""

    def __init__(self, cfg, ids, last_ticks: Callable[[], dict[int, int]]):
        self.cfg, self.ids, self.last_ticks = cfg, list(ids), last_ticks
        self.bus = None
        self.touched = False
        self.fault: str | None = None
        self.done = False
        self.aborting = False
        self._exiting = False  # the exit's safe stop has begun
        self._restore_signals: dict = {}
        self.report: dict = {"fault": None, "exit": None, "safe": None, "servos": {},
                             "watchdog_ms": cfg.watchdog_ms, "no_watchdog": False}

    def attach(self, bus) -> None:
        """The bus the stop acts on (the port is open)."""
        self.bus = bus

    def fail(self, reason: str) -> NoReturn:
        """A hardware fault: make the arm safe as ``on_fault`` says (once), then raise."""
        if self.fault is None:
            self.fault = reason
        if self.done:  # an inner fail already stopped the arm: its text carries the stop
            raise HardwareError(reason)
        stop = self.make_safe(self.cfg.on_fault)
        self.done = True
        self.report["exit"] = stop
        raise HardwareError(f"{reason}; safe stop: {stop}")

    def _servo_state(self, i: int) -> tuple[int | None, int | None]:
        """(Torque Enable, Hardware Error Status) of servo ``i``, or (None, None) without a
        valid reply after retries and one patient read."""
        for patience in (None, None, PATIENCE):
            data, comm, _ = self.bus.read_raw_once(i, xl.TORQUE.addr, _BLOCK, patience)
            if data is not None:
                return data[0], data[-1]
        return None, None

    def make_safe(self, mode: str) -> str:
        """Torque off, or hold the last measured position; then ask every servo what it is
        doing. Records :attr:`report` ``servos``/``safe``/``exit`` and returns the sentence."""
        bus = self.bus
        if bus is None or not self.touched:
            self.report.update(safe=True, servos={}, stop_mode="none")
            return "torque was never enabled"
        servos: dict[int, dict] = {}
        try:
            bus.unlock()
            if self.cfg.watchdog_ms:
                bus.broadcast(xl.WATCHDOG.addr, 1, 0)
            ticks = self.last_ticks()
            if mode == "hold" and ticks:
                bus.send_goals(ticks)
            else:
                for _ in range(2):
                    bus.broadcast(xl.TORQUE.addr, 1, 0)
            for i in self.ids:
                torque, hw = self._servo_state(i)
                if torque == 1 and mode != "hold":  # it missed the broadcast: once more, unicast
                    bus.torque_off(i)
                    torque, hw = self._servo_state(i)
                if torque is None:
                    result = "no reply: torque state unknown"
                elif torque == 0:
                    result = "torque off"
                elif mode == "hold":
                    result = "holding"
                else:
                    result = "still torque on"
                servos[i] = {"torque": torque, "hw_error": hw, "result": result}
        except Exception as exc:  # noqa: BLE001 - report, the caller is already failing
            for i in self.ids:
                servos.setdefault(i, {"torque": None, "hw_error": None,
                                      "result": f"not asked ({type(exc).__name__}: {exc})"})
        ok = {i for i, s in servos.items() if s["torque"] == 0 or (mode == "hold" and s["torque"] == 1)}
        self.report.update(safe=len(ok) == len(self.ids), servos=servos, stop_mode=mode)
        return _stop_text(mode, servos)

    def _go_to_rest(self, move_to_rest: Callable[[Callable[[], bool]], float]) -> str:
        """on_exit = rest: ``move_to_rest(abort)`` takes the arm to the sleep pose (Ctrl-C or
        SIGTERM aborts it; it returns the seconds it took), then torque off. A move that
        fails is a fault of the run (:attr:`fault`)."""
        aborted = []
        restore = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                restore[sig] = signal.signal(sig, lambda s, f: aborted.append(s))
        try:
            if self.cfg.watchdog_ms:
                self.bus.broadcast(xl.WATCHDOG.addr, 1, 0)  # the move may outlast a quiet controller
            took = move_to_rest(lambda: bool(aborted))
            text = f"moved to the sleep pose in {took:.2f} s; "
        except Exception as exc:  # noqa: BLE001 - whatever happened, torque goes off now
            if aborted:
                text = f"return to the sleep pose aborted by {signal.Signals(aborted[0]).name}; "
            else:
                self.fault = f"moving back to the sleep pose failed: {self.fault or exc}"
                if self.done:  # the fault's own safe stop ran (on_fault)
                    return self.report["exit"]
                text = f"going to rest failed ({exc}); "
        finally:
            for sig, handler in restore.items():
                signal.signal(sig, handler)
        return text + self.make_safe("torque_off")

    def route_signals(self) -> None:
        """SIGHUP → the SIGTERM handler (the runner's stop flag); when nobody handles
        SIGTERM (backend used outside the runner), SIGTERM/SIGHUP raise KeyboardInterrupt so
        that ``finally``/``atexit`` run ``close``. :meth:`restore_signals` undoes it."""
        if threading.current_thread() is not threading.main_thread():
            return

        def to_interrupt(signum, frame):
            raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

        term = signal.getsignal(signal.SIGTERM)
        for sig in (signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(sig) in (signal.SIG_DFL, None):
                handler = term if (sig == signal.SIGHUP and callable(term)) else to_interrupt
                self._restore_signals[sig] = signal.signal(sig, handler)

    def restore_signals(self) -> None:
        for sig, handler in self._restore_signals.items():
            try:
                signal.signal(sig, handler)
            except (ValueError, TypeError):
                pass
        self._restore_signals = {}

    def at_exit(self, move_to_rest: Callable[[Callable[[], bool]], float]) -> None:
        """The exit's safe stop (``close``): ``on_exit`` (``rest``: by ``move_to_rest``, as
        :meth:`_go_to_rest`), or ``on_fault`` after a failure."""
        if self.bus is None or not self.touched:
            self.report.update(exit="torque was never enabled (nothing moved)", safe=True)
            return
        if self.done or self._exiting:
            return
        self._exiting = True
        if self.aborting or self.fault:
            self.report["exit"] = self.make_safe(self.cfg.on_fault)
        elif self.cfg.on_exit == "rest":
            self.report["exit"] = self._go_to_rest(move_to_rest)
        else:
            self.report["exit"] = self.make_safe(self.cfg.on_exit)
        self.done = True
        if not self.report.get("safe") and self.fault is None:
            self.fault = "the safe stop at the end of the run was not confirmed by every servo"


def _stop_text(mode: str, servos: dict) -> str:
    """One sentence of what each servo answered after the stop."""
    groups: dict[str, list[int]] = {}
    for i, s in servos.items():
        groups.setdefault(s["result"], []).append(i)
    parts = []
    for result, ids in groups.items():
        who = f"ID(s) {ids_text(ids)}"
        if result == "torque off":
            parts.append(f"torque off confirmed on {who}")
        elif result.startswith("no reply"):
            parts.append(f"{who}: no reply to the torque check (off the bus, or its replies are "
                         "lost or late), so its torque state is unknown — check the arm")
        elif result == "holding":
            parts.append(f"{who} holding the last measured position (torque on, confirmed)")
        else:
            parts.append(f"{who}: {result}")
    text = "; ".join(parts) if parts else "no servo asked"
    errors = [f"ID {i} reports {describe_hw_error(s['hw_error'])}"
              for i, s in servos.items() if s["hw_error"]]
    if errors:
        text += f" ({'; '.join(errors)})"
    return ("hold: " if mode == "hold" else "") + text

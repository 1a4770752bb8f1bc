"""Every exit of the ``dynamixel`` backend: the safe stop after a fault, the torque-off
attempt confirmed (or not) per servo, the move back to rest, and the signals routed so that
``close`` runs.

The outcome is :attr:`DynamixelBackend.report <rampc_cli.backends.dynamixel.backend.DynamixelBackend>`
(returned by ``close``): ``fault`` (the hardware fault that stopped the run or its exit, or
``None``), ``exit`` (one honest sentence), ``safe`` (every servo confirmed in the state
asked for: torque off, or holding), ``servos`` ({ID: {torque, hw_error, result}}: what each
servo answered when asked after the stop; ``torque`` is ``None`` when it did not answer).
"""

from __future__ import annotations

import signal
import threading

from rampc_cli.backends.dynamixel.arming import HardwareError
from rampc_cli.dxl import xl430 as xl
from rampc_cli.dxl.protocol import describe_hw_error

# Reading Torque Enable .. Hardware Error Status (64..70) at once: no other read of the
# backend has this length, so a late reply to an earlier read is never taken for it.
_BLOCK = xl.HW_ERROR.addr + 1 - xl.TORQUE.addr
PATIENCE = 0.6  # s: the last confirmation read of a servo waits this long (a late reply)


class SafeStop:
    """Mixin of :class:`~rampc_cli.backends.dynamixel.backend.DynamixelBackend`."""

    def _fail(self, reason: str):
        """A hardware fault: make the arm safe as ``on_fault`` says (once), then raise."""
        if self.fault is None:
            self.fault = reason
        if self._safe_done:  # an inner _fail already stopped the arm: its text carries the stop
            raise HardwareError(reason)
        stop = self._make_safe(self.cfg.on_fault)
        self._safe_done = True
        self.report["exit"] = stop
        raise HardwareError(f"{reason}; safe stop: {stop}")

    def _servo_state(self, i: int) -> tuple[int | None, int | None]:
        """(Torque Enable, Hardware Error Status) of servo ``i``, or (None, None) without a
        valid reply after retries and one patient read."""
        for patience in (None, None, PATIENCE):
            data, comm, _ = self._read_raw_once(i, xl.TORQUE.addr, _BLOCK, patience)
            if data is not None:
                return data[0], data[-1]
        return None, None

    def _make_safe(self, mode: str) -> str:
        """Torque off, or hold the last measured position; then ask every servo what it is
        doing. Records :attr:`report` ``servos``/``safe``/``exit`` and returns the sentence."""
        if self.port is None or not self._touched:
            self.report.update(safe=True, servos={}, stop_mode="none")
            return "torque was never enabled"
        sdk = self.sdk
        servos: dict[int, dict] = {}
        try:
            self.port.is_using = False
            if self.cfg.watchdog_ms:
                self._broadcast(xl.WATCHDOG.addr, 1, 0)
            if mode == "hold" and self.ticks:
                g = sdk.GroupSyncWrite(self.port, self.ph, xl.GOAL_POS.addr, 4)
                for i, t in self.ticks.items():
                    g.addParam(i, list(int(t).to_bytes(4, "little", signed=True)))
                self.port.is_using = False
                g.txPacket()
            else:
                for _ in range(2):
                    self._broadcast(xl.TORQUE.addr, 1, 0)
            for i in self.all_ids:
                torque, hw = self._servo_state(i)
                if torque == 1 and mode != "hold":  # it missed the broadcast: once more, unicast
                    self.port.is_using = False
                    self.ph.write1ByteTxRx(self.port, i, xl.TORQUE.addr, 0)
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
            for i in self.all_ids:
                servos.setdefault(i, {"torque": None, "hw_error": None,
                                      "result": f"not asked ({type(exc).__name__}: {exc})"})
        ok = {i for i, s in servos.items() if s["torque"] == 0 or (mode == "hold" and s["torque"] == 1)}
        self.report.update(safe=len(ok) == len(self.all_ids), servos=servos, stop_mode=mode)
        return self._stop_text(mode, servos)

    def _stop_text(self, mode: str, servos: dict) -> str:
        groups: dict[str, list[int]] = {}
        for i, s in servos.items():
            groups.setdefault(s["result"], []).append(i)
        parts = []
        for result, ids in groups.items():
            who = f"ID(s) {self._ids_text(ids)}"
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

    def _go_to_rest(self) -> str:
        """on_exit = rest: back to the sleep pose (Ctrl-C or SIGTERM aborts it), then torque
        off. A move that fails is a fault of the run (:attr:`fault`)."""
        from rampc_cli.plants.pincherx.kinematics import SLEEP_POSE

        aborted = []
        restore = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                restore[sig] = signal.signal(sig, lambda s, f: aborted.append(s))
        try:
            if self.cfg.watchdog_ms:
                self._broadcast(xl.WATCHDOG.addr, 1, 0)  # the move may outlast a quiet controller
            n, _, took = self._stream_to(SLEEP_POSE, "the sleep pose", abort=lambda: bool(aborted))
            text = f"moved to the sleep pose in {took:.2f} s; "
        except Exception as exc:  # noqa: BLE001 - whatever happened, torque goes off now
            if aborted:
                text = f"return to the sleep pose aborted by {signal.Signals(aborted[0]).name}; "
            else:
                self.fault = f"moving back to the sleep pose failed: {self.fault or exc}"
                if self._safe_done:  # the fault's own safe stop ran (on_fault)
                    return self.report["exit"]
                text = f"going to rest failed ({exc}); "
        finally:
            for sig, handler in restore.items():
                signal.signal(sig, handler)
        return text + self._make_safe("torque_off")

    def _route_signals(self) -> None:
        """SIGHUP → the SIGTERM handler (the runner's stop flag); when nobody handles
        SIGTERM (backend used outside the runner), SIGTERM/SIGHUP raise KeyboardInterrupt so
        that ``finally``/``atexit`` run ``close``."""
        if threading.current_thread() is not threading.main_thread():
            return

        def to_interrupt(signum, frame):
            raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

        term = signal.getsignal(signal.SIGTERM)
        for sig in (signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(sig) in (signal.SIG_DFL, None):
                handler = term if (sig == signal.SIGHUP and callable(term)) else to_interrupt
                self._restore_signals[sig] = signal.signal(sig, handler)

    def abort(self) -> dict:
        """The run failed (any reason): make the arm safe as ``on_fault`` says — it is never
        moved after a failure — and close. Returns :attr:`report`."""
        self._aborting = True
        return self.close()

    def _exit_safe(self) -> None:
        """The exit's safe stop (``close``): ``on_exit``, or ``on_fault`` after a failure."""
        if self.port is None or not self._touched:
            self.report.update(exit="torque was never enabled (nothing moved)", safe=True)
            return
        if self._safe_done or self._exiting:
            return
        self._exiting = True
        if self._aborting or self.fault:
            self.report["exit"] = self._make_safe(self.cfg.on_fault)
        elif self.cfg.on_exit == "rest":
            self.report["exit"] = self._go_to_rest()
        else:
            self.report["exit"] = self._make_safe(self.cfg.on_exit)
        self._safe_done = True
        if not self.report.get("safe") and self.fault is None:
            self.fault = "the safe stop at the end of the run was not confirmed by every servo"

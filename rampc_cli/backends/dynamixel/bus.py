"""The servo bus of the ``dynamixel`` backend through the DYNAMIXEL SDK (:class:`Bus`): checked
unicast reads and writes with retries, ONE sync read / ONE sync write per cycle, broadcasts,
and the registers read to explain a fault (torque, hardware error, Bus Watchdog)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NoReturn

from rampc_cli.backends.dynamixel.arming import HardwareError
from rampc_cli.dxl import xl430 as xl
from rampc_cli.dxl.protocol import describe_hw_error, status_fits


def ids_text(ids) -> str:
    """``1,2,3`` (``none`` for no ID)."""
    return ",".join(str(i) for i in ids) or "none"


class Bus:
    """One open bus of servos ``ids`` (Protocol 2.0): the SDK's ``sdk`` module, its
    ``port`` (PortHandler) and ``ph`` (PacketHandler), ``retries`` per failed transfer.

    What the bus cannot recover from (retries spent, a hardware alert, a servo back with
    torque off) goes to ``on_fault(reason)``, which must raise (the backend's safe stop,
    then :class:`HardwareError`); a recovered one (a sync read that succeeded on a retry)
    to ``warn(message)``. ``retry_count`` counts the sync transfers retried, ``last_read``
    is ``(start, end)`` (``perf_counter``) of the last sync read that succeeded.
    """

    def __init__(self, sdk, port, ph, ids, retries: int, on_fault: Callable[[str], NoReturn],
                 warn: Callable[[str], None]):
        self.sdk, self.port, self.ph = sdk, port, ph
        self.ids, self.retries = list(ids), retries
        self.on_fault, self.warn = on_fault, warn
        self.retry_count = 0
        self.last_read = (0.0, 0.0)
        self._sync_read = self._make_group_read()  # no I/O: the packets are built here
        self._sync_write = sdk.GroupSyncWrite(port, ph, xl.GOAL_POS.addr, 4)

    @classmethod
    def open(cls, sdk, port_name: str, baud_rate: int, ids, retries: int, on_fault, warn) -> Bus:
        """Open ``port_name`` at ``baud_rate``; :class:`HardwareError` (one line) when it cannot."""
        port = sdk.PortHandler(port_name)
        try:
            opened = port.openPort()
        except Exception as exc:  # noqa: BLE001 - pyserial raises SerialException / OSError
            hint = " (add your user to the 'dialout' group)" if "ermission" in str(exc) else ""
            raise HardwareError(f"cannot open {port_name}: {exc}{hint}") from None
        if not opened or not port.setBaudRate(baud_rate):
            try:
                port.closePort()
            except Exception:  # noqa: BLE001 - a port that never opened: nothing to release
                pass
            raise HardwareError(f"cannot open {port_name} at {baud_rate} bit/s")
        return cls(sdk, port, sdk.PacketHandler(2.0), ids, retries, on_fault, warn)

    def close(self) -> None:
        """Release the port (a dead port is ignored: closing must not mask the cause)."""
        try:
            self.port.is_using = False
            self.port.closePort()
        except Exception:  # noqa: BLE001
            pass

    def unlock(self) -> None:
        """Clear the SDK's busy flag (a transfer cut short leaves it set)."""
        self.port.is_using = False

    def _sdk_err(self, comm, err=0) -> str:
        parts = []
        if comm != self.sdk.COMM_SUCCESS:
            parts.append(self.ph.getTxRxResult(comm))
        if err:
            parts.append(self.ph.getRxPacketError(err))
        return " ".join(parts)

    # --- unicast -----------------------------------------------------------------------
    def ping(self, dxl_id):
        """``(model number, comm, err)`` of one PING."""
        return self.ph.ping(self.port, dxl_id)

    def broadcast_ping(self):
        """``({ID: [model, firmware]}, comm)`` of a broadcast PING (~0.8 s)."""
        return self.ph.broadcastPing(self.port)

    def read_once(self, dxl_id, addr, size, patience: float | None = None):
        """One unicast READ whose status packet is checked to carry ``size`` bytes.

        The SDK returns the first status packet with the right ID: after a timeout, a late
        status of an earlier sync read (4 bytes of position) can arrive in its place, and
        ``read1ByteTxRx`` would return its first byte as the value. The length check
        rejects it. Returns ``(value or None, comm, err)``; see :meth:`read_raw_once`."""
        data, comm, err = self.read_raw_once(dxl_id, addr, size, patience)
        if data is None:
            return None, comm, err
        return int.from_bytes(data, "little", signed=(size == 4)), comm, err

    def read_raw_once(self, dxl_id, addr, size, patience: float | None = None):
        """One READ; ``(bytes or None, comm, err)``. With ``patience`` (s) the input is
        flushed first and the reply awaited that long, skipping status packets of other IDs
        or lengths (a servo that answers late is still heard)."""
        sdk = self.sdk
        tx = [0] * 14
        tx[4], tx[5], tx[6], tx[7] = dxl_id, 7, 0, sdk.INST_READ
        tx[8], tx[9], tx[10], tx[11] = addr & 0xFF, addr >> 8, size & 0xFF, size >> 8
        self.port.is_using = False
        if patience is None:
            rx, comm, err = self.ph.txRxPacket(self.port, tx)
            if comm == sdk.COMM_SUCCESS and (rx[5] | (rx[6] << 8)) != size + 4:  # LEN = INST+ERR+data+CRC
                time.sleep(0.005)  # let the rest of a stale burst arrive: the next send flushes it
                return None, sdk.COMM_RX_CORRUPT, 0
        else:
            self.port.clearPort()
            comm, rx, err = self.ph.txPacket(self.port, tx), None, 0
            t_end = time.perf_counter() + patience
            while comm == sdk.COMM_SUCCESS:
                self.port.setPacketTimeoutMillis(max(1.0, 1e3 * (t_end - time.perf_counter())))
                rx, comm = self.ph.rxPacket(self.port, False)
                if comm == sdk.COMM_SUCCESS and rx[4] == dxl_id and (rx[5] | (rx[6] << 8)) == size + 4:
                    break
                if comm == sdk.COMM_SUCCESS and time.perf_counter() > t_end:
                    comm = sdk.COMM_RX_TIMEOUT
                elif comm != sdk.COMM_SUCCESS and time.perf_counter() < t_end:
                    comm = sdk.COMM_SUCCESS  # a partial or corrupt packet: keep listening
                    self.port.clearPort()
            self.port.is_using = False
        if comm != sdk.COMM_SUCCESS:
            return None, comm, err
        return bytes(rx[9:9 + size]), comm, rx[8]

    def read(self, dxl_id, addr, size):
        """Unicast read with retries; returns ``(value, err)`` (4-byte values signed) or raises."""
        last = ""
        for _ in range(self.retries + 1):
            value, comm, err = self.read_once(dxl_id, addr, size)
            if comm == self.sdk.COMM_SUCCESS and not (err & 0x7F):
                return value, err
            last = self._sdk_err(comm, err)
        raise HardwareError(f"servo {dxl_id}: reading address {addr} failed after "
                            f"{self.retries + 1} tries: {last}")

    def write(self, dxl_id, addr, size, value):
        """Unicast write, confirmed by its status packet, retried on a transfer failure; raises."""
        fn = {1: self.ph.write1ByteTxRx, 2: self.ph.write2ByteTxRx, 4: self.ph.write4ByteTxRx}[size]
        last = ""
        for _ in range(self.retries + 1):
            comm, err = fn(self.port, dxl_id, addr, int(value) & ((1 << (8 * size)) - 1))
            if comm == self.sdk.COMM_SUCCESS and not (err & 0x7F):
                return err
            last = self._sdk_err(comm, err)
            if comm == self.sdk.COMM_SUCCESS:  # the servo refused: retrying will not help
                break
        raise HardwareError(f"servo {dxl_id}: writing {value} to address {addr} failed: {last}")

    def torque_off(self, dxl_id) -> None:
        """One unchecked unicast Torque Enable = 0 (the safe stop's second try)."""
        self.port.is_using = False
        self.ph.write1ByteTxRx(self.port, dxl_id, xl.TORQUE.addr, 0)

    # --- one cycle: ONE sync read, ONE sync write ----------------------------------------
    def _make_group_read(self):
        sdk = self.sdk

        class SyncReadWithErrors(sdk.GroupSyncRead):
            """GroupSyncRead that keeps each status packet's ERR byte (hardware alerts)."""

            def rxPacket(self):
                self.last_result = False
                self.errors, self.failed_id = {}, None
                result = sdk.COMM_RX_FAIL
                for dxl_id in self.data_dict:
                    data, result, err = self.ph.readRx(self.port, dxl_id, self.data_length)
                    if result == sdk.COMM_SUCCESS and not status_fits(data, self.data_length):
                        result = sdk.COMM_RX_CORRUPT  # a late status of another instruction
                    self.errors[dxl_id] = err
                    if result != sdk.COMM_SUCCESS:
                        self.failed_id = dxl_id
                        return result
                    self.data_dict[dxl_id] = data
                self.last_result = True
                return result

        group = SyncReadWithErrors(self.port, self.ph, xl.PRESENT_POS.addr, 4)
        for i in self.ids:
            group.addParam(i)
        return group

    def read_positions(self, recheck_torque: bool) -> dict[int, int]:
        """ONE sync read of Present Position (retried); {ID: ticks}. ``recheck_torque``: a
        servo that missed replies is asked whether it came back with torque off."""
        sdk, g = self.sdk, self._sync_read
        last, failed_ids = "", set()
        for attempt in range(self.retries + 1):
            if attempt:
                self.retry_count += 1
                time.sleep(0.002)  # let a late or partial status packet arrive, then drop it
                self.port.is_using = False
                self.port.clearPort()
            t_start = time.perf_counter()
            comm = g.txRxPacket()
            if comm == sdk.COMM_SUCCESS:
                self.last_read = (t_start, time.perf_counter())
                alerts = [i for i, e in g.errors.items() if e & 0x80]
                if alerts:
                    self._hardware_alert(alerts)
                out = {}
                for i in self.ids:
                    v = g.getData(i, xl.PRESENT_POS.addr, 4)
                    out[i] = v - (1 << 32) if v >= 1 << 31 else v
                if attempt:
                    self.warn(f"sync read succeeded on retry {attempt} (after: {last})")
                    if recheck_torque and failed_ids:
                        self.check_torque(sorted(failed_ids))
                return out
            if getattr(g, "failed_id", None) is not None:
                failed_ids.add(g.failed_id)
            who = f" (servo {g.failed_id})" if getattr(g, "failed_id", None) is not None else ""
            last = f"{self.ph.getTxRxResult(comm)}{who}"
        self.on_fault(f"sync read of present positions failed {self.retries + 1} times: {last}")

    def write_goals(self, goals: dict[int, int]) -> None:
        """ONE sync write of Goal Position (no reply; retried only on a transmit failure)."""
        sdk, g = self.sdk, self._sync_write
        g.clearParam()
        for i, ticks in goals.items():
            g.addParam(i, list(int(ticks).to_bytes(4, "little", signed=True)))
        last = ""
        for attempt in range(self.retries + 1):
            if attempt:
                self.retry_count += 1
                self.port.is_using = False
            comm = g.txPacket()
            if comm == sdk.COMM_SUCCESS:
                return
            last = self.ph.getTxRxResult(comm)
        self.on_fault(f"sync write of goal positions failed {self.retries + 1} times: {last}")

    def send_goals(self, goals: dict[int, int]) -> None:
        """One sync write of Goal Position, unchecked and not retried (the safe stop's hold)."""
        g = self.sdk.GroupSyncWrite(self.port, self.ph, xl.GOAL_POS.addr, 4)
        for i, t in goals.items():
            g.addParam(i, list(int(t).to_bytes(4, "little", signed=True)))
        self.port.is_using = False
        g.txPacket()

    def broadcast(self, addr, size, value, ids=None) -> None:
        """A sync write of one value to several servos (no reply: reaches every live one)."""
        g = self.sdk.GroupSyncWrite(self.port, self.ph, addr, size)
        for i in ids or self.ids:
            g.addParam(i, list((int(value) & ((1 << (8 * size)) - 1)).to_bytes(size, "little")))
        self.port.is_using = False
        g.txPacket()

    # --- explaining a fault ------------------------------------------------------------
    def _hardware_alert(self, ids) -> None:
        details = []
        for i in ids:
            try:
                bits, _ = self.read(i, xl.HW_ERROR.addr, 1)
                details.append(f"servo {i}: {describe_hw_error(bits)} (Hardware Error Status 0x{bits:02X})")
            except HardwareError:
                details.append(f"servo {i}: alert bit set, Hardware Error Status unreadable")
        self.on_fault("hardware error: " + "; ".join(details)
                      + " — the servo has shut its torque off; power-cycle or REBOOT it after fixing the cause")

    def diagnose(self, ids, watchdog_ms) -> str:
        """Why servos ``ids`` might not follow: torque, hardware error and watchdog registers."""
        found = []
        for i in ids:
            regs = {}
            for name, addr in (("torque", xl.TORQUE.addr), ("hw", xl.HW_ERROR.addr), ("wd", xl.WATCHDOG.addr)):
                value, comm, _ = self.read_once(i, addr, 1)
                regs[name] = value if comm == self.sdk.COMM_SUCCESS else None
            if regs["torque"] is None:
                found.append(f"ID {i} does not answer")
            elif regs["wd"] == xl.WATCHDOG_ERROR:
                found.append(f"ID {i}: Bus Watchdog tripped (the host was silent longer than "
                             f"watchdog_ms = {watchdog_ms}; it holds and refuses goals)")
            elif regs["hw"]:
                found.append(f"ID {i}: hardware error {describe_hw_error(regs['hw'])}")
            elif regs["torque"] == 0:
                found.append(f"ID {i}: torque is off (rebooted or power-cycled?)")
        return "; ".join(found) if found else "the servos report no fault: blocked or stalled?"

    def check_torque(self, ids) -> None:
        """After servos ``ids`` missed replies: did one come back rebooted (torque off)?"""
        off = []
        for i in ids:
            for _ in range(self.retries + 1):
                value, comm, _ = self.read_once(i, xl.TORQUE.addr, 1)
                if comm == self.sdk.COMM_SUCCESS:
                    break
            if comm == self.sdk.COMM_SUCCESS and value == 0:
                off.append(i)
        if off:
            self.on_fault(f"servo(s) {ids_text(off)} answer again but with torque off: they "
                          "lost power or rebooted")

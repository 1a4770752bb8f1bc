"""Bus I/O of the ``dynamixel`` backend through the DYNAMIXEL SDK: checked unicast reads
and writes with retries, ONE sync read / ONE sync write per cycle, broadcasts, and the
registers read to explain a fault (torque, hardware error, Bus Watchdog)."""

from __future__ import annotations

import time

from rampc_cli.backends.dynamixel.arming import HardwareError
from rampc_cli.dxl import xl430 as xl
from rampc_cli.dxl.protocol import describe_hw_error, status_fits


class BusIO:
    """Mixin of :class:`~rampc_cli.backends.dynamixel.backend.DynamixelBackend` (uses its
    ``sdk``, ``port``, ``ph``, ``cfg``, ``all_ids`` and ``_fail``)."""

    def _sdk_err(self, comm, err=0) -> str:
        parts = []
        if comm != self.sdk.COMM_SUCCESS:
            parts.append(self.ph.getTxRxResult(comm))
        if err:
            parts.append(self.ph.getRxPacketError(err))
        return " ".join(parts)

    def _read_once(self, dxl_id, addr, size, patience: float | None = None):
        """One unicast READ whose status packet is checked to carry ``size`` bytes.

        The SDK returns the first status packet with the right ID: after a timeout, a late
        status of an earlier sync read (4 bytes of position) can arrive in its place, and
        ``read1ByteTxRx`` would return its first byte as the value. The length check
        rejects it. Returns ``(value or None, comm, err)``; see :meth:`_read_raw_once`."""
        data, comm, err = self._read_raw_once(dxl_id, addr, size, patience)
        if data is None:
            return None, comm, err
        return int.from_bytes(data, "little", signed=(size == 4)), comm, err

    def _read_raw_once(self, dxl_id, addr, size, patience: float | None = None):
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

    def _read(self, dxl_id, addr, size):
        """Unicast read with retries; returns ``(value, err)`` (4-byte values signed) or raises."""
        last = ""
        for _ in range(self.cfg.retries + 1):
            value, comm, err = self._read_once(dxl_id, addr, size)
            if comm == self.sdk.COMM_SUCCESS and not (err & 0x7F):
                return value, err
            last = self._sdk_err(comm, err)
        raise HardwareError(f"servo {dxl_id}: reading address {addr} failed after "
                            f"{self.cfg.retries + 1} tries: {last}")

    def _write(self, dxl_id, addr, size, value):
        fn = {1: self.ph.write1ByteTxRx, 2: self.ph.write2ByteTxRx, 4: self.ph.write4ByteTxRx}[size]
        last = ""
        for _ in range(self.cfg.retries + 1):
            comm, err = fn(self.port, dxl_id, addr, int(value) & ((1 << (8 * size)) - 1))
            if comm == self.sdk.COMM_SUCCESS and not (err & 0x7F):
                return err
            last = self._sdk_err(comm, err)
            if comm == self.sdk.COMM_SUCCESS:  # the servo refused: retrying will not help
                break
        raise HardwareError(f"servo {dxl_id}: writing {value} to address {addr} failed: {last}")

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
        for i in self.all_ids:
            group.addParam(i)
        return group

    def _read_positions(self) -> dict[int, int]:
        """ONE sync read of Present Position (retried); {ID: ticks}."""
        sdk, g = self.sdk, self._sync_read
        last, failed_ids = "", set()
        for attempt in range(self.cfg.retries + 1):
            if attempt:
                self.retry_count += 1
                time.sleep(0.002)  # let a late or partial status packet arrive, then drop it
                self.port.is_using = False
                self.port.clearPort()
            t_start = time.perf_counter()
            comm = g.txRxPacket()
            if comm == sdk.COMM_SUCCESS:
                self._last_read = (t_start, time.perf_counter())
                alerts = [i for i, e in g.errors.items() if e & 0x80]
                if alerts:
                    self._hardware_alert(alerts)
                out = {}
                for i in self.all_ids:
                    v = g.getData(i, xl.PRESENT_POS.addr, 4)
                    out[i] = v - (1 << 32) if v >= 1 << 31 else v
                if attempt:
                    self._pending_events.append(
                        ("warning", f"t={self.t:.3f}s: sync read succeeded on retry {attempt} (after: {last})"))
                    if self._touched and failed_ids:
                        self._check_torque(sorted(failed_ids))
                return out
            if getattr(g, "failed_id", None) is not None:
                failed_ids.add(g.failed_id)
            who = f" (servo {g.failed_id})" if getattr(g, "failed_id", None) is not None else ""
            last = f"{self.ph.getTxRxResult(comm)}{who}"
        self._fail(f"sync read of present positions failed {self.cfg.retries + 1} times: {last}")

    def _write_goals(self, goals: dict[int, int]) -> None:
        """ONE sync write of Goal Position (no reply; retried only on a transmit failure)."""
        sdk, g = self.sdk, self._sync_write
        g.clearParam()
        for i, ticks in goals.items():
            g.addParam(i, list(int(ticks).to_bytes(4, "little", signed=True)))
        last = ""
        for attempt in range(self.cfg.retries + 1):
            if attempt:
                self.retry_count += 1
                self.port.is_using = False
            comm = g.txPacket()
            if comm == sdk.COMM_SUCCESS:
                return
            last = self.ph.getTxRxResult(comm)
        self._fail(f"sync write of goal positions failed {self.cfg.retries + 1} times: {last}")

    def _hardware_alert(self, ids) -> None:
        details = []
        for i in ids:
            try:
                bits, _ = self._read(i, xl.HW_ERROR.addr, 1)
                details.append(f"servo {i}: {describe_hw_error(bits)} (Hardware Error Status 0x{bits:02X})")
            except HardwareError:
                details.append(f"servo {i}: alert bit set, Hardware Error Status unreadable")
        self._fail("hardware error: " + "; ".join(details)
                   + " — the servo has shut its torque off; power-cycle or REBOOT it after fixing the cause")

    def _broadcast(self, addr, size, value, ids=None) -> None:
        """A sync write of one value to several servos (no reply: reaches every live one)."""
        g = self.sdk.GroupSyncWrite(self.port, self.ph, addr, size)
        for i in ids or self.all_ids:
            g.addParam(i, list((int(value) & ((1 << (8 * size)) - 1)).to_bytes(size, "little")))
        self.port.is_using = False
        g.txPacket()

    @staticmethod
    def _ids_text(ids) -> str:
        return ",".join(str(i) for i in ids) or "none"

    # --- Gymnasium-shaped API ----------------------------------------------------------
    def _diagnose(self) -> str:
        """Why servos might not follow: torque, hardware error and watchdog registers."""
        found = []
        for i in self.arm_ids:
            regs = {}
            for name, addr in (("torque", xl.TORQUE.addr), ("hw", xl.HW_ERROR.addr), ("wd", xl.WATCHDOG.addr)):
                value, comm, _ = self._read_once(i, addr, 1)
                regs[name] = value if comm == self.sdk.COMM_SUCCESS else None
            if regs["torque"] is None:
                found.append(f"ID {i} does not answer")
            elif regs["wd"] == xl.WATCHDOG_ERROR:
                found.append(f"ID {i}: Bus Watchdog tripped (the host was silent longer than "
                             f"watchdog_ms = {self.cfg.watchdog_ms}; it holds and refuses goals)")
            elif regs["hw"]:
                        found.append(f"ID {i}: hardware error {describe_hw_error(regs['hw'])}")
            elif regs["torque"] == 0:
                found.append(f"ID {i}: torque is off (rebooted or power-cycled?)")
        return "; ".join(found) if found else "the servos report no fault: blocked or stalled?"

    def _check_torque(self, ids) -> None:
        """After a servo missed replies: did it come back rebooted (torque off)?"""
        off = []
        for i in ids:
            for _ in range(self.cfg.retries + 1):
                value, comm, _ = self._read_once(i, xl.TORQUE.addr, 1)
                if comm == self.sdk.COMM_SUCCESS:
                    break
            if comm == self.sdk.COMM_SUCCESS and value == 0:
                off.append(i)
        if off:
            self._fail(f"servo(s) {self._ids_text(off)} answer again but with torque off: they "
                       "lost power or rebooted")

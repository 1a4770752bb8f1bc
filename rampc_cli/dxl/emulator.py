"""Servo-bus emulator: DYNAMIXEL XL430-W250 servos on a pseudo-terminal (Protocol 2.0).

``rampc emulate pincherx`` opens a pty, prints the path of its slave end (first line,
flushed) and answers on it as the five servos of a PincherX-100 (IDs 1–5: waist,
shoulder, elbow, wrist angle, gripper) until Ctrl-C. Point the real DYNAMIXEL SDK (or the
``dynamixel`` backend, ``--set backend.port=/dev/pts/N``) at that path to rehearse a
hardware run: the packets, CRCs, byte stuffing, control table, status errors and timing of
the bus are real, the servos are :class:`rampc_cli.dxl.servo.ServoModel` — the same dynamics as
the arm's simulation backend.

What is emulated (XL430-W250 e-manual; the PincherX-100 register values are those
Interbotix writes, ``interbotix_xsarm_control/config/px100.yaml``):

* Instructions PING (unicast and broadcast), READ, WRITE, SYNC_READ, SYNC_WRITE, REBOOT;
  anything else gets ERR 0x02 (instruction error). A packet with a bad CRC gets ERR 0x03.
  Status Return Level (68) is honoured, and so is Return Delay Time (9, 2 µs per unit;
  Interbotix sets it to 0).
* The control table of :mod:`rampc_cli.dxl.xl430` (EEPROM 0–63, RAM 64–146), served with
  a real servo's access rules, dynamics and Bus Watchdog by
  :class:`~rampc_cli.dxl.emulated_servo.EmulatedServo`.
* Replies go out in bus order; a reply that is due later (Return Delay Time, a ``late``
  fault) does not hold up the instructions that arrive meanwhile: every servo executes
  what it receives on arrival, as a real one does — only its status packet is late.
* Faults (``--faults``), deterministic for a given ``--seed``; see :func:`rampc_cli.dxl.faults.parse_faults`.

The emulator runs in a thread (:meth:`ServoBusEmulator.start`, for tests) or in the
foreground (:meth:`ServoBusEmulator.serve_forever`, the CLI).
"""

from __future__ import annotations

import collections
import math
import os
import select
import threading
import time
import tty
from dataclasses import dataclass

from rampc_cli.dxl import pincherx as px
from rampc_cli.dxl import protocol as dxl
from rampc_cli.dxl import xl430 as xl
from rampc_cli.dxl.emulated_servo import EmulatedServo
from rampc_cli.dxl.faults import parse_faults
from rampc_cli.dxl.servo import ServoModel
from rampc_cli.dxl.xl430 import RETURN_DELAY_UNIT_S, WATCHDOG_ERROR, WATCHDOG_UNIT_MS

# --- the bus ----------------------------------------------------------------------------

@dataclass
class BusEvent:
    t: float
    kind: str
    id: int | None
    detail: str = ""


class ServoBusEmulator:
    """N XL430-W250 servos answering on the master side of a pty.

    ``ids`` default to the PincherX-100's 1–5 with the registers Interbotix configures and
    the arm in its sleep pose; ``q0`` overrides the initial joint angles (rad, one per ID).
    ``servo_params`` are passed to every :class:`ServoModel` (``tau``, ``vibration`` …).
    """

    def __init__(self, ids=(1, 2, 3, 4, 5), q0=None, faults=None, seed: int = 0,
                 preset: str = "pincherx", servo_params: dict | None = None,
                 log=None):
        ids = list(ids)
        if q0 is None:
            q0 = [px.SLEEP_POSE[i] if i < len(px.SLEEP_POSE) else 0.0 for i in range(len(ids))]
        if len(q0) != len(ids):
            raise ValueError(f"q0 has {len(q0)} angles for {len(ids)} servos")
        self.servos: list[EmulatedServo] = []
        for k, (dxl_id, q) in enumerate(zip(ids, q0)):
            eeprom = {}
            if preset == "pincherx":
                eeprom.update(px.COMMON)
                eeprom.update(px.EEPROM.get(k + 1, {}))
            model = ServoModel(q=float(q), **(servo_params or {}))
            self.servos.append(EmulatedServo(dxl_id, float(q), eeprom, model))
        self.faults = faults if isinstance(faults, list) else parse_faults(faults, seed)
        self.seen: dict[int, int] = {s.id: 0 for s in self.servos}
        self.vanished_at: dict[int, int] = {}
        self.events: list[BusEvent] = []
        self.log = log
        self.stats = {"packets": 0, "replies": 0, "crc_errors": 0, "bytes_skipped": 0}
        self._deframer = dxl.Deframer()
        self._master = self._slave = None
        self.port: str | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.RLock()
        self._outbox: collections.deque[tuple[float, bytes]] = collections.deque()  # late replies
        self._bus_free_at = 0.0
        self._t_last = time.monotonic()
        self.t0 = self._t_last

    # --- lifecycle ----------------------------------------------------------------------
    def open(self) -> str:
        """Create the pty (raw on both ends); return the slave path, e.g. /dev/pts/3."""
        if self.port is not None:
            return self.port
        self._master, self._slave = os.openpty()
        tty.setraw(self._master)
        tty.setraw(self._slave)
        # keep our own slave fd open: the master then never sees EIO when a client closes
        self.port = os.ttyname(self._slave)
        return self.port

    def start(self) -> str:
        """Serve in a daemon thread; return the port path."""
        self.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="dxl-emulator", daemon=True)
        self._thread.start()
        return self.port

    def serve_forever(self) -> None:
        self.open()
        self._serve()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def close(self) -> None:
        self.stop()
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()

    # --- inspection (tests, the CLI summary) ---------------------------------------------
    def servo(self, dxl_id: int) -> EmulatedServo:
        for s in self.servos:
            if s.id == dxl_id:
                return s
        raise KeyError(f"no emulated servo with ID {dxl_id}")

    def torque(self, dxl_id: int) -> int:
        with self._lock:
            return self.servo(dxl_id).table[xl.TORQUE.addr]

    def register(self, dxl_id: int, name_or_addr) -> int:
        with self._lock:
            self._advance(time.monotonic())
            s = self.servo(dxl_id)
            s.refresh(time.monotonic())
            return s.get(name_or_addr)

    def _event(self, kind: str, dxl_id: int | None, detail: str = "") -> None:
        ev = BusEvent(time.monotonic() - self.t0, kind, dxl_id, detail)
        self.events.append(ev)
        if self.log is not None:
            who = "" if dxl_id is None else f" ID {dxl_id}"
            self.log(f"[{ev.t:9.3f} s] {kind}{who}{': ' + detail if detail else ''}")

    # --- the loop -----------------------------------------------------------------------
    def _serve(self) -> None:
        master = self._master
        while not self._stop.is_set():
            wait = 0.005
            if self._outbox:
                wait = min(wait, max(0.0, self._outbox[0][0] - time.monotonic()))
            try:
                ready, _, _ = select.select([master], [], [], wait)
            except (OSError, ValueError):
                break
            now = time.monotonic()
            self._flush_outbox(now)
            with self._lock:
                self._advance(now)
                for s in self.servos:
                    wd_ms = self._wd_ms(s)
                    if not s.vanished and s.check_watchdog(now):
                        self._event("bus watchdog", s.id,
                                    f"no instruction for {wd_ms} ms: stopped, holding (98 = -1)")
            if not ready:
                continue
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                continue
            with self._lock:
                packets = self._deframer.feed(data)
                self.stats["bytes_skipped"] = self._deframer.skipped
            for pkt in packets:
                self._handle(pkt)

    @staticmethod
    def _wd_ms(s: EmulatedServo) -> int:
        return WATCHDOG_UNIT_MS * (s.table[xl.WATCHDOG.addr] if s.table[xl.WATCHDOG.addr] != WATCHDOG_ERROR else 0)

    def _advance(self, now: float) -> None:
        dt = now - self._t_last
        self._t_last = now
        for s in self.servos:
            if not s.vanished:
                s.advance(dt)

    def _targets(self, pkt: dxl.Packet) -> list[EmulatedServo]:
        """Servos this instruction packet addresses (broadcast and sync lists included)."""
        if pkt.id == dxl.BROADCAST_ID:
            if pkt.inst == dxl.SYNC_READ and pkt.crc_ok:
                try:
                    _, _, ids = dxl.parse_sync_read(pkt.params)
                except ValueError:
                    return []
                return [s for i in ids for s in self.servos if s.id == i]
            if pkt.inst == dxl.SYNC_WRITE and pkt.crc_ok:
                try:
                    _, _, blocks = dxl.parse_sync_write(pkt.params)
                except ValueError:
                    return []
                return [s for s in self.servos if s.id in blocks]
            return list(self.servos)
        return [s for s in self.servos if s.id == pkt.id]

    def _handle(self, pkt: dxl.Packet) -> None:
        if pkt.is_status:
            return  # our own echo or another device: servos ignore status packets
        with self._lock:
            self.stats["packets"] += 1
            now = time.monotonic()
            self._advance(now)
            targets = self._targets(pkt)
            for s in targets:
                self.seen[s.id] = self.seen.get(s.id, 0) + 1
                self._state_faults(s)
            live = [s for s in targets if not s.vanished]
            for s in live:
                s.t_last_packet = now
            replies = self._execute(pkt, live, now)
        for s, reply in replies:
            self._send(s, reply)

    def _state_faults(self, s: EmulatedServo) -> None:
        seen = self.seen[s.id]
        if s.vanished:
            back = self.vanished_at.get(s.id)
            if back is not None and seen >= back:
                s.vanished = False
                s.reboot()
                self._event("back on the bus", s.id, "after a power cycle: torque off")
            return
        for f in self.faults:
            if f.kind == "vanish" and f.eligible(s.id, seen):
                f.injected += 1
                s.vanished = True
                s.table[xl.TORQUE.addr] = 0  # power lost: the motor is free
                s.model.goal = s.model.q_profile = s.model.q
                if f.back_after is not None:
                    self.vanished_at[s.id] = seen + f.back_after
                self._event("fault vanish", s.id, f"off the bus after {seen} packets")
            elif f.kind == "overload" and f.eligible(s.id, seen):
                f.injected += 1
                s.hardware_fault(dxl.HW_OVERLOAD)
                self._event("fault overload", s.id, "Hardware Error Status 0x20, torque off")

    def _execute(self, pkt: dxl.Packet, live: list[EmulatedServo], now: float):
        """Run the instruction on the live target servos; return [(servo, status bytes)]."""
        replies = []
        unicast = pkt.id != dxl.BROADCAST_ID
        if not pkt.crc_ok:
            self.stats["crc_errors"] += 1
            if unicast:
                for s in live:
                    replies.append((s, dxl.status_packet(s.id, dxl.ERR_CRC | s.alert)))
            return replies
        inst = pkt.inst
        try:
            if inst == dxl.PING:
                for s in live:  # broadcast ping: every servo answers, in ID order
                    replies.append((s, dxl.status_packet(
                        s.id, s.alert, dxl.ping_status_params(s.get("Model Number"), s.get("Firmware Version")))))
                return replies
            if inst == dxl.READ:
                addr, length = dxl.parse_read(pkt.params)
                for s in live:
                    s.refresh(now)
                    err, data = s.read(addr, length)
                    replies.append((s, dxl.status_packet(s.id, err, data)))
                return [r for r in replies if r[0].table[xl.STATUS_RETURN.addr] >= 1] if unicast else []
            if inst == dxl.WRITE:
                addr, data = dxl.parse_write(pkt.params)
                for s in live:
                    was = s.torque
                    err = s.write(addr, data)
                    self._torque_event(s, was)
                    if err & 0x7F:
                        self._event("write refused", s.id,
                                    f"addr {addr} ({len(data)} B): {dxl.describe_error(err)}")
                    replies.append((s, dxl.status_packet(s.id, err)))
                return [r for r in replies if r[0].table[xl.STATUS_RETURN.addr] >= 2] if unicast else []
            if inst == dxl.SYNC_WRITE:
                addr, length, blocks = dxl.parse_sync_write(pkt.params)
                for s in live:
                    was = s.torque
                    err = s.write(addr, blocks[s.id])
                    self._torque_event(s, was)
                    if err & 0x7F:
                        self._event("sync write refused", s.id,
                                    f"addr {addr}: {dxl.describe_error(err)}")
                return []
            if inst == dxl.SYNC_READ:
                addr, length, ids = dxl.parse_sync_read(pkt.params)
                for s in live:  # `live` is in the packet's ID order
                    if s.table[xl.STATUS_RETURN.addr] < 1:
                        continue
                    s.refresh(now)
                    err, data = s.read(addr, length)
                    replies.append((s, dxl.status_packet(s.id, err, data)))
                return replies
            if inst == dxl.REBOOT:
                for s in live:
                    if unicast:
                        replies.append((s, dxl.status_packet(s.id, 0)))
                    s.reboot()
                    self._event("reboot", s.id, "RAM defaults, hardware error cleared")
                return replies
        except ValueError as exc:
            self._event("bad packet", pkt.id, f"{dxl.INSTRUCTION_NAMES.get(inst, hex(inst))}: {exc}")
            return [(s, dxl.status_packet(s.id, dxl.ERR_DATA_LENGTH | s.alert)) for s in live] if unicast else []
        if unicast:
            return [(s, dxl.status_packet(s.id, dxl.ERR_INSTRUCTION | s.alert)) for s in live]
        return []

    def _torque_event(self, s: EmulatedServo, was: bool) -> None:
        if s.torque != was:
            self._event("torque " + ("on" if s.torque else "off"), s.id)

    def _send(self, s: EmulatedServo, reply: bytes) -> None:
        delay = RETURN_DELAY_UNIT_S * s.table[xl.RETURN_DELAY.addr]
        for f in self.faults:
            if f.kind not in ("drop", "crc", "late") or not f.eligible(s.id, self.seen.get(s.id, 0)):
                continue
            f.injected += 1
            if f.kind == "drop":
                self._event("fault drop", s.id, "reply not sent")
                return
            if f.kind == "crc":
                reply = reply[:-2] + bytes([reply[-2] ^ 0x5A, reply[-1]])
                self._event("fault crc", s.id, "reply sent with a corrupted CRC")
            elif f.kind == "late":
                delay += f.delay_ms / 1000.0
                self._event("fault late", s.id, f"reply {f.delay_ms:g} ms late")
        now = time.monotonic()
        due = max(now + delay, self._bus_free_at)
        self._bus_free_at = due
        if due <= now and not self._outbox:
            self._write(reply)
        else:  # sent later by the serve loop; the next instructions still execute on arrival
            self._outbox.append((due, reply))

    def _flush_outbox(self, now: float) -> None:
        while self._outbox and self._outbox[0][0] <= now:
            self._write(self._outbox.popleft()[1])

    def _write(self, reply: bytes) -> None:
        try:
            os.write(self._master, reply)
            self.stats["replies"] += 1
        except OSError:
            pass

    def summary(self) -> str:
        torque = ", ".join(f"{s.id}:{s.table[xl.TORQUE.addr]}" for s in self.servos)
        kinds: dict[str, int] = {}
        for ev in self.events:
            if ev.kind.startswith("fault"):
                kinds[ev.kind] = kinds.get(ev.kind, 0) + 1
        faults = ", ".join(f"{k[6:]} ×{n}" for k, n in kinds.items()) or "none"
        return (f"{self.stats['packets']} instruction packets, {self.stats['replies']} replies, "
                f"{self.stats['crc_errors']} with bad CRC received; faults injected: {faults}; "
                f"torque enable {torque}")


def joint_angles_text(servos) -> str:
    return ", ".join(f"{s.id}:{math.degrees(s.model.q):.1f}°" for s in servos)

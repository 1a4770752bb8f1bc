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
* The control table, EEPROM 0–63 and RAM 64–146 at the addresses of ECOSYSTEM.md §3.
  Writing EEPROM while Torque Enable (64) is 1 → ERR 0x07 (access error), as a real servo
  does; writing a read-only field → 0x07; a value out of range → 0x04; a goal outside
  Min/Max Position Limit (52/48) → 0x06. Multi-byte fields are little-endian.
* Dynamics: Goal Position (116) drives the servo's profile generator with Profile
  Velocity (112) / Profile Acceleration (108); Present Position (132), Present Velocity
  (128), Moving (122) and Realtime Tick (120) are refreshed before every read. With torque
  off the horn does not move (there is no gravity model: a real PincherX sags).
  Homing Offset (20) is added to the reported position.
* Bus Watchdog (98, unit 20 ms): with torque on and no instruction packet for longer than
  the set time, the servo stops where it is (holds, torque stays on), 98 reads 255 (−1)
  and goal writes are refused with ERR 0x04 until 98 is written 0.
* Faults (``--faults``), deterministic for a given ``--seed``; see :func:`parse_faults`.

The emulator runs in a thread (:meth:`ServoBusEmulator.start`, for tests) or in the
foreground (:meth:`ServoBusEmulator.serve_forever`, the CLI).
"""

from __future__ import annotations

import math
import os
import random
import select
import threading
import time
import tty
from dataclasses import dataclass, field

from rampc_cli.dxl import protocol as dxl
from rampc_cli.dxl.servo import RAD_PER_TICK, VEL_UNIT, ServoModel, rad_to_ticks, ticks_to_rad

MODEL_XL430_W250 = 1060
FIRMWARE = 52
TABLE_SIZE = 662  # up to the end of the indirect data region (not mapped, plain storage)


@dataclass(frozen=True)
class Reg:
    """One control-table field of the XL430-W250."""

    addr: int
    size: int
    name: str
    access: str  # "R" read-only, "E" EEPROM (writable with torque off), "W" RAM read-write
    default: int = 0
    lo: int | None = None
    hi: int | None = None
    signed: bool = False


# Addresses, sizes, access and initial values: XL430-W250 e-manual (control table);
# addresses and sizes also match dynamixel_easy_sdk/control_table/xl430_w250.model.
XL430_TABLE = [
    Reg(0, 2, "Model Number", "R", MODEL_XL430_W250),
    Reg(2, 4, "Model Information", "R", 0),
    Reg(6, 1, "Firmware Version", "R", FIRMWARE),
    Reg(7, 1, "ID", "E", 1, 0, 252),
    Reg(8, 1, "Baud Rate", "E", 1, 0, 7),
    Reg(9, 1, "Return Delay Time", "E", 250, 0, 254),
    Reg(10, 1, "Drive Mode", "E", 0, 0, 13),
    Reg(11, 1, "Operating Mode", "E", 3, 0, 16),
    Reg(12, 1, "Secondary(Shadow) ID", "E", 255, 0, 255),
    Reg(13, 1, "Protocol Type", "E", 2, 1, 2),
    Reg(20, 4, "Homing Offset", "E", 0, -1044479, 1044479, True),
    Reg(24, 4, "Moving Threshold", "E", 10, 0, 1023),
    Reg(31, 1, "Temperature Limit", "E", 72, 0, 100),
    Reg(32, 2, "Max Voltage Limit", "E", 140, 60, 140),
    Reg(34, 2, "Min Voltage Limit", "E", 60, 60, 140),
    Reg(36, 2, "PWM Limit", "E", 885, 0, 885),
    Reg(44, 4, "Velocity Limit", "E", 265, 0, 1023),
    Reg(48, 4, "Max Position Limit", "E", 4095, 0, 4095),
    Reg(52, 4, "Min Position Limit", "E", 0, 0, 4095),
    Reg(63, 1, "Shutdown", "E", 52, 0, 255),
    Reg(64, 1, "Torque Enable", "W", 0, 0, 1),
    Reg(65, 1, "LED", "W", 0, 0, 1),
    Reg(68, 1, "Status Return Level", "W", 2, 0, 2),
    Reg(69, 1, "Registered Instruction", "R", 0),
    Reg(70, 1, "Hardware Error Status", "R", 0),
    Reg(76, 2, "Velocity I Gain", "W", 1000, 0, 16383),
    Reg(78, 2, "Velocity P Gain", "W", 100, 0, 16383),
    Reg(80, 2, "Position D Gain", "W", 4000, 0, 16383),
    Reg(82, 2, "Position I Gain", "W", 0, 0, 16383),
    Reg(84, 2, "Position P Gain", "W", 640, 0, 16383),
    Reg(88, 2, "Feedforward 2nd Gain", "W", 0, 0, 16383),
    Reg(90, 2, "Feedforward 1st Gain", "W", 0, 0, 16383),
    Reg(98, 1, "Bus Watchdog", "W", 0, 0, 127),
    Reg(100, 2, "Goal PWM", "W", 885, -885, 885, True),
    Reg(104, 4, "Goal Velocity", "W", 0, -1023, 1023, True),
    Reg(108, 4, "Profile Acceleration", "W", 0, 0, 32767),
    Reg(112, 4, "Profile Velocity", "W", 0, 0, 32767),
    Reg(116, 4, "Goal Position", "W", 2048, 0, 4095, True),
    Reg(120, 2, "Realtime Tick", "R", 0),
    Reg(122, 1, "Moving", "R", 0),
    Reg(123, 1, "Moving Status", "R", 0),
    Reg(124, 2, "Present PWM", "R", 0, signed=True),
    Reg(126, 2, "Present Load", "R", 0, signed=True),
    Reg(128, 4, "Present Velocity", "R", 0, signed=True),
    Reg(132, 4, "Present Position", "R", 2048, signed=True),
    Reg(136, 4, "Velocity Trajectory", "R", 0, signed=True),
    Reg(140, 4, "Position Trajectory", "R", 0, signed=True),
    Reg(144, 2, "Present Input Voltage", "R", 120),
    Reg(146, 1, "Present Temperature", "R", 30),
]
REG = {r.addr: r for r in XL430_TABLE}
ADDR = {r.name: r.addr for r in XL430_TABLE}

# Registers Interbotix writes on a PincherX-100 (px100.yaml), per ID.
PINCHERX_JOINTS = ("waist", "shoulder", "elbow", "wrist_angle", "gripper")
PINCHERX_EEPROM = {
    1: {"Drive Mode": 0, "Min Position Limit": 0, "Max Position Limit": 4095},
    2: {"Drive Mode": 1, "Min Position Limit": 784, "Max Position Limit": 3265},
    3: {"Drive Mode": 1, "Min Position Limit": 671, "Max Position Limit": 3094},
    4: {"Drive Mode": 1, "Min Position Limit": 910, "Max Position Limit": 3447},
    5: {"Drive Mode": 0, "Min Position Limit": 0, "Max Position Limit": 4095},
}
PINCHERX_COMMON = {"Baud Rate": 3, "Return Delay Time": 0, "Velocity Limit": 131}
# Sleep pose of the PincherX-100 (px100.yaml sleep_positions; gripper 0): where the arm
# rests when powered on.
PINCHERX_SLEEP = (0.0, -1.88, 1.5, 0.8, 0.0)


def _ro_mask() -> bytearray:
    """Per-byte access: 0 reserved, 1 read-only, 2 EEPROM, 3 RAM."""
    code = {"R": 1, "E": 2, "W": 3}
    mask = bytearray(TABLE_SIZE)
    for r in XL430_TABLE:
        for a in range(r.addr, r.addr + r.size):
            mask[a] = code[r.access]
    for a in range(168, TABLE_SIZE):  # indirect address / data: RAM storage
        mask[a] = 3
    return mask


ACCESS = _ro_mask()


class EmulatedServo:
    """One XL430-W250: control table + :class:`ServoModel` dynamics."""

    def __init__(self, dxl_id: int, q0: float = 0.0, eeprom: dict | None = None,
                 model: ServoModel | None = None, clock=time.monotonic):
        self.clock = clock
        self.table = bytearray(TABLE_SIZE)
        self.eeprom_overrides = dict(eeprom or {})
        self.model = model or ServoModel(q=q0)
        self.model.q = self.model.q_profile = self.model.goal = float(q0)
        self._load_defaults(dxl_id, eeprom_too=True)
        self.present_vel_units = 0
        self.t_boot = clock()
        self.t_last_packet = self.t_boot
        self.watchdog_tripped = False
        self.vanished = False

    # --- table access ----------------------------------------------------------------
    def get(self, name_or_addr, size=None) -> int:
        addr = ADDR[name_or_addr] if isinstance(name_or_addr, str) else name_or_addr
        r = REG.get(addr)
        size = size or r.size
        signed = r.signed if r else False
        return int.from_bytes(self.table[addr:addr + size], "little", signed=signed)

    def set(self, name_or_addr, value: int) -> None:
        addr = ADDR[name_or_addr] if isinstance(name_or_addr, str) else name_or_addr
        r = REG[addr]
        if r.signed:
            value = int(value) & ((1 << (8 * r.size)) - 1)
        self.table[addr:addr + r.size] = int(value).to_bytes(r.size, "little")

    @property
    def id(self) -> int:
        return self.table[7]

    @property
    def torque(self) -> bool:
        return bool(self.table[64])

    def _load_defaults(self, dxl_id: int, eeprom_too: bool) -> None:
        for r in XL430_TABLE:
            if r.access == "E" and not eeprom_too:
                continue
            self.set(r.addr, r.default)
        if eeprom_too:
            self.set("ID", dxl_id)
            for name, value in self.eeprom_overrides.items():
                self.set(name, value)
        self.model.goal = self.model.q_profile = self.model.q
        self.model.v_profile = 0.0
        self.set("Goal Position", self._q_to_ticks(self.model.q))

    # --- position conversions (homing offset) -------------------------------------------
    def _q_to_ticks(self, q: float) -> int:
        return rad_to_ticks(q) + self.get("Homing Offset")

    def _ticks_to_q(self, ticks: int) -> float:
        return ticks_to_rad(ticks - self.get("Homing Offset"))

    # --- dynamics -----------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        if dt <= 0:
            return
        if self.torque:
            self.model.advance(dt)
        else:  # free horn, no gravity: it stays put and the profile restarts from here
            self.model.goal = self.model.q_profile = self.model.q
            self.model.v_profile = 0.0

    def refresh(self, now: float) -> None:
        """Present values into the table, as the firmware does every control cycle."""
        m = self.model
        self.set("Present Position", rad_to_ticks(m.angle()) + self.get("Homing Offset"))
        vel = m.present_velocity() if self.torque else 0.0
        self.present_vel_units = int(round(vel / VEL_UNIT))
        self.set("Present Velocity", self.present_vel_units)
        self.set("Velocity Trajectory", self.present_vel_units)
        self.set("Position Trajectory", rad_to_ticks(m.q_profile) + self.get("Homing Offset"))
        moving = self.torque and (abs(self.present_vel_units) > self.get("Moving Threshold")
                                  or abs(m.goal - m.q_profile) > 0.5 * RAD_PER_TICK)
        self.set("Moving", int(moving))
        in_pos = abs(m.goal - m.q) < 2 * RAD_PER_TICK
        self.set("Moving Status", (0x01 if in_pos else 0) | (0x02 if moving else 0)
                 | (0x30 if moving else 0))
        self.set("Realtime Tick", int((now - self.t_boot) * 1000) % 32768)

    def check_watchdog(self, now: float) -> bool:
        """Trip the Bus Watchdog when due; True when it tripped now."""
        wd = self.table[98]
        if (self.torque and not self.watchdog_tripped and 0 < wd <= 127
                and now - self.t_last_packet > wd * 0.020):
            self.watchdog_tripped = True
            self.table[98] = 0xFF  # -1: Bus Watchdog Error
            # stop here: profile velocity/acceleration applied as 0 (immediate stop)
            self.model.goal = self.model.q_profile
            self.model.v_profile = 0.0
            self.set("Goal Position", self._q_to_ticks(self.model.goal))
            return True
        return False

    def hardware_fault(self, bits: int) -> None:
        """A hardware error (e.g. overload): torque off, alert bit on every status."""
        self.table[70] |= bits
        self.table[64] = 0
        self.model.goal = self.model.q_profile = self.model.q
        self.model.v_profile = 0.0

    def reboot(self) -> None:
        """Power cycle / REBOOT: RAM back to defaults, errors cleared, horn where it is."""
        self._load_defaults(self.id, eeprom_too=False)
        self.watchdog_tripped = False
        self.t_boot = self.clock()

    @property
    def alert(self) -> int:
        return dxl.ERR_ALERT if self.table[70] else 0

    # --- instructions -------------------------------------------------------------------
    def read(self, addr: int, length: int) -> tuple[int, bytes]:
        if length < 1 or addr + length > TABLE_SIZE:
            return dxl.ERR_ACCESS | self.alert, b""
        return self.alert, bytes(self.table[addr:addr + length])

    def write(self, addr: int, data: bytes) -> int:
        """Apply a write (all or nothing); return the status ERR byte."""
        end = addr + len(data)
        if not data or end > TABLE_SIZE:
            return dxl.ERR_ACCESS | self.alert
        for a in range(addr, end):
            kind = ACCESS[a]
            if kind == 1 or (kind == 2 and self.torque):
                return dxl.ERR_ACCESS | self.alert
        new = bytearray(self.table)
        new[addr:end] = data
        regs = [r for r in XL430_TABLE if r.addr < end and r.addr + r.size > addr]
        for r in regs:
            if r.access == "R":
                continue
            value = int.from_bytes(new[r.addr:r.addr + r.size], "little", signed=r.signed)
            if r.addr == 98 and self.watchdog_tripped and value != 0:
                return dxl.ERR_DATA_RANGE | self.alert
            if r.addr in (100, 104, 116) and self.watchdog_tripped:
                return dxl.ERR_DATA_RANGE | self.alert
            if r.lo is not None and not (r.lo <= value <= r.hi):
                if r.addr != 116:
                    return dxl.ERR_DATA_RANGE | self.alert
            if r.addr == 11 and value not in (0, 1, 3, 4, 5, 16):
                return dxl.ERR_DATA_RANGE | self.alert
            if r.addr == 116 and self.get("Operating Mode") == 3:
                lo = int.from_bytes(new[52:56], "little")
                hi = int.from_bytes(new[48:52], "little")
                if not (lo <= value <= hi):
                    return dxl.ERR_DATA_LIMIT | self.alert
            if r.addr == 64 and value == 1 and self.table[70]:
                return dxl.ERR_RESULT_FAIL | self.alert  # no torque while a hardware error stands
        was_torque = self.torque
        old_goal = self.get("Goal Position")
        self.table[:] = new
        self._side_effects(addr, end, was_torque, old_goal)
        return self.alert

    def _side_effects(self, addr: int, end: int, was_torque: bool, old_goal: int) -> None:
        touched = set(range(addr, end))
        m = self.model
        if touched & {108, 109, 110, 111, 112, 113, 114, 115}:
            m.set_profile(self.get("Profile Velocity"), self.get("Profile Acceleration"))
        if 64 in touched and self.torque and not was_torque:
            # torque on: the profile starts from where the horn is, toward Goal Position
            m.q_profile, m.v_profile = m.q, 0.0
            m.set_goal(self._ticks_to_q(self.get("Goal Position")))
        if 64 in touched and was_torque and not self.torque:
            m.goal = m.q_profile = m.q
            m.v_profile = 0.0
        if touched & {116, 117, 118, 119} and self.torque:
            m.set_goal(self._ticks_to_q(self.get("Goal Position")))
        if 98 in touched and self.table[98] == 0:
            self.watchdog_tripped = False


# --- faults -----------------------------------------------------------------------------

FAULT_KINDS = ("drop", "crc", "late", "vanish", "overload")


@dataclass
class Fault:
    """One injected fault. ``ids=None`` means every servo.

    * ``drop``: the reply is not sent (the instruction is still executed).
    * ``crc``: the reply is sent with a corrupted CRC.
    * ``late``: the reply is sent ``delay_ms`` late (the bus is busy meanwhile).
    * ``vanish``: the servo falls off the bus (cable/power lost): it stops answering and
      executing, and its torque is off; ``back_after`` packets later it returns as after a
      power cycle (RAM defaults, torque off).
    * ``overload``: Hardware Error Status bit 5 (overload) is set, torque goes off and every
      status packet carries the alert bit 0x80, until a REBOOT.

    A fault is eligible once the servo has seen more than ``after`` instruction packets;
    each eligible reply (or, for vanish/overload, each eligible packet) triggers it with
    probability ``p``; at most ``count`` injections (``None``: unlimited).
    """

    kind: str
    ids: frozenset[int] | None = None
    p: float = 1.0
    after: int = 0
    count: int | None = None
    delay_ms: float = 60.0
    back_after: int | None = None
    injected: int = 0
    rng: random.Random = field(default_factory=random.Random, repr=False)

    def eligible(self, servo_id: int, seen: int) -> bool:
        if self.ids is not None and servo_id not in self.ids:
            return False
        if seen <= self.after or (self.count is not None and self.injected >= self.count):
            return False
        return self.p >= 1.0 or self.rng.random() < self.p

    def describe(self) -> str:
        who = "all servos" if self.ids is None else "ID " + "+".join(map(str, sorted(self.ids)))
        extra = f", {self.delay_ms:g} ms" if self.kind == "late" else ""
        cnt = "" if self.count is None else f", at most {self.count}×"
        return f"{self.kind} on {who} after {self.after} packets, p={self.p:g}{cnt}{extra}"


def parse_faults(text: str | list[str] | tuple[str, ...] | None, seed: int = 0) -> list[Fault]:
    """Parse ``KIND[:key=value,...][;KIND...]``.

    Keys: ``id`` (``3`` or ``2+3``; default all), ``p`` (probability, default 1),
    ``after`` (packets seen before it can fire, default 0), ``count`` (max injections;
    default unlimited, 1 for vanish/overload), ``delay_ms`` (late, default 60),
    ``back_after`` (vanish: packets until it returns). Examples::

        drop:id=3,p=0.2            every reply of servo 3 lost with probability 0.2
        crc:id=2,after=30,count=1  one corrupted reply of servo 2 after 30 packets
        late:delay_ms=50,after=40,count=2
        vanish:id=4,after=25       servo 4 falls off the bus for good
        overload:id=2,after=40     servo 2 reports an overload and drops torque
    """
    if not text:
        return []
    specs = [text] if isinstance(text, str) else list(text)
    items = [s.strip() for spec in specs for s in spec.split(";") if s.strip()]
    faults = []
    for i, item in enumerate(items):
        kind, _, rest = item.partition(":")
        kind = kind.strip().lower()
        if kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault {kind!r} in {item!r}; choose from {', '.join(FAULT_KINDS)}")
        f = Fault(kind, count=1 if kind in ("vanish", "overload") else None,
                  rng=random.Random(f"{seed}:{i}:{kind}"))
        for kv in filter(None, (s.strip() for s in rest.split(","))):
            key, eq, value = kv.partition("=")
            key = key.strip().lower()
            if not eq:
                raise ValueError(f"fault option {kv!r} in {item!r} is not key=value")
            try:
                if key in ("id", "ids"):
                    f.ids = None if value in ("*", "all") else frozenset(int(v) for v in value.split("+"))
                elif key == "p":
                    f.p = float(value)
                    if not 0.0 <= f.p <= 1.0:
                        raise ValueError("p must be in [0, 1]")
                elif key == "after":
                    f.after = int(value)
                elif key == "count":
                    f.count = None if value in ("inf", "none") else int(value)
                elif key in ("delay_ms", "delay"):
                    f.delay_ms = float(value)
                elif key == "back_after":
                    f.back_after = int(value)
                else:
                    raise ValueError(f"unknown key {key!r}")
            except ValueError as exc:
                raise ValueError(f"bad fault option {kv!r} in {item!r}: {exc}") from None
        faults.append(f)
    return faults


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
            q0 = [PINCHERX_SLEEP[i] if i < len(PINCHERX_SLEEP) else 0.0 for i in range(len(ids))]
        if len(q0) != len(ids):
            raise ValueError(f"q0 has {len(q0)} angles for {len(ids)} servos")
        self.servos: list[EmulatedServo] = []
        for k, (dxl_id, q) in enumerate(zip(ids, q0)):
            eeprom = {}
            if preset == "pincherx":
                eeprom.update(PINCHERX_COMMON)
                eeprom.update(PINCHERX_EEPROM.get(k + 1, {}))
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
            return self.servo(dxl_id).table[64]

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
            try:
                ready, _, _ = select.select([master], [], [], 0.005)
            except (OSError, ValueError):
                break
            now = time.monotonic()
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
        return 20 * (s.table[98] if s.table[98] != 0xFF else 0)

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
                s.table[64] = 0  # power lost: the motor is free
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
                return [r for r in replies if r[0].table[68] >= 1] if unicast else []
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
                return [r for r in replies if r[0].table[68] >= 2] if unicast else []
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
                    if s.table[68] < 1:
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
        delay = 2e-6 * s.table[9]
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
        if delay > 0:
            time.sleep(delay)
        try:
            os.write(self._master, reply)
            self.stats["replies"] += 1
        except OSError:
            pass

    def summary(self) -> str:
        torque = ", ".join(f"{s.id}:{s.table[64]}" for s in self.servos)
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

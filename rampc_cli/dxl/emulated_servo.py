"""One emulated XL430-W250: the control table of :mod:`rampc_cli.dxl.xl430` served with
the access rules of a real servo, on top of :class:`rampc_cli.dxl.servo.ServoModel`.

Writing EEPROM while Torque Enable (64) is 1 → ERR 0x07 (access error), as a real servo
does; writing a read-only field → 0x07; a value out of range → 0x04; a goal outside
Min/Max Position Limit (52/48) → 0x06. Goal Position (116) drives the profile generator
with Profile Velocity (112) / Acceleration (108); Present Position (132), Present Velocity
(128), Moving (122) and Realtime Tick (120) are refreshed before every read. With torque
off the horn does not move (there is no gravity model: a real PincherX sags). Homing
Offset (20) is added to the reported position. Bus Watchdog (98, unit 20 ms): with torque
on and no instruction packet for longer than the set time, the servo stops where it is
(holds, torque stays on), 98 reads 255 (−1) and goal writes are refused with ERR 0x04
until 98 is written 0.
"""

from __future__ import annotations

import time

from rampc_cli.dxl import protocol as dxl
from rampc_cli.dxl import xl430 as xl
from rampc_cli.dxl.servo import ServoModel
from rampc_cli.dxl.xl430 import (
    ADDR,
    INDIRECT,
    RAD_PER_TICK,
    REG,
    TABLE,
    TABLE_SIZE,
    VEL_UNIT,
    WATCHDOG_ERROR,
    WATCHDOG_UNIT_MS,
    rad_to_ticks,
    ticks_to_rad,
)


def _span(r) -> set[int]:
    """The byte addresses of a field."""
    return set(range(r.addr, r.addr + r.size))


def _ro_mask() -> bytearray:
    """Per-byte access: 0 reserved, 1 read-only, 2 EEPROM, 3 RAM."""
    code = {"R": 1, "E": 2, "W": 3}
    mask = bytearray(TABLE_SIZE)
    for r in TABLE:
        for a in range(r.addr, r.addr + r.size):
            mask[a] = code[r.access]
    for a in INDIRECT:  # indirect address / data: RAM storage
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
        return self.table[xl.ID]

    @property
    def torque(self) -> bool:
        return bool(self.table[xl.TORQUE.addr])

    def _load_defaults(self, dxl_id: int, eeprom_too: bool) -> None:
        for r in TABLE:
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
        wd = self.table[xl.WATCHDOG.addr]
        if (self.torque and not self.watchdog_tripped and 0 < wd <= 127
                and now - self.t_last_packet > wd * WATCHDOG_UNIT_MS / 1000):
            self.watchdog_tripped = True
            self.table[xl.WATCHDOG.addr] = WATCHDOG_ERROR  # -1: Bus Watchdog Error
            # stop here: profile velocity/acceleration applied as 0 (immediate stop)
            self.model.goal = self.model.q_profile
            self.model.v_profile = 0.0
            self.set("Goal Position", self._q_to_ticks(self.model.goal))
            return True
        return False

    def hardware_fault(self, bits: int) -> None:
        """A hardware error (e.g. overload): torque off, alert bit on every status."""
        self.table[xl.HW_ERROR.addr] |= bits
        self.table[xl.TORQUE.addr] = 0
        self.model.goal = self.model.q_profile = self.model.q
        self.model.v_profile = 0.0

    def reboot(self) -> None:
        """Power cycle / REBOOT: RAM back to defaults, errors cleared, horn where it is."""
        self._load_defaults(self.id, eeprom_too=False)
        self.watchdog_tripped = False
        self.t_boot = self.clock()

    @property
    def alert(self) -> int:
        return dxl.ERR_ALERT if self.table[xl.HW_ERROR.addr] else 0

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
        regs = [r for r in TABLE if r.addr < end and r.addr + r.size > addr]
        for r in regs:
            if r.access == "R":
                continue
            value = int.from_bytes(new[r.addr:r.addr + r.size], "little", signed=r.signed)
            if r.addr == xl.WATCHDOG.addr and self.watchdog_tripped and value != 0:
                return dxl.ERR_DATA_RANGE | self.alert
            if r.addr in (xl.GOAL_PWM.addr, xl.GOAL_VEL.addr, xl.GOAL_POS.addr) and self.watchdog_tripped:
                return dxl.ERR_DATA_RANGE | self.alert
            if r.lo is not None and not (r.lo <= value <= r.hi):
                if r.addr != 116:
                    return dxl.ERR_DATA_RANGE | self.alert
            if r.addr == xl.OPERATING_MODE.addr and value not in xl.OPERATING_MODES:
                return dxl.ERR_DATA_RANGE | self.alert
            if r.addr == xl.GOAL_POS.addr and self.get("Operating Mode") == xl.POSITION_MODE:
                lo = int.from_bytes(new[xl.MIN_POS.addr:xl.MIN_POS.addr + 4], "little")
                hi = int.from_bytes(new[xl.MAX_POS.addr:xl.MAX_POS.addr + 4], "little")
                if not (lo <= value <= hi):
                    return dxl.ERR_DATA_LIMIT | self.alert
            if r.addr == xl.TORQUE.addr and value == 1 and self.table[xl.HW_ERROR.addr]:
                return dxl.ERR_RESULT_FAIL | self.alert  # no torque while a hardware error stands
        was_torque = self.torque
        old_goal = self.get("Goal Position")
        self.table[:] = new
        self._side_effects(addr, end, was_torque, old_goal)
        return self.alert

    def _side_effects(self, addr: int, end: int, was_torque: bool, old_goal: int) -> None:
        touched = set(range(addr, end))
        m = self.model
        if touched & (_span(xl.PROFILE_ACC) | _span(xl.PROFILE_VEL)):
            m.set_profile(self.get("Profile Velocity"), self.get("Profile Acceleration"))
        if xl.TORQUE.addr in touched and self.torque and not was_torque:
            # torque on: the profile starts from where the horn is, toward Goal Position
            m.q_profile, m.v_profile = m.q, 0.0
            m.set_goal(self._ticks_to_q(self.get("Goal Position")))
        if xl.TORQUE.addr in touched and was_torque and not self.torque:
            m.goal = m.q_profile = m.q
            m.v_profile = 0.0
        if touched & _span(xl.GOAL_POS) and self.torque:
            m.set_goal(self._ticks_to_q(self.get("Goal Position")))
        if xl.WATCHDOG.addr in touched and self.table[xl.WATCHDOG.addr] == 0:
            self.watchdog_tripped = False

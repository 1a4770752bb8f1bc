"""The DYNAMIXEL XL430-W250: its control table and units, in ONE place.

Used by the ``dynamixel`` backend (addresses it reads and writes) and by the servo-bus
emulator (the full table it serves). Addresses, sizes, access and initial values:
XL430-W250 e-manual (control table); addresses and sizes also match
``dynamixel_easy_sdk/control_table/xl430_w250.model``. Multi-byte fields are little-endian.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MODEL_NUMBER = 1060  # XL430-W250
FIRMWARE = 52
TABLE_SIZE = 662  # up to the end of the indirect data region (not mapped, plain storage)

# --- units ------------------------------------------------------------------------------------
TICKS_PER_REV = 4096
RAD_PER_TICK = 2 * math.pi / TICKS_PER_REV
CENTER_TICK = 2048  # 0 rad
VEL_UNIT = 0.229 * 2 * math.pi / 60  # rad/s per Profile Velocity (112) unit
ACC_UNIT = 214.577 * 2 * math.pi / 3600  # rad/s² per Profile Acceleration (108) unit
WATCHDOG_UNIT_MS = 20  # Bus Watchdog (98)
RETURN_DELAY_UNIT_S = 2e-6  # Return Delay Time (9)
V_NO_LIMIT = 6.28  # rad/s, the no-load speed at 12 V (≈ 60 rev/min): Profile Velocity 0
A_NO_LIMIT = 1e3  # rad/s²: Profile Acceleration 0


def rad_to_ticks(q: float) -> int:
    return int(round(q / RAD_PER_TICK)) + CENTER_TICK


def ticks_to_rad(t: int) -> float:
    return (t - CENTER_TICK) * RAD_PER_TICK


@dataclass(frozen=True)
class Reg:
    """One control-table field."""

    addr: int
    size: int
    name: str
    access: str  # "R" read-only, "E" EEPROM (writable with torque off), "W" RAM read-write
    default: int = 0
    lo: int | None = None
    hi: int | None = None
    signed: bool = False


TABLE = [
    Reg(0, 2, "Model Number", "R", MODEL_NUMBER),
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
REG = {r.addr: r for r in TABLE}
ADDR = {r.name: r.addr for r in TABLE}
INDIRECT = range(168, TABLE_SIZE)  # indirect address / data: RAM storage

# The fields the backend uses, by name (address and size from the one table above).
MODEL = REG[ADDR["Model Number"]]
RETURN_DELAY = REG[ADDR["Return Delay Time"]]
DRIVE_MODE = REG[ADDR["Drive Mode"]]
OPERATING_MODE = REG[ADDR["Operating Mode"]]
HOMING_OFFSET = REG[ADDR["Homing Offset"]]
MAX_POS = REG[ADDR["Max Position Limit"]]
MIN_POS = REG[ADDR["Min Position Limit"]]
TORQUE = REG[ADDR["Torque Enable"]]
STATUS_RETURN = REG[ADDR["Status Return Level"]]
HW_ERROR = REG[ADDR["Hardware Error Status"]]
WATCHDOG = REG[ADDR["Bus Watchdog"]]
GOAL_PWM = REG[ADDR["Goal PWM"]]
GOAL_VEL = REG[ADDR["Goal Velocity"]]
PROFILE_ACC = REG[ADDR["Profile Acceleration"]]
PROFILE_VEL = REG[ADDR["Profile Velocity"]]
GOAL_POS = REG[ADDR["Goal Position"]]
PRESENT_POS = REG[ADDR["Present Position"]]
FIRMWARE_VERSION = REG[ADDR["Firmware Version"]]
VOLTAGE = REG[ADDR["Present Input Voltage"]]  # 0.1 V
TEMPERATURE = REG[ADDR["Present Temperature"]]  # °C
VOLT_UNIT = 0.1  # V per Present Input Voltage (144) unit
ID = ADDR["ID"]
POSITION_MODE = 3  # Operating Mode (11): position control
OPERATING_MODES = (0, 1, 3, 4, 5, 16)  # current, velocity, position, extended position, current-based position, PWM
WATCHDOG_ERROR = 0xFF  # Bus Watchdog (98) reads -1 after it tripped

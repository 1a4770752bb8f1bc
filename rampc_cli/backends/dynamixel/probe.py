"""``rampc probe``: the read-only bus check of the ``dynamixel`` backend, on its own.

Opens the port, pings every servo of ``backend.ids`` and reads, per servo, what the
SDK gives: Model Number, Firmware Version, Torque Enable, Hardware Error Status,
Operating Mode, Present Input Voltage (0.1 V), Present Temperature (°C) and Present
Position; then runs the start-up check of a run (:func:`~rampc_cli.backends.dynamixel.safety.check_servos`:
model, mode, drive direction, no hardware error, position limits) and the start pose
(:func:`~rampc_cli.backends.dynamixel.safety.check_pose`). Nothing is written: torque stays
as it is, nothing moves, no run directory is made.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from rampc_cli.backends.dynamixel.arming import HardwareError, load_sdk
from rampc_cli.backends.dynamixel.bus import Bus
from rampc_cli.backends.dynamixel.safety import check_pose, check_servos, joint_limits
from rampc_cli.dxl import pincherx as px
from rampc_cli.dxl import xl430 as xl
from rampc_cli.dxl.protocol import describe_hw_error


@dataclass
class ServoProbe:
    """What one servo answered (``None``: no answer to that read)."""

    id: int
    joint: str
    answered: bool
    model: int | None = None
    firmware: int | None = None
    torque: int | None = None
    hw_error: int | None = None
    mode: int | None = None
    voltage: float | None = None  # V
    temperature: int | None = None  # °C
    position: float | None = None  # rad

    def line(self) -> str:
        """``servo 1 waist: model 1060 (XL430-W250), firmware 52, torque off, …``."""
        if not self.answered:
            return f"servo {self.id} {self.joint}: no answer"

        def fmt(v, text):
            return "?" if v is None else text

        model = fmt(self.model, f"model {self.model}"
                    + (" (XL430-W250)" if self.model == xl.MODEL_NUMBER else ""))
        hw = fmt(self.hw_error, "no hardware error" if not self.hw_error
                 else f"hardware error {describe_hw_error(self.hw_error)} (0x{self.hw_error or 0:02X})")
        return (f"servo {self.id} {self.joint}: {model}, firmware {fmt(self.firmware, self.firmware)}, "
                f"torque {fmt(self.torque, 'on' if self.torque else 'off')}, "
                f"operating mode {fmt(self.mode, self.mode)}, {hw}, "
                f"{fmt(self.voltage, f'{self.voltage:.1f} V')}, "
                f"{fmt(self.temperature, f'{self.temperature} °C')}, "
                f"position {fmt(self.position, f'{self.position:.3f} rad')}")


@dataclass
class ProbeReport:
    """The probe of one bus: its servos, the run's start-up check and the gripper position."""

    port: str
    baud_rate: int
    servos: list[ServoProbe] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # the start-up check's findings
    gripper: list[float] | None = None  # mm, FK of the present arm joints

    @property
    def ok(self) -> bool:
        """Every servo answered and the start-up check of a run passes."""
        return all(s.answered for s in self.servos) and not self.problems

    def as_dict(self) -> dict:
        """JSON-able (``rampc probe --format json``)."""
        return {**asdict(self), "ok": self.ok}


def _reg(bus: Bus, i: int, reg) -> int | None:
    try:
        return bus.read(i, reg.addr, reg.size)[0]
    except HardwareError:
        return None


def probe(cfg, plant) -> ProbeReport:
    """Probe the bus of ``cfg`` (a ``DynamixelConfig``) for ``plant`` (``pincherx``).
    :class:`HardwareError` (one line) when the port cannot be opened."""

    def fault(reason: str):
        raise HardwareError(reason)

    sdk = load_sdk()
    report = ProbeReport(cfg.port, cfg.baud_rate)
    bus = Bus.open(sdk, cfg.port, cfg.baud_rate, cfg.ids, cfg.retries, on_fault=fault,
                   warn=lambda message: None)
    try:
        for i in cfg.ids:
            for _ in range(cfg.retries + 1):
                model, comm, _ = bus.ping(i)
                if comm == sdk.COMM_SUCCESS:
                    break
            s = ServoProbe(i, px.JOINT_OF.get(i, f"id{i}"), comm == sdk.COMM_SUCCESS)
            if s.answered:
                s.model = model
                s.firmware = _reg(bus, i, xl.FIRMWARE_VERSION)
                s.torque = _reg(bus, i, xl.TORQUE)
                s.hw_error = _reg(bus, i, xl.HW_ERROR)
                s.mode = _reg(bus, i, xl.OPERATING_MODE)
                volts = _reg(bus, i, xl.VOLTAGE)
                s.voltage = None if volts is None else round(volts * xl.VOLT_UNIT, 1)
                s.temperature = _reg(bus, i, xl.TEMPERATURE)
                ticks = _reg(bus, i, xl.PRESENT_POS)
                s.position = None if ticks is None else xl.ticks_to_rad(ticks)
            report.servos.append(s)
        try:
            tick_limits, events = check_servos(bus, cfg)
            report.problems += [m for level, m in events if level != "info"]
            lower, upper = joint_limits(plant, cfg)
            for k, i in enumerate(cfg.ids[:4]):
                lo, hi = tick_limits[i]
                lower[k], upper[k] = max(lower[k], xl.ticks_to_rad(lo)), min(upper[k], xl.ticks_to_rad(hi))
            q = np.array([np.nan if s.position is None else s.position for s in report.servos[:4]])
            if np.all(np.isfinite(q)):
                report.gripper = [round(float(v), 1) for v in plant.arm.fk(q)]
                check_pose(q, "is", lower, upper, plant.arm.fk, plant.workspace)
        except HardwareError as exc:
            report.problems.append(str(exc))
    finally:
        bus.close()
    return report

"""DYNAMIXEL Protocol 2.0: framing, CRC-16, byte stuffing, instruction and status packets.

Pure Python, no SDK: the servo-bus emulator (:mod:`rampc_cli.dxl.emulator`) speaks it, and the
tests check it against checksums worked by hand. Source: ROBOTIS e-manual, "DYNAMIXEL
Protocol 2.0" and "CRC calculation" (emanual.robotis.com/docs/en/dxl/protocol2/,
/docs/en/dxl/crc/); checked against dynamixel-sdk 4.1.0 (``Protocol2PacketHandler``).

Packet layout (every multi-byte field little-endian)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | params… | CRC_L CRC_H

``LEN`` counts INST + params + CRC *after* stuffing. A status packet has ``INST = 0x55``
followed by an ``ERR`` byte, then its params. The CRC is CRC-16 with polynomial 0x8005,
init 0, not reflected, no final XOR (CRC-16/BUYPASS), over every byte from the header to
the last param, after stuffing.

**Byte stuffing**: inside INST + params, every ``FF FF FD`` is followed by an extra ``FD``,
so the header can never appear inside a packet; the receiver drops the ``FD`` after each
``FF FF FD``.

Note (found while testing): dynamixel-sdk 4.1.0's ``txPacket`` discards the stuffed copy
that ``addStuffing`` returns, so the Python SDK sends instruction packets *unstuffed*
(LEN and CRC of the unstuffed bytes). :class:`Deframer` therefore parses by length once
it has a header, and checks the CRC over the bytes as received, so both forms are read.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 0xFC

# Instructions
PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
FACTORY_RESET = 0x06
REBOOT = 0x08
CLEAR = 0x10
STATUS = 0x55
SYNC_READ = 0x82
SYNC_WRITE = 0x83
FAST_SYNC_READ = 0x8A
BULK_READ = 0x92
BULK_WRITE = 0x93

INSTRUCTION_NAMES = {
    PING: "PING", READ: "READ", WRITE: "WRITE", REG_WRITE: "REG_WRITE", ACTION: "ACTION",
    FACTORY_RESET: "FACTORY_RESET", REBOOT: "REBOOT", CLEAR: "CLEAR", STATUS: "STATUS",
    SYNC_READ: "SYNC_READ", SYNC_WRITE: "SYNC_WRITE", FAST_SYNC_READ: "FAST_SYNC_READ",
    BULK_READ: "BULK_READ", BULK_WRITE: "BULK_WRITE",
}

# Status ERR byte: a number in bits 0-6, bit 7 = hardware alert (see Hardware Error Status)
ERR_NONE = 0x00
ERR_RESULT_FAIL = 0x01
ERR_INSTRUCTION = 0x02
ERR_CRC = 0x03
ERR_DATA_RANGE = 0x04
ERR_DATA_LENGTH = 0x05
ERR_DATA_LIMIT = 0x06
ERR_ACCESS = 0x07
ERR_ALERT = 0x80

ERROR_NAMES = {
    ERR_RESULT_FAIL: "result fail", ERR_INSTRUCTION: "instruction error", ERR_CRC: "CRC error",
    ERR_DATA_RANGE: "data range error", ERR_DATA_LENGTH: "data length error",
    ERR_DATA_LIMIT: "data limit error", ERR_ACCESS: "access error",
}

# Hardware Error Status (control table address 70), XL430-W250 e-manual
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20

HW_ERROR_NAMES = {
    HW_INPUT_VOLTAGE: "input voltage error", HW_OVERHEATING: "overheating error",
    HW_ENCODER: "motor encoder error", HW_ELECTRICAL_SHOCK: "electrical shock error",
    HW_OVERLOAD: "overload error",
}


def describe_error(err: int) -> str:
    """Human text for a status ERR byte (``''`` when 0)."""
    parts = []
    num = err & 0x7F
    if num:
        parts.append(ERROR_NAMES.get(num, f"unknown error 0x{num:02X}"))
    if err & ERR_ALERT:
        parts.append("hardware alert (read Hardware Error Status, address 70)")
    return ", ".join(parts)


def describe_hw_error(bits: int) -> str:
    names = [name for bit, name in HW_ERROR_NAMES.items() if bits & bit]
    return ", ".join(names) if names else "none"


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else c << 1
        table.append(c & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: bytes | bytearray | list[int], crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, no reflection, no final XOR)."""
    t = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) ^ t[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert ``FD`` after every ``FF FF FD`` in INST + params (the header never appears)."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            # the byte just appended completes FF FF FD: escape it (a stuffed FD never
            # starts a new match because out[-3:] is then FF FD FD)
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Drop the ``FD`` that follows every ``FF FF FD`` (inverse of :func:`stuff`)."""
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        b = body[i]
        out.append(b)
        if (b == 0xFD and i + 1 < n and body[i + 1] == 0xFD and len(out) >= 3
                and out[-3] == 0xFF and out[-2] == 0xFF):
            i += 1  # skip the stuffing byte
        i += 1
    return bytes(out)


def _frame(dxl_id: int, body: bytes) -> bytes:
    body = stuff(body)
    head = HEADER + bytes([dxl_id & 0xFF]) + struct.pack("<H", len(body) + 2)
    pkt = head + body
    return pkt + struct.pack("<H", crc16(pkt))


def instruction_packet(dxl_id: int, inst: int, params: bytes = b"") -> bytes:
    """A complete, stuffed instruction packet."""
    return _frame(dxl_id, bytes([inst]) + bytes(params))


def status_packet(dxl_id: int, error: int = 0, params: bytes = b"") -> bytes:
    """A complete, stuffed status packet (INST 0x55, ERR, params)."""
    return _frame(dxl_id, bytes([STATUS, error & 0xFF]) + bytes(params))


# --- params of the common instructions -------------------------------------------------

def ping_params() -> bytes:
    return b""


def read_params(address: int, length: int) -> bytes:
    return struct.pack("<HH", address, length)


def write_params(address: int, data: bytes) -> bytes:
    return struct.pack("<H", address) + bytes(data)


def sync_read_params(address: int, length: int, ids) -> bytes:
    return struct.pack("<HH", address, length) + bytes(ids)


def sync_write_params(address: int, length: int, data_by_id: dict[int, bytes]) -> bytes:
    out = bytearray(struct.pack("<HH", address, length))
    for dxl_id, data in data_by_id.items():
        if len(data) != length:
            raise ValueError(f"sync write: ID {dxl_id} has {len(data)} bytes, expected {length}")
        out.append(dxl_id)
        out += data
    return bytes(out)


def parse_read(params: bytes) -> tuple[int, int]:
    if len(params) != 4:
        raise ValueError("READ needs 4 params: address(2) length(2)")
    return struct.unpack("<HH", params)


def parse_write(params: bytes) -> tuple[int, bytes]:
    if len(params) < 3:
        raise ValueError("WRITE needs an address(2) and at least one data byte")
    return struct.unpack("<H", params[:2])[0], bytes(params[2:])


def parse_sync_read(params: bytes) -> tuple[int, int, list[int]]:
    if len(params) < 5:
        raise ValueError("SYNC_READ needs address(2) length(2) and at least one ID")
    address, length = struct.unpack("<HH", params[:4])
    return address, length, list(params[4:])


def parse_sync_write(params: bytes) -> tuple[int, int, dict[int, bytes]]:
    if len(params) < 4:
        raise ValueError("SYNC_WRITE needs address(2) length(2)")
    address, length = struct.unpack("<HH", params[:4])
    rest = params[4:]
    if length == 0 or len(rest) % (length + 1):
        raise ValueError(f"SYNC_WRITE data is not a whole number of [ID + {length} bytes] blocks")
    blocks = {}
    for i in range(0, len(rest), length + 1):
        blocks[rest[i]] = bytes(rest[i + 1:i + 1 + length])
    return address, length, blocks


def ping_status_params(model: int, firmware: int) -> bytes:
    return struct.pack("<HB", model, firmware)


# --- receiving ------------------------------------------------------------------------

@dataclass
class Packet:
    """A received packet. For a status packet ``inst == STATUS`` and ``error`` is set."""

    id: int
    inst: int
    params: bytes = b""
    error: int | None = None
    crc_ok: bool = True
    raw: bytes = field(default=b"", repr=False)

    @property
    def is_status(self) -> bool:
        return self.inst == STATUS


def parse_packet(raw: bytes) -> Packet:
    """Parse one complete packet (header to CRC); raises ValueError when malformed."""
    if len(raw) < 10 or raw[:4] != HEADER:
        raise ValueError("not a Protocol 2.0 packet (too short or no FF FF FD 00 header)")
    length = struct.unpack("<H", raw[5:7])[0]
    if len(raw) != 7 + length or length < 3:
        raise ValueError(f"length field {length} does not match the {len(raw)}-byte packet")
    crc_ok = crc16(raw[:-2]) == struct.unpack("<H", raw[-2:])[0]
    body = unstuff(raw[7:-2])
    inst = body[0]
    if inst == STATUS:
        if len(body) < 2:
            raise ValueError("status packet without an ERR byte")
        return Packet(raw[4], inst, body[2:], body[1], crc_ok, bytes(raw))
    return Packet(raw[4], inst, body[1:], None, crc_ok, bytes(raw))


def status_fits(data, length: int) -> bool:
    """Whether a status packet's data is the ``length`` bytes the read asked for. The SDK
    returns the first status packet with the right ID: a late reply to an earlier
    instruction (a write's status carries no data, a sync read's 4 bytes) can arrive in its
    place and must be refused, never indexed or taken as the value."""
    return data is not None and len(data) == length


class Deframer:
    """Incremental receiver: ``feed(bytes)`` returns the complete packets found.

    Garbage before a header is skipped; a header followed by ``FD`` (a stuffed
    ``FF FF FD FD`` inside a packet) is not a header. Packets with a wrong CRC are
    returned with ``crc_ok=False`` (a servo answers those with ERR 0x03)."""

    MAX_LEN = 1024

    def __init__(self):
        self.buf = bytearray()
        self.skipped = 0

    def feed(self, data: bytes) -> list[Packet]:
        self.buf += data
        out = []
        buf = self.buf
        while True:
            i = buf.find(b"\xff\xff\xfd")
            while i >= 0 and i + 3 < len(buf) and buf[i + 3] != 0x00:
                i = buf.find(b"\xff\xff\xfd", i + 1)
            if i < 0:
                keep = 2 if buf.endswith(b"\xff\xff") else 1 if buf.endswith(b"\xff") else 0
                self.skipped += len(buf) - keep
                del buf[:len(buf) - keep]
                break
            if i:
                self.skipped += i
                del buf[:i]
            if len(buf) < 7:
                break
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > self.MAX_LEN:
                self.skipped += 1
                del buf[:1]
                continue
            if len(buf) < 7 + length:
                break
            raw = bytes(buf[:7 + length])
            del buf[:7 + length]
            try:
                out.append(parse_packet(raw))
            except ValueError:
                self.skipped += len(raw)
        return out

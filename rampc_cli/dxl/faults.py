"""Faults the servo-bus emulator injects (``rampc emulate pincherx --faults``),
deterministic for a given seed."""

from __future__ import annotations

import random
from dataclasses import dataclass, field

FAULT_KINDS = ("drop", "crc", "late", "vanish", "overload")


@dataclass
class Fault:
    """One injected fault. ``ids=None`` means every servo.

    * ``drop``: the reply is not sent (the instruction is still executed).
    * ``crc``: the reply is sent with a corrupted CRC.
    * ``late``: the reply is sent ``delay_ms`` late (later replies queue behind it); the
      instruction itself is executed on arrival, and so are the ones that follow.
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


MAX_DELAY_MS = 60_000.0  # a reply a minute late is a servo that does not answer
MAX_ID = 0xFC  # Protocol 2.0: IDs 0-252 (253-255 are reserved and the broadcast ID)
ONLY_FOR = {"delay_ms": ("late",), "back_after": ("vanish",)}


def parse_faults(text: str | list[str] | tuple[str, ...] | None, seed: int = 0,
                 known_ids=None) -> list[Fault]:
    """Parse ``KIND[:key=value,...][;KIND...]``, checked as strictly as a scenario: a
    malformed spec raises ValueError with one line naming the item and the key.

    Keys: ``id`` (``3`` or ``2+3``; default all; each one of ``known_ids`` when given, else
    0-252), ``p`` (probability in [0, 1], default 1), ``after`` (packets seen before it can
    fire, ≥ 0, default 0), ``count`` (max injections ≥ 1; default unlimited, 1 for
    vanish/overload), ``delay_ms`` (late only: 0 < delay ≤ 60 000, default 60),
    ``back_after`` (vanish only: packets until it returns, ≥ 1). A key given twice is
    refused. Examples::

        drop:id=3,p=0.2            every reply of servo 3 lost with probability 0.2
        crc:id=2,after=30,count=1  one corrupted reply of servo 2 after 30 packets
        late:delay_ms=50,after=40,count=2
        vanish:id=4,after=25       servo 4 falls off the bus for good
        overload:id=2,after=40     servo 2 reports an overload and drops torque
    """
    import math

    if not text:
        return []
    specs = [text] if isinstance(text, str) else list(text)
    items = [s.strip() for spec in specs for s in spec.split(";") if s.strip()]
    known = None if known_ids is None else frozenset(known_ids)
    faults = []
    for i, item in enumerate(items):
        kind, _, rest = item.partition(":")
        kind = kind.strip().lower()
        if kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault {kind!r} in {item!r}; choose from {', '.join(FAULT_KINDS)}")
        f = Fault(kind, count=1 if kind in ("vanish", "overload") else None,
                  rng=random.Random(f"{seed}:{i}:{kind}"))
        seen = set()
        for kv in filter(None, (s.strip() for s in rest.split(","))):
            key, eq, value = kv.partition("=")
            key, value = key.strip().lower(), value.strip()
            key = {"ids": "id", "delay": "delay_ms"}.get(key, key)
            if not eq:
                raise ValueError(f"fault option {kv!r} in {item!r} is not key=value")
            try:
                if key in seen:
                    raise ValueError(f"{key} given twice")
                seen.add(key)
                if key in ONLY_FOR and kind not in ONLY_FOR[key]:
                    raise ValueError(f"{key} applies only to {' and '.join(ONLY_FOR[key])} faults, not {kind}")
                if key == "id":
                    if value in ("*", "all"):
                        f.ids = None
                    else:
                        ids = [int(v) for v in value.split("+")]
                        allowed = known if known is not None else range(MAX_ID + 1)
                        bad = [v for v in ids if v not in allowed]
                        if bad:
                            where = (f"the emulated servos are {'+'.join(map(str, sorted(known)))}"
                                     if known is not None else f"IDs are 0-{MAX_ID}")
                            raise ValueError(f"no servo with id {'+'.join(map(str, bad))} ({where})")
                        f.ids = frozenset(ids)
                elif key == "p":
                    f.p = float(value)
                    if not 0.0 <= f.p <= 1.0:
                        raise ValueError("p must be in [0, 1]")
                elif key == "after":
                    f.after = int(value)
                    if f.after < 0:
                        raise ValueError("after must be ≥ 0 packets")
                elif key == "count":
                    f.count = None if value in ("inf", "none") else int(value)
                    if f.count is not None and f.count < 1:
                        raise ValueError("count must be ≥ 1 (or inf)")
                elif key == "delay_ms":
                    f.delay_ms = float(value)
                    if not (math.isfinite(f.delay_ms) and 0.0 < f.delay_ms <= MAX_DELAY_MS):
                        raise ValueError(f"delay_ms must be in (0, {MAX_DELAY_MS:g}] ms")
                elif key == "back_after":
                    f.back_after = int(value)
                    if f.back_after < 1:
                        raise ValueError("back_after must be ≥ 1 packet")
                else:
                    raise ValueError(f"unknown key {key!r} (keys: id, p, after, count, delay_ms, back_after)")
            except ValueError as exc:
                msg = str(exc)
                if msg.startswith("invalid literal") or msg.startswith("could not convert"):
                    msg = f"{key} needs a number"
                raise ValueError(f"bad fault option {kv!r} in {item!r}: {msg}") from None
        faults.append(f)
    return faults

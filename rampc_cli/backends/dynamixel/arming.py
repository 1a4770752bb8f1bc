"""The ``dynamixel`` backend's errors and its arming switches (``RAMPC_ARMED``,
``RAMPC_NO_WATCHDOG``, set by ``rampc run --armed`` / ``--no-watchdog``)."""

from __future__ import annotations

import os

ARMED_ENV = "RAMPC_ARMED"
NO_WATCHDOG_ENV = "RAMPC_NO_WATCHDOG"


class HardwareError(RuntimeError):
    """A hardware run could not start or had to stop; the arm was made safe first."""


class NotArmedError(HardwareError):
    """The run would move the arm but ``--armed`` (``RAMPC_ARMED=1``) was not given."""


def armed() -> bool:
    return os.environ.get(ARMED_ENV, "") == "1"


def no_watchdog() -> bool:
    """``rampc run --no-watchdog``: an armed run without the Bus Watchdog was chosen."""
    return os.environ.get(NO_WATCHDOG_ENV, "") == "1"


def load_sdk():
    """Import dynamixel_sdk lazily (it is the optional extra ``hardware``)."""
    try:
        import dynamixel_sdk
    except ImportError as exc:
        raise HardwareError(
            "the dynamixel backend needs the DYNAMIXEL SDK: pip install 'rampc[hardware]' "
            "(or pip install dynamixel-sdk)") from exc
    return dynamixel_sdk

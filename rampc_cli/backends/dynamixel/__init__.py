"""Backend ``dynamixel``: the real PincherX-100 over DYNAMIXEL servos (Protocol 2.0, U2D2).

``config`` (the scenario block), ``arming`` (errors, --armed / --no-watchdog), ``bus`` (the
``Bus``: SDK I/O with retries), ``safety`` (goal limiter, servo/pose/tracking checks),
``safe_stop`` (the ``SafeStop``: every exit, the per-servo torque check), ``backend``
(reset, the cycle, close; it owns a ``Bus`` and a ``SafeStop``). See
:mod:`rampc_cli.backends.dynamixel.backend` for the behaviour.
"""

from rampc_cli.backends.dynamixel.arming import (
    ARMED_ENV,
    NO_WATCHDOG_ENV,
    HardwareError,
    NotArmedError,
    armed,
    load_sdk,
)
from rampc_cli.backends.dynamixel.backend import DynamixelBackend
from rampc_cli.backends.dynamixel.config import DynamixelConfig
from rampc_cli.backends.dynamixel.safety import box_violation, safe_goal

__all__ = ["ARMED_ENV", "NO_WATCHDOG_ENV", "DynamixelBackend", "DynamixelConfig", "HardwareError",
           "NotArmedError", "armed", "box_violation", "load_sdk", "safe_goal"]

"""Plant ``pincherx``: the PincherX-100 arm in task space (Yang 2021 §5.3).

``kinematics`` holds the URDF arm (FK, Jacobian, least-motion IK); ``plant`` the task-space
plant and its scenario config. The manual page is :mod:`rampc_cli.plants.pincherx.plant`.
"""

from rampc_cli.plants.pincherx.kinematics import (
    JOINT_NAMES,
    SERVO_IDS,
    SLEEP_POSE,
    TABLE_5_3_LIMITS,
    URDF_LIMITS,
    WORKSPACE,
    IKStep,
    PincherArm,
    fk,
    ik_events,
    ik_step,
    joint_goal,
)
from rampc_cli.plants.pincherx.plant import PincherxConfig, PincherxPlant

__all__ = ["JOINT_NAMES", "SERVO_IDS", "SLEEP_POSE", "TABLE_5_3_LIMITS", "URDF_LIMITS", "WORKSPACE", "IKStep",
           "PincherArm", "PincherxConfig", "PincherxPlant", "fk", "ik_events", "ik_step", "joint_goal"]

"""The PincherX-100's servo bus: servo ID ↔ joint, the registers Interbotix writes, the
sleep pose — the ONE list of the arm's joints (the kinematics, both backends, the emulator
and the sinks import it).

Register values: ``interbotix_xsarm_control/config/px100.yaml``.
"""

from __future__ import annotations

JOINTS = ("waist", "shoulder", "elbow", "wrist_angle", "gripper")  # servo IDs 1..5
IDS = (1, 2, 3, 4, 5)
ARM_JOINTS = JOINTS[:4]  # the four joints the kinematics moves
ARM_IDS = IDS[:4]
SERVO_OF = dict(zip(JOINTS, IDS))
JOINT_OF = dict(zip(IDS, JOINTS))

# Sleep pose (px100.yaml sleep_positions; gripper 0), rad per ID: where the arm rests when
# powered on.
SLEEP_POSE = (0.0, -1.88, 1.5, 0.8, 0.0)

# EEPROM per ID, and the values every servo gets.
EEPROM = {
    1: {"Drive Mode": 0, "Min Position Limit": 0, "Max Position Limit": 4095},
    2: {"Drive Mode": 1, "Min Position Limit": 784, "Max Position Limit": 3265},
    3: {"Drive Mode": 1, "Min Position Limit": 671, "Max Position Limit": 3094},
    4: {"Drive Mode": 1, "Min Position Limit": 910, "Max Position Limit": 3447},
    5: {"Drive Mode": 0, "Min Position Limit": 0, "Max Position Limit": 4095},
}
COMMON = {"Baud Rate": 3, "Return Delay Time": 0, "Velocity Limit": 131}
REVERSE = tuple(bool(EEPROM[i]["Drive Mode"] & 1) for i in IDS)  # Drive Mode direction bits

"""What PX4 (main, 2026) looks like on MAVLink: identity, custom modes, type_mask, streams.

Facts from shared/reference/px4.md. Loading this module loads pymavlink's `common` dialect
in MAVLink 2 (the `mavlink` name below is that dialect module).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

mavutil.set_dialect("common")
mavlink = mavutil.mavlink

SYSID, COMPID = 1, 1  # the autopilot
COMPANION_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
GCS_SYSID, GCS_COMPID = 255, mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190

MAV_TYPE_QUADROTOR = 2
MAV_AUTOPILOT_PX4 = 12
BASE_CUSTOM, BASE_STABILIZE, BASE_ARMED = 1, 16, 128

# custom_mode = main_mode << 16 | sub_mode << 24
MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD = 3, 4, 6
SUB_AUTO_TAKEOFF, SUB_AUTO_LOITER, SUB_AUTO_LAND = 2, 3, 6
CUSTOM_POSITION = MAIN_POSCTL << 16  # 0x00030000
CUSTOM_HOLD = (MAIN_AUTO << 16) | (SUB_AUTO_LOITER << 24)  # 0x03040000
CUSTOM_OFFBOARD = MAIN_OFFBOARD << 16  # 0x00060000
CUSTOM_TAKEOFF = (MAIN_AUTO << 16) | (SUB_AUTO_TAKEOFF << 24)  # 0x02040000
CUSTOM_LAND = (MAIN_AUTO << 16) | (SUB_AUTO_LAND << 24)  # 0x06040000


def custom_mode_name(custom_mode: int) -> str:
    return {CUSTOM_POSITION: "position", CUSTOM_HOLD: "hold", CUSTOM_OFFBOARD: "offboard",
            CUSTOM_TAKEOFF: "takeoff", CUSTOM_LAND: "land"}.get(
        int(custom_mode), f"0x{int(custom_mode):08x}")


# SET_POSITION_TARGET_LOCAL_NED type_mask bits (1 = ignore that field)
TM_POS = 1 | 2 | 4
TM_VEL = 8 | 16 | 32
TM_ACC = 64 | 128 | 256
TM_FORCE = 512
TM_YAW = 1024
TM_YAW_RATE = 2048
TM_ACC_ONLY = TM_POS | TM_VEL | TM_YAW | TM_YAW_RATE  # 3135
TM_VEL_ONLY = TM_POS | TM_ACC | TM_YAW | TM_YAW_RATE  # 3527

# Commands a client expects ACKed
CMD_ARM_DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM  # 400
CMD_DO_SET_MODE = mavlink.MAV_CMD_DO_SET_MODE  # 176
CMD_SET_MESSAGE_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL  # 511
CMD_GET_MESSAGE_INTERVAL = mavlink.MAV_CMD_GET_MESSAGE_INTERVAL  # 510
CMD_REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE  # 512
CMD_REQUEST_AUTOPILOT_CAPABILITIES = mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES  # 520
CMD_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF  # 22
CMD_LAND = mavlink.MAV_CMD_NAV_LAND  # 21
FORCE_DISARM_MAGIC = 21196

ID = {
    "HEARTBEAT": mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    "ATTITUDE": mavlink.MAVLINK_MSG_ID_ATTITUDE,
    "ATTITUDE_QUATERNION": mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "LOCAL_POSITION_NED": mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "ODOMETRY": mavlink.MAVLINK_MSG_ID_ODOMETRY,
    "EXTENDED_SYS_STATE": mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "HOME_POSITION": mavlink.MAVLINK_MSG_ID_HOME_POSITION,
    "DEBUG_VECT": mavlink.MAVLINK_MSG_ID_DEBUG_VECT,
    "AUTOPILOT_VERSION": mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
    "GLOBAL_POSITION_INT": mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "GPS_RAW_INT": mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    "BATTERY_STATUS": mavlink.MAVLINK_MSG_ID_BATTERY_STATUS,
    "PING": mavlink.MAVLINK_MSG_ID_PING,
}
NAME = {v: k for k, v in ID.items()}

#: PX4's onboard (companion) link rates, Hz. DEBUG_VECT (swing angles) goes out just before
#: ODOMETRY at the same rate, so an odometry carries the swing of the same sample
ONBOARD_RATES_HZ = {"HEARTBEAT": 1.0, "SYS_STATUS": 5.0, "EXTENDED_SYS_STATE": 5.0,
                    "ATTITUDE": 100.0, "ATTITUDE_QUATERNION": 50.0, "LOCAL_POSITION_NED": 30.0,
                    "DEBUG_VECT": 30.0, "ODOMETRY": 30.0, "HOME_POSITION": 0.5,
                    # mavlink_main.cpp streams_mode_onboard; GPS_RAW_INT is "unlimited" there,
                    # i.e. every GPS update: PX4 SITL's GPS runs at 10 Hz
                    "GLOBAL_POSITION_INT": 50.0, "GPS_RAW_INT": 10.0, "BATTERY_STATUS": 0.5, "PING": 1.0}
#: a ground-station link: lighter (PX4's "normal" mode is in this range)
GCS_RATES_HZ = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0,
                "ATTITUDE": 20.0, "ATTITUDE_QUATERNION": 10.0, "LOCAL_POSITION_NED": 10.0,
                "DEBUG_VECT": 10.0, "ODOMETRY": 0.0, "HOME_POSITION": 0.5,
                # streams_mode_normal
                "GLOBAL_POSITION_INT": 5.0, "GPS_RAW_INT": 5.0, "BATTERY_STATUS": 0.5, "PING": 0.1}

SWING_NAME = "SWING"  # DEBUG_VECT name: x = swing_n, y = swing_e (rad), z = 0

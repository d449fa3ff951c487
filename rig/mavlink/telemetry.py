"""What PX4 SITL streams beyond the local frame: GPS, global position, home, battery, health.

    tel = Telemetry(Home(47.397742, 8.545594, 488.0))
    tel.build("GLOBAL_POSITION_INT", t_ns, sample, fc, commander)   # a pymavlink message
    sys_status_bits(armable=True)                                   # (present, enabled, health)

The local NED origin is home, on the ground (the rig's vehicle starts `hover_alt_m` above it,
or landed on it). Latitude/longitude come from the local position by PX4's map projection
(azimuthal equidistant about home, lib/geo: CONSTANTS_RADIUS_OF_EARTH 6371 km), altitude AMSL
= home altitude - z. The GPS is the sim's truth through the fc's sensor model (the same
estimate LOCAL_POSITION_NED reports) with a steady 3D fix, 10 satellites, HDOP 0.7, VDOP 1.0,
as PX4 SITL's simulated GPS gives. The rig has no battery model: BATTERY_STATUS reports a
nominal 4S pack voltage and "unknown" (-1) for the remaining charge and current, so a script
that prints them shows that nothing is simulated.

SYS_STATUS carries PX4's sensor bits (gyro, accel, mag, baro, GPS, the control loops, motor
outputs) present, enabled and healthy, and MAV_SYS_STATUS_PREARM_CHECK healthy while the fc
could arm (no failsafe): MAVSDK's `telemetry.health()` reads gyro/accel/mag calibration from
those bits, `is_local_position_ok` / `is_global_position_ok` from the GPS bit,
`is_home_position_ok` from HOME_POSITION, and `is_armable` from PREARM_CHECK.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rig.mavlink.px4 import mavlink

EARTH_RADIUS_M = 6371000.0  # PX4 lib/geo CONSTANTS_RADIUS_OF_EARTH
PACK_CELLS, CELL_MV = 4, 4050
SATELLITES, EPH_CM, EPV_CM = 10, 70, 100
MAV_BATTERY_TYPE_LIPO, MAV_BATTERY_CHARGE_STATE_OK = 3, 1


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL

    def global_of(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt AMSL m) of a local NED point (PX4 map_projection_reproject)."""
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        x, y = n / EARTH_RADIUS_M, e / EARTH_RADIUS_M
        c = math.hypot(x, y)
        if c < 1e-12:
            lat, lon = lat0, lon0
        else:
            sin_c, cos_c = math.sin(c), math.cos(c)
            lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
            lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
        return math.degrees(lat), math.degrees(lon), self.alt_m - d


def sys_status_bits(armable: bool) -> tuple[int, int, int]:
    """SYS_STATUS onboard_control_sensors (present, enabled, health), PX4 style."""
    A = mavlink
    sensors = (A.MAV_SYS_STATUS_SENSOR_3D_GYRO | A.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | A.MAV_SYS_STATUS_SENSOR_3D_MAG | A.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
               | A.MAV_SYS_STATUS_SENSOR_GPS
               | A.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | A.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
               | A.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | A.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
               | A.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | A.MAV_SYS_STATUS_PREARM_CHECK)
    health = sensors if armable else sensors & ~A.MAV_SYS_STATUS_PREARM_CHECK
    return sensors, sensors, health


def _e7(deg: float) -> int:
    return round(deg * 1e7)


@dataclass
class Telemetry:
    home: Home

    #: the message names this module builds
    NAMES = ("GLOBAL_POSITION_INT", "GPS_RAW_INT", "HOME_POSITION", "BATTERY_STATUS", "PING")

    def build(self, name: str, t_ns: int, sample: Any, ping_seq: int = 0) -> Any | None:
        A = mavlink
        ms = (t_ns // 1_000_000) & 0xFFFFFFFF
        us = t_ns // 1000
        h = self.home
        if name == "HOME_POSITION":
            return A.MAVLink_home_position_message(_e7(h.lat_deg), _e7(h.lon_deg), round(h.alt_m * 1000),
                                                   0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, us)
        if name == "BATTERY_STATUS":
            cells = [CELL_MV] * PACK_CELLS + [0xFFFF] * (10 - PACK_CELLS)
            return A.MAVLink_battery_status_message(0, A.MAV_BATTERY_FUNCTION_ALL, MAV_BATTERY_TYPE_LIPO,
                                                    0x7FFF, cells, -1, -1, -1, -1, 0,
                                                    MAV_BATTERY_CHARGE_STATE_OK, [0, 0, 0, 0], 0, 0)
        if name == "PING":  # PX4 pings every link; a client's PING response is counted
            return A.MAVLink_ping_message(us, ping_seq & 0xFFFFFFFF, 0, 0)
        if sample is None:
            return None
        n, e, d = (float(v) for v in sample.pos_ned)
        vn, ve, vd = (float(v) for v in sample.vel_ned)
        lat, lon, alt = h.global_of(n, e, d)
        q = [float(v) for v in sample.quat]
        yaw = math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
        hdg = round(math.degrees(yaw) % 360.0 * 100) % 36000
        if name == "GLOBAL_POSITION_INT":
            return A.MAVLink_global_position_int_message(ms, _e7(lat), _e7(lon), round(alt * 1000),
                                                         round(-d * 1000), round(vn * 100),
                                                         round(ve * 100), round(vd * 100), hdg)
        if name == "GPS_RAW_INT":
            gs = math.hypot(vn, ve)
            cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100)) % 36000 if gs > 0.1 else 0xFFFF
            return A.MAVLink_gps_raw_int_message(us, A.GPS_FIX_TYPE_3D_FIX, _e7(lat), _e7(lon),
                                                 round(alt * 1000), EPH_CM, EPV_CM,
                                                 round(gs * 100), cog, SATELLITES,
                                                 round(alt * 1000), 500, 800, 100, 0, 0)
        return None


__all__ = ["EARTH_RADIUS_M", "Home", "Telemetry", "sys_status_bits"]

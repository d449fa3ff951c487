"""MAVLink for the rig: the fc speaks PX4's MAVLink; the companion can fly over it.

- `px4`: PX4's identity (HEARTBEAT type/autopilot/custom modes), type_mask bits, stream rates.
- `fc_endpoint`: pure core on the fc side: FlightController status/estimate -> MAVLink
  streams on a schedule; incoming MAVLink -> setpoints, mode requests, COMMAND_ACKs.
- `companion_link`: pure core on the companion side: ODOMETRY + swing DEBUG_VECT ->
  VehicleOdometry; TrajectorySetpoint -> SET_POSITION_TARGET_LOCAL_NED; heartbeats, stream
  requests, the offboard mode switch, TIMESYNC latency.
- `io`: a pymavlink connection with byte/message/error counters (`LinkCounter`).
- `uart`: the emulated UART: two pseudo-terminals and a relay throttled to baud/10 bytes/s.
- `link`: endpoint URLs for a run (`rig up` writes them to `<run>/mavlink.json`).
- `summary`: `link_summary(rec)` for the run summary (saturation and why).
- `trust`: who may talk to an end: a gate on raw frames (framing, CRC, MAVLink 2 signing with
  the run's key, the configured sender ids), the stale-odometry rule (docs/mavlink.md).
- `bench`: `rig bench mavlink`, the cost of signing.

MAVLink 2 is required (ODOMETRY is id 331): `MAVLINK20` is set before pymavlink loads.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

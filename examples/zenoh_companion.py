#!/usr/bin/env python3
"""A companion program on the rig's Zenoh bus: fc/odometry in, fc/setpoint out, on its own clock.

    nodes:
      companion:
        command: [python, examples/zenoh_companion.py, --velocity, "0.5"]

The rig starts it with the run's router (`RIG_ZENOH_ENDPOINT`), namespace (`RIG_NS`) and the
path of the companion's credential file (`RIG_ZENOH_CREDENTIALS`, which `rig.bus.Bus` reads):
the run's access control lets it put `fc/setpoint` and the companion's own keys, nothing else. It
holds the altitude and flies North at `--velocity` m/s from `--at` s of sim time, sending
PX4-style trajectory setpoints every `RIG_TS_S`.
"""

from __future__ import annotations

import argparse
import os
import signal
import time

from rig.bus import Bus
from rig.messages import TrajectorySetpoint, VehicleOdometry


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--velocity", type=float, default=0.5, help="North velocity, m/s")
    ap.add_argument("--at", type=float, default=2.0, help="from this sim time, s")
    ap.add_argument("--alt", type=float, default=2.0, help="altitude held, m")
    args = ap.parse_args()
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    ts = float(os.environ.get("RIG_TS_S", "0.02"))
    with Bus(os.environ["RIG_NS"], "companion", connect=[os.environ["RIG_ZENOH_ENDPOINT"]]) as bus:
        odom = bus.subscribe("fc/odometry", VehicleOdometry, maxsize=8)
        pub = bus.publisher("fc/setpoint", TrajectorySetpoint, control=True)
        while not stop:
            od = odom.latest()
            if od is not None:
                v = args.velocity if od.stamp_ns / 1e9 >= args.at else 0.0
                pub.put(TrajectorySetpoint(stamp_ns=od.stamp_ns, position=[None, None, -args.alt],
                                           velocity=[v, 0.0, None]))
            time.sleep(ts)


if __name__ == "__main__":
    main()

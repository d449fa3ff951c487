"""A bare SimState publisher at a fixed rate: the far end of the bus floor's hop (rig/bench.py).

    python -m rig.benchprocs.hop NS ENDPOINT RATE_HZ DURATION_S
"""

from __future__ import annotations

import sys
import time

from rig.bus import Bus
from rig.messages import SimState


def main(argv: list[str]) -> None:
    ns, ep, rate, dur = argv[0], argv[1], float(argv[2]), float(argv[3])
    with Bus(ns, "hop", connect=[ep]) as bus:
        pub = bus.publisher("sim/state", SimState, control=True)
        time.sleep(1.0)  # let the subscription propagate through the router
        period, t_next = 1.0 / rate, time.monotonic()
        for k in range(int(dur * rate)):
            t_next += period
            time.sleep(max(0.0, t_next - time.monotonic()))
            pub.put(SimState(stamp_ns=k * 4_000_000, position=[0.0, 0.0, -2.0], velocity=[1.0, 0.0, 0.0],
                             acceleration=[0.0, 0.0, 0.0], q=[1.0, 0.0, 0.0, 0.0],
                             angular_velocity=[0.0, 0.0, 0.0], motor_thrust=[1.6, 1.6, 1.6, 1.6]))


if __name__ == "__main__":
    main(sys.argv[1:])

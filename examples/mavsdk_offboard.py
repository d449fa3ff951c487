#!/usr/bin/env python3
"""Offboard velocity control with MAVSDK, in the form of MAVSDK-Python's offboard_velocity_ned.py.

A companion program as any PX4 user writes it: nothing in it is about the rig except where it
reads the connection URL. Fly it as the rig's companion (profiles/mavsdk_offboard.yaml):

    rig up profiles/mavsdk_offboard.yaml

The rig starts it with `RIG_MAVSDK_URL` set to the fc's companion endpoint (on PX4 SITL
that is `udpin://0.0.0.0:14540`, the default here), supervises it, and measures its %CPU
(its mavsdk_server-less native binding runs in this process).

It waits for the standard MAVSDK health (global position and home: what PX4 SITL reports;
`--skip-health-wait` for an fc that reports neither), arms, sets an initial setpoint,
starts offboard, flies velocity legs (North, East, back), stops offboard and holds.
"""

from __future__ import annotations

import argparse
import asyncio
import os

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def run(url: str, skip_health: bool, leg_s: float) -> None:
    """Does Offboard control using velocity NED coordinates."""
    config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(url)
        print("Waiting for drone to connect...", flush=True)
        drone = await mavsdk.first_autopilot(timeout_s=30.0)
        if drone is None:
            raise SystemExit(f"no autopilot on {url} within 30 s")
        print("-- Connected to drone!", flush=True)
        telemetry, action, offboard = TelemetryAsync(drone), ActionAsync(drone), OffboardAsync(drone)

        if not skip_health:
            print("Waiting for drone to have a global position estimate...", flush=True)
            async for health in telemetry.subscribe_health():
                if health.is_global_position_ok and health.is_home_position_ok:
                    print("-- Global position estimate OK", flush=True)
                    break

        print("-- Arming", flush=True)
        await action.arm()

        print("-- Setting initial setpoint", flush=True)
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        # MAVSDK repeats it at 20 Hz; this fc (unlike PX4) wants two setpoints in 0.5 s before
        # it grants offboard, so let the stream start
        await asyncio.sleep(0.2)

        print("-- Starting offboard", flush=True)
        try:
            await offboard.start()
        except OffboardError as error:
            print(f"Starting offboard mode failed with error code: {error}", flush=True)
            print("-- Disarming", flush=True)
            await action.disarm()
            raise SystemExit(1) from None

        for label, vel in (("North 1 m/s", (1.0, 0.0)), ("East 0.5 m/s", (0.0, 0.5)),
                           ("South 1 m/s", (-1.0, 0.0)), ("stop", (0.0, 0.0))):
            print(f"-- Go {label}", flush=True)
            await offboard.set_velocity_ned(VelocityNedYaw(vel[0], vel[1], 0.0, 0.0))
            await asyncio.sleep(leg_s)
            pv = await telemetry.position_velocity_ned()
            print(f"   velocity N {pv.velocity.north_m_s:.2f} E {pv.velocity.east_m_s:.2f} m/s", flush=True)

        print("-- Stopping offboard", flush=True)
        try:
            await offboard.stop()
        except OffboardError as error:
            print(f"Stopping offboard mode failed with error code: {error}", flush=True)
        print("-- Done; holding", flush=True)
        # a companion stays up while the flight lasts: the rig ends the run and stops us
        while True:
            await asyncio.sleep(1.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default=os.environ.get("RIG_MAVSDK_URL", "udpin://0.0.0.0:14540"))
    ap.add_argument("--skip-health-wait", action="store_true",
                    help="do not wait for the global position and home (an fc without GPS)")
    ap.add_argument("--leg-s", type=float, default=3.0, help="seconds per velocity leg")
    args = ap.parse_args()
    asyncio.run(run(args.url, args.skip_health_wait, args.leg_s))


if __name__ == "__main__":
    main()

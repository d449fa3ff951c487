#!/usr/bin/env python3
"""Arm, take off, hover, land and wait to be disarmed (MAVSDK's takeoff_and_land example,
for the native MAVSDK binding). Usage: takeoff_and_land.py [connection-url]"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

URL = sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"


async def run():
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(URL)
        print("Waiting for drone to connect...")
        drone = await mavsdk.first_autopilot(timeout_s=-1)
        print("-- Connected to drone!")
        telemetry, action = TelemetryAsync(drone), ActionAsync(drone)

        print("Waiting for drone to have a global position estimate...")
        async for health in telemetry.subscribe_health():
            if health.is_global_position_ok and health.is_home_position_ok:
                print("-- Global position estimate OK")
                break

        print("-- Arming")
        await action.arm()
        print("-- Taking off")
        await action.takeoff()
        async for in_air in telemetry.subscribe_in_air():
            if in_air:
                break
        await asyncio.sleep(5)
        position = await telemetry.position()
        print(f"-- Hovering at {position.relative_altitude_m:.1f} m")

        print("-- Landing")
        await action.land()
        async for in_air in telemetry.subscribe_in_air():
            if not in_air:
                print("-- Landed")
                break
        async for armed in telemetry.subscribe_armed():
            if not armed:
                print("-- Disarmed")
                break


if __name__ == "__main__":
    asyncio.run(run())

#!/usr/bin/env python3
"""Arm, start offboard on the ground and fly velocity legs in NED, then land (MAVSDK's
offboard_velocity_ned example, shortened legs, for the native MAVSDK binding).
Usage: offboard_velocity_ned.py [connection-url]"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

URL = sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"


async def run():
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(URL)
        print("Waiting for drone to connect...")
        drone = await mavsdk.first_autopilot(timeout_s=-1)
        print("-- Connected to drone!")
        telemetry, action, offboard = TelemetryAsync(drone), ActionAsync(drone), OffboardAsync(drone)

        print("Waiting for drone to have a global position estimate...")
        async for health in telemetry.subscribe_health():
            if health.is_global_position_ok and health.is_home_position_ok:
                print("-- Global position estimate OK")
                break

        print("-- Arming")
        await action.arm()
        print("-- Setting initial setpoint")
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        print("-- Starting offboard")
        try:
            await offboard.start()
        except OffboardError as error:
            print(f"Starting offboard mode failed with error code: {error}")
            print("-- Disarming")
            await action.disarm()
            return

        print("-- Go up 1 m/s")
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -1.0, 0.0))
        await asyncio.sleep(3)
        print("-- Go North 1 m/s")
        await offboard.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(2)
        print("-- Go South 1 m/s")
        await offboard.set_velocity_ned(VelocityNedYaw(-1.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(2)
        print("-- Stop")
        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(1)
        pv = await telemetry.position_velocity_ned()
        print(f"-- At N {pv.position.north_m:.2f} m, E {pv.position.east_m:.2f} m, "
              f"D {pv.position.down_m:.2f} m")

        print("-- Stopping offboard")
        try:
            await offboard.stop()
        except OffboardError as error:
            print(f"Stopping offboard mode failed with error code: {error}")

        print("-- Landing")
        await action.land()
        async for in_air in telemetry.subscribe_in_air():
            if not in_air:
                print("-- Landed")
                break


if __name__ == "__main__":
    asyncio.run(run())

#!/usr/bin/env python3
"""Print a few of each telemetry stream (MAVSDK's telemetry example, for the native MAVSDK
binding, ending after the first samples). Usage: telemetry.py [connection-url]"""

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

URL = sys.argv[1] if len(sys.argv) > 1 else "udpin://0.0.0.0:14540"


async def first(stream, what):
    async for value in stream:
        print(f"{what}: {value}")
        return value


async def run():
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(URL)
        print("Waiting for drone to connect...")
        drone = await mavsdk.first_autopilot(timeout_s=-1)
        print("-- Connected to drone!")
        telemetry = TelemetryAsync(drone)
        await first(telemetry.subscribe_health(), "Health")
        await first(telemetry.subscribe_position(), "Position")
        await first(telemetry.subscribe_home(), "Home")
        await first(telemetry.subscribe_gps_info(), "GPS info")
        await first(telemetry.subscribe_battery(), "Battery")
        await first(telemetry.subscribe_in_air(), "In air")
        await first(telemetry.subscribe_landed_state(), "Landed state")
        await first(telemetry.subscribe_flight_mode(), "Flight mode")
        await first(telemetry.subscribe_attitude_euler(), "Attitude")


if __name__ == "__main__":
    asyncio.run(run())

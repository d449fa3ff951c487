"""physics: the pure MuJoCo plant (no Zenoh, no clocks, no sleeping).

- `vehicles`: `Vehicle`, `Payload`, `VEHICLES` ("honeybee", "heavy_x"), `hover_thrust`.
- `mjcf`: `build_mjcf(vehicle, payload, physics_dt_s)` -> MJCF XML (MuJoCo z-up ENU/FLU).
- `plant`: `Plant` (reset / step / state) and `PlantState` (NED/FRD, w-first quaternion).
- `wind`: `Wind`, mean wind plus Ornstein-Uhlenbeck gusts (NED).
- `sensors`: `SensorNoise`, a seeded noisy copy of a `PlantState`.
- `frames`: ENU/NED and FLU/FRD conversions (MuJoCo frames never leave this package).

Example::

    from rig.physics import Plant, Payload, VEHICLES, hover_thrust
    plant = Plant(VEHICLES["honeybee"], Payload("single"))
    u = hover_thrust(plant.vehicle, plant.payload)
    plant.step([u] * 4, n=1000)          # 1 s at 1 kHz
    print(plant.state().pos_ned)
"""

from rig.physics.mjcf import build_mjcf
from rig.physics.plant import Plant, PlantState
from rig.physics.sensors import SensorNoise
from rig.physics.vehicles import GRAVITY_MPS2, NO_PAYLOAD, VEHICLES, Payload, Vehicle, hover_thrust
from rig.physics.wind import Wind

__all__ = [
    "GRAVITY_MPS2",
    "NO_PAYLOAD",
    "VEHICLES",
    "Payload",
    "Plant",
    "PlantState",
    "SensorNoise",
    "Vehicle",
    "Wind",
    "build_mjcf",
    "hover_thrust",
]

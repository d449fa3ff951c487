"""Vehicle and payload parameters (plain data, no MuJoCo).

Usage::

    from rig.physics.vehicles import VEHICLES, Payload, hover_thrust
    veh = VEHICLES["honeybee"]
    pay = Payload("single", mass_kg=0.2, length_m=0.5)
    u_hover = hover_thrust(veh, pay)      # normalized motor command, ~0.314

All quantities are SI. Inertia is the diagonal about the body FRD axes at the CoM; because the
FRD -> FLU change only flips signs of axes, the same diagonal holds in MuJoCo's FLU body frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

GRAVITY_MPS2 = 9.81  # m/s^2, the value the rig uses everywhere (MJCF and formulas)

PayloadKind = Literal["none", "single", "double"]


@dataclass(frozen=True)
class Vehicle:
    """A quad-X multirotor (PX4 motor order, see docs/conventions.md)."""

    name: str
    mass_kg: float  # kg, frame + battery + everything except the payload
    inertia_kgm2: tuple[float, float, float]  # kg m^2, diagonal about FRD x, y, z at the CoM
    arm_length_m: float  # m, CoM to each rotor axis
    motor_tau_s: float  # s, first-order thrust lag time constant
    thrust_max_n: float  # N, per rotor, at command 1.0
    k_yaw_m: float = 0.016  # m, yaw reaction torque per N of thrust (N m / N)
    drag_coeff: tuple[float, float, float] = (0.064, 0.067, 0.089)  # N/(m/s), body FRD x, y, z

    def __post_init__(self) -> None:
        if self.mass_kg <= 0 or self.arm_length_m <= 0 or self.thrust_max_n <= 0:
            raise ValueError(f"vehicle {self.name}: mass, arm length and thrust must be > 0")
        if self.motor_tau_s <= 0:
            raise ValueError(f"vehicle {self.name}: motor_tau_s must be > 0")
        if len(self.inertia_kgm2) != 3 or min(self.inertia_kgm2) <= 0:
            raise ValueError(f"vehicle {self.name}: inertia_kgm2 must be 3 positive values")


@dataclass(frozen=True)
class Payload:
    """A payload hanging on a massless cable from a hook `hook_below_m` below the frame's CoM.

    kind "single": point mass `mass_kg` on a cable of `length_m`.
    kind "double": link 1 = (`mass_kg`, `length_m`) pivot -> mass 1,
                   link 2 = (`mass2_kg`, `length2_m`) mass 1 -> mass 2.
    kind "none":   no payload (masses and lengths are ignored).
    The default is a cable: it carries no bending moment, so nothing but its tension acts on
    the frame, and the swing is damped by air drag on the mass.
    `drag_ns_m` is linear air drag on every payload mass (N s/m), F = -drag (v - wind), the
    default 0.012 N s/m: a joint damping c and a drag c / l^2 damp a fixed-pivot swing alike,
    so 0.012 on 0.5 m is the thesis's 0.003 N m s.
    `damping_nms` is viscous damping (N m s/rad) in every cable joint, the thesis's payload
    (0.003, profiles/*_joint_damped.yaml); its reaction torque acts on the frame, and through
    the attitude loop it feeds the swing (docs/thesis.md, "The payload"). Default 0.
    `hook_below_m` puts the cable's attachment point (the hook) that far below the frame's CoM,
    along the body's down axis (default 0: the CoM). The tension's moment about the CoM then
    tilts the frame; the swing angles are those of the cable, hook to mass.
    """

    kind: PayloadKind = "single"
    mass_kg: float = 0.2  # kg, (first) mass
    length_m: float = 0.5  # m, pivot -> (first) mass
    damping_nms: float = 0.0  # N m s / rad, per cable joint axis (the thesis: 0.003)
    mass2_kg: float = 0.1  # kg, second mass ("double" only)
    length2_m: float = 0.6  # m, first -> second mass ("double" only)
    drag_ns_m: float = 0.012  # N s / m, linear air drag on every payload mass
    hook_below_m: float = 0.0  # m, cable attachment point below the frame's CoM

    def __post_init__(self) -> None:
        if self.kind not in ("none", "single", "double"):
            raise ValueError(f"payload kind must be none/single/double, got {self.kind!r}")
        if self.kind != "none" and (self.mass_kg <= 0 or self.length_m <= 0):
            raise ValueError("payload: mass_kg and length_m must be > 0")
        if self.kind == "double" and (self.mass2_kg <= 0 or self.length2_m <= 0):
            raise ValueError("payload: mass2_kg and length2_m must be > 0 for a double pendulum")
        if self.damping_nms < 0:
            raise ValueError("payload: damping_nms must be >= 0")
        if self.drag_ns_m < 0:
            raise ValueError("payload: drag_ns_m must be >= 0")
        if not 0 <= self.hook_below_m <= 1:
            raise ValueError("payload: hook_below_m must be in [0, 1] m")

    @property
    def total_mass_kg(self) -> float:
        """Mass carried by the vehicle (kg): 0, m, or m1 + m2."""
        if self.kind == "none":
            return 0.0
        if self.kind == "single":
            return self.mass_kg
        return self.mass_kg + self.mass2_kg


NO_PAYLOAD = Payload("none")

VEHICLES: dict[str, Vehicle] = {
    # The thesis vehicle (see shared/reference/thesis-rig.md).
    "honeybee": Vehicle(
        name="honeybee",
        mass_kg=0.66,
        inertia_kgm2=(9.305e-4, 1.326e-3, 1.95e-3),
        arm_length_m=0.11,
        motor_tau_s=0.015,
        thrust_max_n=6.85,
        k_yaw_m=0.016,
        drag_coeff=(0.064, 0.067, 0.089),
    ),
    # A heavier X frame (~450 mm class); hover command ~0.46 with the default 0.2 kg payload.
    "heavy_x": Vehicle(
        name="heavy_x",
        mass_kg=1.5,
        inertia_kgm2=(0.029, 0.029, 0.055),
        arm_length_m=0.25,
        motor_tau_s=0.03,
        thrust_max_n=9.0,
        k_yaw_m=0.016,
        drag_coeff=(0.12, 0.12, 0.2),
    ),
}


def hover_thrust(vehicle: Vehicle, payload: Payload) -> float:
    """Normalized hover command per motor: (M + m_payload) g / (4 thrust_max_per_rotor)."""
    return (vehicle.mass_kg + payload.total_mass_kg) * GRAVITY_MPS2 / (4.0 * vehicle.thrust_max_n)

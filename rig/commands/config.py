"""Commands about configuration: profile validate | schema, params.

Loaded by rig/cli.py only when one of them runs, so that the parser, usage errors and the
light commands answer without importing MuJoCo, Zenoh, the solvers or matplotlib.
"""

from __future__ import annotations

import argparse
import json

import yaml

from rig.control.px4.airframe import airframe_text, vehicle_params
from rig.errors import RigError
from rig.physics import VEHICLES, Payload
from rig.profile import Profile, load_profile, profile_schema, to_dict


def cmd_profile(args: argparse.Namespace) -> int:
    if args.profile_cmd == "schema":
        print(json.dumps(profile_schema(), indent=2))
        return 0
    prof = load_profile(args.file, args.set)
    if args.print_:
        print(yaml.safe_dump(to_dict(prof), sort_keys=False), end="")
    else:
        print(f"{args.file}: ok ({prof.name}, {prof.duration_s:g} s, {prof.nodes.companion.controller})")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    if args.vehicle not in VEHICLES:
        raise RigError(f"params: unknown vehicle {args.vehicle!r} (vehicles: {', '.join(VEHICLES)})")
    if args.set and not args.profile:
        raise RigError("params: --set needs --profile")
    prof = load_profile(args.profile, args.set) if args.profile else Profile()
    fc = prof.nodes.fc
    params = vehicle_params(VEHICLES[args.vehicle], Payload(**to_dict(prof.payload)),
                            velocity_dt_s=1.0 / fc.velocity_hz, of_loss_t_s=fc.offboard_timeout_s,
                            rate_loop_hz=prof.nodes.sim.publish_hz)
    print(airframe_text(args.vehicle, params, VEHICLES[args.vehicle]))
    return 0

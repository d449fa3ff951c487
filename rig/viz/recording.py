"""The 3D scene in a recording: declare its Foxglove channels on an `McapRecorder`.

    scene = scene_for(profile, rec)     # None if foxglove.scene_hz is 0
    ... rec.write(viz.topic, viz.data, ...) for viz in scene.on_message(topic, msg, log_ns)
"""

from __future__ import annotations

from rig.profile import Profile
from rig.record import McapRecorder
from rig.viz.scene import VIZ_TOPICS, SceneBuilder, scene_params
from rig.viz.schemas import foxglove_schema


def scene_for(profile: Profile, rec: McapRecorder) -> SceneBuilder | None:
    """A SceneBuilder at the profile's `foxglove.scene_hz`, its channels declared on `rec`."""
    hz = profile.foxglove.scene_hz
    if hz <= 0:
        return None
    for topic, name in VIZ_TOPICS.items():
        rec.declare(topic, name, foxglove_schema(name))
    return SceneBuilder(scene_params(profile.vehicle.name), rate_hz=hz)

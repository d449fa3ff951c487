"""The live view: the rig's topics and its 3D scene on a Foxglove WebSocket server (the SDK's).

    bridge = FoxgloveBridge.serve(port=8765, scene=SceneBuilder(...))   # 127.0.0.1 only
    bridge.on_raw("sim/state", payload, log_time_ns)   # every rig message, as received
    bridge.close()

Every topic the rig knows (rig/registry.py) is republished under its own name as JSON
with its JSON Schema (schema name `hitl_rig.<Type>`, as in the MCAP), after it decodes as its
type; what does not decode, or is not a rig topic, is not forwarded. The scene builder's
output (viz/tf, viz/scene, ...) goes out on its own channels with Foxglove's schemas. The
server is the SDK's (Rust): each client has a bounded backlog that drops its oldest data when
the client is slow, so a slow viewer costs this process nothing but the copy. The control
path never waits for it (a node of its own, at low priority, behind the router's `drop`), but it
is not free: on 2 cores the node's CPU (12-24 % of a core with a client) shows in the control
path's latency (`rig bench viewer`, docs/results.md).
"""

from __future__ import annotations

import json
import socket
from collections.abc import Callable
from typing import Any

import foxglove

from rig.errors import RigError
from rig.messages import decoder_for, json_schema
from rig.registry import TOPICS, type_for_topic
from rig.viz.scene import VIZ_TOPICS, SceneBuilder
from rig.viz.schemas import foxglove_schema

HOST = "127.0.0.1"  # nothing listens beyond loopback (docs/security.md)
MAX_CHANNELS = 256  # fuzzed keys must not grow the channel table without bound
BACKLOG = 1024  # messages buffered per client; the oldest are dropped beyond it


class FoxgloveBridge:
    def __init__(self, scene: SceneBuilder | None, context: foxglove.Context | None = None) -> None:
        self.scene = scene
        self.context = context or foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        self.server: Any = None
        self.forwarded = 0
        self.dropped = 0  # malformed, unknown or over the channel limit

    @classmethod
    def serve(cls, port: int, scene: SceneBuilder | None, name: str = "hitl-rig") -> FoxgloveBridge:
        """A bridge with its own WebSocket server on 127.0.0.1:`port` (0: a free port)."""
        bridge = cls(scene)
        # every rig topic with a fixed name too (wildcard ones, e.g. */heartbeat, on first use)
        for t in TOPICS:
            if "*" not in t.key:
                bridge._channel(t.key, f"hitl_rig.{t.type.__name__}",
                                lambda m=t.type: json_schema(m))
        if scene is not None:
            # the scene's channels exist before the server does, so a client sees them in the
            # advertisement it gets on connecting. Made on their first message instead, one of
            # them was at times never delivered to a client that subscribed the moment it was
            # advertised (seen 2 in ~10 runs of the live-view test: viz/scene once, viz/tf once)
            for topic, schema_name in VIZ_TOPICS.items():
                bridge._channel(topic, schema_name, lambda n=schema_name: foxglove_schema(n))
        try:
            bridge.server = foxglove.start_server(name=name, host=HOST, port=port,
                                                  context=bridge.context,
                                                  message_backlog_size=BACKLOG)
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types
            raise RigError(f"foxglove.port: cannot serve on {HOST}:{port} ({exc})") from None
        return bridge

    @property
    def port(self) -> int:
        return int(self.server.port) if self.server is not None else 0

    @property
    def url(self) -> str:
        return f"ws://{HOST}:{self.port}"

    def _channel(self, topic: str, schema_name: str, schema: Callable[[], dict[str, Any]]
                 ) -> foxglove.Channel | None:
        ch = self._channels.get(topic)
        if ch is None:
            if len(self._channels) >= MAX_CHANNELS:
                return None
            ch = foxglove.Channel(topic, message_encoding="json", context=self.context,
                                  schema=foxglove.Schema(name=schema_name, encoding="jsonschema",
                                                         data=json.dumps(schema()).encode()))
            self._channels[topic] = ch
        return ch

    def on_raw(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Forward one rig message (and what the scene makes of it)."""
        msg_type = type_for_topic(topic)
        if msg_type is None:
            self.dropped += 1
            return
        try:
            msg = decoder_for(msg_type).decode(data)
        except Exception:  # noqa: BLE001 - malformed input is not forwarded
            self.dropped += 1
            return
        ch = self._channel(topic, f"hitl_rig.{msg_type.__name__}", lambda: json_schema(msg_type))
        if ch is None:
            self.dropped += 1
            return
        ch.log(data, log_time=log_time_ns)
        self.forwarded += 1
        if self.scene is not None and self.scene.wants(topic):
            for viz in self.scene.on_message(topic, msg, log_time_ns):
                vch = self._channel(viz.topic, viz.schema_name,
                                    lambda: foxglove_schema(viz.schema_name))  # noqa: B023 - called at once
                if vch is not None:
                    vch.log(viz.data, log_time=log_time_ns)

    def close(self) -> None:
        if self.server is not None:
            self.server.stop()
            self.server = None


def check_port(port: int) -> None:
    """Before anything starts: a fixed port that is taken is a usage error, not a node failure."""
    if port == 0:
        return
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind((HOST, port))
        except OSError as exc:
            raise RigError(f"foxglove.port: {HOST}:{port} is not free ({exc.strerror}); pick another "
                           "with --foxglove-port N, or 0 for any free port") from None


def viz_schemas() -> dict[str, dict[str, Any]]:
    """topic -> JSON Schema of what the scene builder emits (for clients and tests)."""
    return {t: foxglove_schema(name) for t, name in VIZ_TOPICS.items()}

"""foxglove node: the run live in Foxglove (rig up --foxglove), off the control path.

Subscribes to rig/<ns>/** like the recorder and republishes every rig topic, plus the 3D
scene (rig/viz/scene.py), on the Foxglove SDK's WebSocket server on 127.0.0.1
(`foxglove.port`; 0 picks a free one). The address goes to `<run>/foxglove.json` and the log
before the node announces itself, so `rig up` can print it. It runs at the lowest priority
of all nodes and only enqueues in the bus callback; the server (Rust) keeps a bounded
backlog per client and drops its oldest messages for a slow one.
"""

from __future__ import annotations

import json
import queue
import time

from rig.node import NodeContext, log, run_node
from rig.viz.live import FoxgloveBridge
from rig.viz.scene import SceneBuilder, scene_params

POLL_S = 0.02  # drain the inbox every 20 ms (as the recorder): 50 wake-ups a second


def run(ctx: NodeContext) -> None:
    cfg = ctx.profile.foxglove
    scene = SceneBuilder(scene_params(ctx.profile.vehicle.name), rate_hz=cfg.scene_hz) \
        if cfg.scene_hz > 0 else None
    bridge = FoxgloveBridge.serve(cfg.port, scene, name=f"hitl-rig {ctx.profile.name} ({ctx.ns})")
    prefix = f"rig/{ctx.ns}/"
    try:
        (ctx.run_dir / "foxglove.json").write_text(json.dumps({"url": bridge.url, "port": bridge.port}))
        log(f"foxglove server on {bridge.url}")
        inbox = ctx.bus.subscribe_raw("**")
        ctx.bus.announce()
        while not ctx.stopping:
            time.sleep(POLL_S)
            while True:
                try:
                    sample = inbox.get_nowait()
                except queue.Empty:
                    break
                bridge.on_raw(sample.key.removeprefix(prefix), sample.payload, sample.recv_ns)
            ctx.beat()
        log(f"forwarded {bridge.forwarded} messages, dropped {bridge.dropped}")
    finally:
        bridge.close()


def main() -> None:
    run_node("foxglove", run)


if __name__ == "__main__":
    main()

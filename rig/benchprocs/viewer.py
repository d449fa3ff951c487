"""A Foxglove WebSocket client that subscribes to every channel and counts what it receives
(`rig bench viewer`, rig/bench.py). With DELAY_S > 0 it is a slow viewer: it reads at most
1/DELAY_S messages a second. Each hundredth message, and at the end, it prints one JSON line
`{"received": N, "channels": C}`; the last line is the count when it is stopped.

    python -m rig.benchprocs.viewer ws://127.0.0.1:PORT DELAY_S
"""

from __future__ import annotations

import asyncio
import json
import sys

import websockets


async def watch(url: str, delay: float) -> None:
    n, subscribed = 0, set()
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None,
                                  close_timeout=1) as ws:
        try:
            while True:
                m = await ws.recv()
                if isinstance(m, str):
                    d = json.loads(m)
                    if d["op"] == "advertise":
                        new = [c["id"] for c in d["channels"] if c["id"] not in subscribed]
                        subscribed.update(new)
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": i, "channelId": i} for i in new]}))
                else:
                    n += 1
                    if n % 100 == 0:
                        print(json.dumps({"received": n, "channels": len(subscribed)}), flush=True)
                    if delay > 0:
                        await asyncio.sleep(delay)
        except websockets.ConnectionClosed:
            pass
    print(json.dumps({"received": n, "channels": len(subscribed)}), flush=True)


if __name__ == "__main__":
    asyncio.run(watch(sys.argv[1], float(sys.argv[2])))

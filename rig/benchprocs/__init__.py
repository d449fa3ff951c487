"""The small programs benchmarks start as processes of their own, each `python -m` runnable:

    python -m rig.benchprocs.hop NS ENDPOINT RATE_HZ DURATION_S     # a bare SimState publisher
    python -m rig.benchprocs.viewer ws://127.0.0.1:PORT DELAY_S     # a Foxglove WebSocket client
    python -m rig.benchprocs.floor_role SPEC.json                   # one node's bare bus traffic

rig/bench.py and rig/bench_floor.py start them; they are measured beside the rig, so each
is what it stands for and nothing more.
"""

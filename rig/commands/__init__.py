"""The implementations of `rig`'s commands, loaded on demand by rig/cli.py."""

"""Seeing a flight: Foxglove's 3D scene from the rig's messages, its JSON Schemas, the live
bridge, the shipped layout and a matplotlib rendering (see docs/foxglove/)."""

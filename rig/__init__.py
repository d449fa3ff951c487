"""hitl-rig: a hardware-in-the-loop rig for a quadrotor carrying a suspended payload."""

__version__ = "0.1.0"
